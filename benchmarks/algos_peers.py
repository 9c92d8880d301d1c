"""The peers' side of `benchmarks.algos`: one process trains rejax or Stable-Baselines3 at the
settings it is handed and prints its timings (and, for `returns`, each seed's final return)
as one JSON line. It runs in the peer's own venv, so it imports nothing from bcrl.

    <peer venv>/bin/python benchmarks/algos_peers.py '{"framework": "rejax", ...}'

The job: framework, algo, env, kwargs (the peer's own argument names), steps, seeds, mode
("speed": one seed twice, then ten seeds at once for rejax; "returns": `seeds` one after
another (SB3) or vmapped (rejax), each final policy evaluated), eval_episodes, t0 (the parent's
clock when it started this process: the whole-process time counts from it), threads.
"""

from __future__ import annotations

import json
import sys
import time


def rejax_job(job: dict) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np
    from rejax import DQN, PPO, SAC

    out: dict = {"import_s": time.time() - job["t0"]}
    cls = {"ppo": PPO, "dqn": DQN, "sac": SAC}[job["algo"]]
    steps = job["steps"]
    algo = cls.create(
        env=job["env"],
        total_timesteps=steps,
        eval_freq=steps,  # one evaluation, at the end
        skip_initial_evaluation=True,
        **job["kwargs"],
    )
    if job["mode"] in ("speed", "whole"):  # nothing but training inside the clock
        algo = algo.replace(eval_callback=lambda algo, ts, rng: jnp.zeros(()))

    def run(fn, keys):
        t = time.perf_counter()
        ts, evaluation = jax.block_until_ready(fn(keys))
        return time.perf_counter() - t, ts, evaluation

    one = jax.jit(algo.train)
    ten = jax.jit(jax.vmap(algo.train))
    if job["mode"] in ("speed", "whole"):
        out["first_s"], ts, _ = run(one, jax.random.PRNGKey(100))
        out["whole_s"] = time.time() - job["t0"]
        out["steps"] = int(ts.global_step)
        if job["mode"] == "whole":
            return out
        out["loop_s"], ts, _ = run(one, jax.random.PRNGKey(101))
        out["steps"] = int(ts.global_step)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(10))
        out["first10_s"], _, _ = run(ten, keys)
        keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(10, 20))
        out["loop10_s"], ts, _ = run(ten, keys)
        out["steps10"] = int(np.sum(ts.global_step))
        return out
    keys = jax.vmap(jax.random.PRNGKey)(jnp.asarray(job["seeds"]))
    out["loop_s"], ts, evaluation = run(ten, keys)
    _, returns = evaluation  # (seeds, 1 evaluation, 128 episodes): rejax's own evaluator
    out["returns"] = [float(r) for r in np.asarray(returns).reshape(len(job["seeds"]), -1).mean(1)]
    out["steps"] = [int(s) for s in np.asarray(ts.global_step)]
    return out


def sb3_job(job: dict) -> dict:
    import gymnasium as gym
    import torch
    from stable_baselines3 import A2C, DQN, PPO, SAC
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.evaluation import evaluate_policy

    torch.set_num_threads(job["threads"])
    out: dict = {"import_s": time.time() - job["t0"]}
    cls = {"ppo": PPO, "a2c": A2C, "dqn": DQN, "sac": SAC}[job["algo"]]
    kwargs = dict(job["kwargs"])
    n_envs = kwargs.pop("n_envs", 1)
    pk = dict(kwargs.pop("policy_kwargs", {}))
    if "activation_fn" in pk:
        pk["activation_fn"] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[pk["activation_fn"]]
    if "optimizer_class" in pk:
        pk["optimizer_class"] = {"adam": torch.optim.Adam}[pk["optimizer_class"]]

    def train(seed: int):
        env = make_vec_env(job["env"], n_envs=n_envs, seed=seed)
        model = cls("MlpPolicy", env, seed=seed, device="cpu", policy_kwargs=pk, **kwargs)
        t = time.perf_counter()
        model.learn(total_timesteps=job["steps"])
        return time.perf_counter() - t, model

    if job["mode"] == "speed":  # no compilation: one training is both first and loop
        out["loop_s"], model = train(100)
        out["whole_s"] = time.time() - job["t0"]
        out["steps"] = int(model.num_timesteps)
        return out
    out["returns"], out["steps"], out["loop_s"] = [], [], 0.0
    for seed in job["seeds"]:
        dt, model = train(seed)
        from stable_baselines3.common.monitor import Monitor

        env = Monitor(gym.make(job["env"]))
        env.reset(seed=10_000 + seed)
        rets, _ = evaluate_policy(
            model,
            env,
            n_eval_episodes=job["eval_episodes"],
            deterministic=job["deterministic"],
            return_episode_rewards=True,
        )
        out["returns"].append(float(sum(rets) / len(rets)))
        out["steps"].append(int(model.num_timesteps))
        out["loop_s"] += dt
    return out


if __name__ == "__main__":
    job = json.loads(sys.argv[1])
    result = {"rejax": rejax_job, "sb3": sb3_job}[job["framework"]](job)
    print(json.dumps(result))
