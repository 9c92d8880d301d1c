"""Is envpool worth a backend for LunarLander (#15 item 7)? Its batched C++ Box2D can only
make the env steps faster, so it can save at most the share of a run spent inside
`env.step`. Measured side by side in one process:

1. raw steps per second of 10 LunarLander-v3 envs with random actions: Gymnasium (stepped
   one after another, as bcrl's host rollout does) and envpool (one batched call), when
   envpool is importable;
2. a bcrl training run on the Gymnasium backend (10 seeds, per-step REINFORCE with baseline,
   Equation 1, backward: the LunarLander configs of the reproduction), with the time inside
   the envs' `step` and inside the rollout counted; its bound is
       saving <= step share x (1 - gymnasium rate / envpool rate).

    python -m benchmarks.envpool_bound [--episodes 20] [--out benchmarks/envpool_bound.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

N_ENVS = 10


def raw_rates(steps: int) -> dict:
    import gymnasium as gym

    envs = [gym.make("LunarLander-v3") for _ in range(N_ENVS)]
    for i, e in enumerate(envs):
        e.reset(seed=i)
    rng = np.random.default_rng(0)
    t = time.perf_counter()
    for _ in range(steps):
        for e in envs:
            _, _, term, trunc, _ = e.step(int(rng.integers(4)))
            if term or trunc:
                e.reset()
    out = {"gymnasium_steps_per_s": steps * N_ENVS / (time.perf_counter() - t)}
    try:
        import envpool
    except ImportError:
        out["envpool_steps_per_s"] = None
        return out
    pool = envpool.make("LunarLander-v3", env_type="gymnasium", num_envs=N_ENVS, seed=0)
    pool.reset()
    t = time.perf_counter()
    for _ in range(steps):
        pool.step(rng.integers(0, 4, N_ENVS))
    out["envpool_steps_per_s"] = steps * N_ENVS / (time.perf_counter() - t)
    out["envpool_version"] = envpool.__version__
    return out


def training_shares(episodes: int) -> dict:
    """Wall time of a Gymnasium-backend run and the seconds spent in env.step and in the
    rollout (policy forward, sampling and bookkeeping included); compilation excluded (the
    config is trained once before it is timed)."""
    from bcrl import TrainConfig, envs
    from bcrl.training import train

    spent = {"step": 0.0, "rollout": 0.0}
    make = envs.make_gymnasium

    def timed_make(*a, **k):
        env = make(*a, **k)
        step = env.step

        def timed_step(action):
            t = time.perf_counter()
            try:
                return step(action)
            finally:
                spent["step"] += time.perf_counter() - t

        env.step = timed_step
        return env

    from bcrl.envs import rollout

    collect = rollout.GymnasiumRollout.collect

    def timed_collect(self, *a, **k):
        t = time.perf_counter()
        try:
            return collect(self, *a, **k)
        finally:
            spent["rollout"] += time.perf_counter() - t

    cfg = TrainConfig(
        env="LunarLander-v3",
        algo="reinforce-baseline",
        order="backward",
        kernel="jax",  # the JAX path, as its documented figures
        normalize_returns=True,
        lr=3e-5,
        episodes=episodes,
        seeds=tuple(range(N_ENVS)),
        seed_batch=5,
    )
    train(cfg.replace(episodes=2))  # compile
    envs.make_gymnasium = timed_make
    rollout.GymnasiumRollout.collect = timed_collect
    try:
        t = time.perf_counter()
        result = train(cfg)
        wall = time.perf_counter() - t
    finally:
        envs.make_gymnasium = make
        rollout.GymnasiumRollout.collect = collect
    steps = int(result.metrics["length"].sum())
    return {
        "config": cfg.to_dict(),
        "wall_s": wall,
        "env_steps": steps,
        "step_s": spent["step"],
        "rollout_s": spent["rollout"],
        "step_share": spent["step"] / wall,
        "rollout_share": spent["rollout"] / wall,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--raw-steps", type=int, default=2000)
    p.add_argument("--out", default="benchmarks/envpool_bound.json")
    args = p.parse_args(argv)
    out = {"load_before": os.getloadavg()[0], **raw_rates(args.raw_steps)}
    out["training"] = training_shares(args.episodes)
    if out["envpool_steps_per_s"]:
        speedup = out["envpool_steps_per_s"] / out["gymnasium_steps_per_s"]
        out["envpool_step_speedup"] = speedup
        out["max_end_to_end_saving"] = out["training"]["step_share"] * (1 - 1 / speedup)
    out["load_after"] = os.getloadavg()[0]
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps({k: v for k, v in out.items() if k != "training"}, indent=2))
    print(json.dumps({k: v for k, v in out["training"].items() if k != "config"}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
