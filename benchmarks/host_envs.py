"""Where should a learner's Gymnasium envs step (#47 item 5)? One seed with 8 envs
(`--num-envs 8`), REINFORCE with one summed step per episode (so the host's env loop is most of
the time), trained side by side in one process with its envs stepped in this process
(`--env-workers 0`, the default), in 2 worker processes (`--env-workers 2`), and by envpool
(`envpool:` ids, its C++ envs, where envpool is importable), on CartPole, LunarLander and a
CartPole whose step burns 1 ms of CPU (a slow simulator's stand-in). Rate: env steps per
second of the training loop after its first round (compilation excluded); the worker
processes' start is timed apart. Repeats alternate; medians with min-max; the load is recorded.

    python -m benchmarks.host_envs [--rounds 20] [--repeats 2] [--out benchmarks/host_envs.json]
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import statistics
import time

from benchmarks import machine, write_result

ENVS = ("CartPole-v1", "LunarLander-v3", "bench/SlowCartPole-v1")
NUM_ENVS = 8
ARMS = {"this process": 0, "2 worker processes": 2}
SLOW_STEP_S = 1e-3


def slow_cartpole():
    """CartPole-v1 whose step also burns 1 ms of CPU: a stand-in for a simulator whose step
    costs more than a worker's round trip."""
    import gymnasium as gym

    class Slow(gym.Wrapper):
        def step(self, action):
            end = time.perf_counter() + SLOW_STEP_S
            while time.perf_counter() < end:
                pass
            return self.env.step(action)

    return Slow(gym.make("CartPole-v1").unwrapped)


def _register() -> None:
    import gymnasium as gym

    if "bench/SlowCartPole-v1" not in gym.registry:
        gym.register("bench/SlowCartPole-v1", entry_point=slow_cartpole, max_episode_steps=500)


def _rate(env: str, workers: int, rounds: int) -> float:
    import bcrl
    from bcrl.config import TrainConfig

    cfg = TrainConfig(env=env, algo="reinforce", granularity="episode", seeds=(0,),
                      num_envs=NUM_ENVS, episodes=NUM_ENVS * rounds, env_workers=workers,
                      kernel="jax", lr=1e-3)  # fmt: skip
    m = bcrl.train(cfg, progress=False).metrics
    first = m.iloc[NUM_ENVS - 1]  # the first round ends: compilation is behind
    steps = m["env_steps"].iloc[-1] - first["env_steps"]
    return float(steps / (m["wall_time_s"].iloc[-1] - first["wall_time_s"]))


def _start_s(env: str) -> float:
    """Starting 2 workers holding 8 envs and their first reset."""
    from bcrl import envs
    from bcrl.envs import host

    t = time.perf_counter()
    group = host.ProcessEnvs(envs.host_source(envs.resolve(env), 2), list(range(NUM_ENVS)), 2)
    group.reset(True)
    took = time.perf_counter() - t
    group.close()
    return took


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=20)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--out", default="benchmarks/host_envs.json")
    args = p.parse_args(argv)
    _register()
    arms = [(env, name, w) for env in ENVS for name, w in ARMS.items()]
    if importlib.util.find_spec("envpool"):
        arms += [(f"envpool:{env}", "envpool", 0) for env in ENVS[:2]]
    load_before = os.getloadavg()[0]
    rates: dict[str, dict[str, list[float]]] = {}
    for _ in range(args.repeats):
        for env, name, w in arms:
            key = env.removeprefix("envpool:")
            rates.setdefault(key, {}).setdefault(name, []).append(_rate(env, w, args.rounds))
    starts = {env: [_start_s(env) for _ in range(args.repeats)] for env in ENVS}
    out = {
        "machine": machine(load_before),
        "num_envs": NUM_ENVS,
        "rounds": args.rounds,
        "repeats": args.repeats,
        "env_steps_per_s": {
            env: {a: _summary(v) for a, v in r.items()} for env, r in rates.items()
        },
        "worker_start_s": {env: _summary(v) for env, v in starts.items()},
    }
    write_result(out, args.out)
    print("\n".join(markdown_table(out)))
    return 0


def _summary(v: list[float]) -> dict:
    return {"median": statistics.median(v), "min": min(v), "max": max(v)}


def markdown_table(out: dict) -> list[str]:
    """The results as docs/benchmarks.md shows them (a test compares the two)."""
    arms = list(ARMS) + ["envpool"]
    rows = ["| env | " + " | ".join(arms) + " | starting 2 workers |",
            "|---|" + "---:|" * (len(arms) + 1)]  # fmt: skip
    for env, r in out["env_steps_per_s"].items():
        base = r["this process"]["median"]
        cells = []
        for a in arms:
            if a not in r:
                cells.append("-" if env.startswith("bench/") else "not installed")
                continue
            s = r[a]
            ratio = "" if a == "this process" else f", {s['median'] / base:.2f}x"
            cells.append(f"{s['median']:,.0f} ({s['min']:,.0f}-{s['max']:,.0f}{ratio})")
        start = out["worker_start_s"][env]
        cells.append(f"{start['median']:.2f} s")
        rows.append(f"| {env} | " + " | ".join(cells) + " |")
    return rows


def winners(out: dict) -> dict[str, str]:
    """Per env, the arm with the higher median among this process and the worker processes
    (envpool steps other envs, so it is no default for a Gymnasium id)."""
    return {
        env: max(ARMS, key=lambda a: r[a]["median"]) for env, r in out["env_steps_per_s"].items()
    }


if __name__ == "__main__":
    raise SystemExit(main())
