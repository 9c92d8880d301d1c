"""Side-by-side benchmark of bcrl against the PyTorch eager loop a user would write.

    python -m benchmarks.run [--size tiny|full] [--repeats 3] [--out benchmarks/results.json]

Contenders alternate within one process; each figure is the median of the repeats (min-max
shown). Rates are steady-state: compilation happens in a warm-up before the timed repeats,
except in the whole-process section, where each repeat is a fresh process timed from the shell
(start-up, imports and loading the compiled programs included; a warm-up run fills the
compilation cache it then reads, as a user's second run finds it).
Needs the `bench` extra (torch==2.13.0, the CPU build).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import bcrl
from bcrl import envs
from bcrl.algos import make_algorithm
from bcrl.core.returns import discounted_returns
from bcrl.core.trajectory import Trajectory
from bcrl.io import provenance
from bcrl.io.provenance import versions

SIZES = {
    # episode length of the update benchmark, e2e episodes (CartPole, LunarLander), seeds
    "tiny": {
        "T": 20,
        "cartpole_episodes": 4,
        "whole_episodes": 3,
        "lunar_episodes": 1,
        "seeds": 2,
        "memory_seeds": 2,
    },
    "full": {
        "T": 500,
        "cartpole_episodes": 60,
        "whole_episodes": 400,
        "lunar_episodes": 6,
        "seeds": 10,
        "memory_seeds": 32,
    },
}


def fixed_episode(T: int, obs_dim: int = 4, seed: int = 0):
    rng = np.random.default_rng(seed)
    return (
        rng.normal(size=(T, obs_dim)).astype(np.float32),
        rng.integers(0, 2, T),
        np.ones(T, np.float32),
    )


# ---- per-step update rate -------------------------------------------------------------------


def bcrl_update_fn(n_seeds: int, T: int, kernel: str = "jax"):
    """A jitted batched update of bcrl on a fixed T-step episode; returns (run, n_updates).
    kernel: "jax" (the JAX path) or "fused" (what --kernel auto takes here)."""
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", seeds=tuple(range(n_seeds)), kernel=kernel)
    algo = make_algorithm(cfg, envs.EnvSpec("bench", "gymnax", "bench", 4, 2, T, None))
    state = jax.vmap(algo.init)(jax.random.split(jax.random.PRNGKey(0), n_seeds))
    obs, act, rew = fixed_episode(T)
    traj = Trajectory(
        jnp.tile(obs, (n_seeds, 1, 1)),
        jnp.tile(jnp.asarray(act, jnp.int32), (n_seeds, 1)),
        jnp.tile(rew, (n_seeds, 1)),
        jnp.full(n_seeds, T, jnp.int32),
        jnp.ones(n_seeds, bool),
        jnp.zeros((n_seeds, 4), jnp.float32),
    )
    update = jax.jit(jax.vmap(algo.update, in_axes=(0, 0, None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(1), n_seeds)
    holder = [state]

    def run():
        holder[0], _ = update(holder[0], traj, jnp.int32(0), keys)
        jax.block_until_ready(holder[0])

    return run, T * n_seeds


def torch_update_fn(T: int, threads: int | None = None):
    import torch

    from benchmarks.torch_reference import Agent

    agent = Agent(4, 2)
    obs, act, rew = fixed_episode(T)
    default = torch.get_num_threads()

    def run():
        torch.set_num_threads(threads or default)
        try:
            agent.train_episode(list(obs), list(act), list(rew))
        finally:
            torch.set_num_threads(default)

    return run, T


# ---- end to end -----------------------------------------------------------------------------


def bcrl_e2e(env_id: str, seeds: int, episodes: int, kernel: str = "jax"):
    cfg = bcrl.TrainConfig(
        env=env_id,
        algo="reinforce-baseline",
        order="backward",
        kernel=kernel,
        episodes=episodes,
        seeds=tuple(range(seeds)),
        episodes_per_call=episodes,
    )

    def run():
        r = bcrl.train(cfg)
        return int(r.metrics["length"].sum()) / r.wall_time_s

    return run


def whole_process(seeds: int, episodes: int, cache_env: dict, *extra: str):
    """A fresh `bcrl train` process (gymnax CartPole, backward REINFORCE with baseline, default
    options plus `extra`): its env steps/s timed from the shell; refuses to count a run whose
    kernel is not the one asked for (`--kernel auto` must take the fused kernel here)."""
    from benchmarks.startup import bcrl_process

    want = extra[-1] if extra else "fused"

    def run():
        out = bcrl_process(episodes, seeds, cache_env, extra)
        if out["kernel"] != want:
            raise RuntimeError(f"expected kernel {want!r}, the run said {out['kernel']!r}")
        return out["steps_per_s"]

    return run


def torch_whole_process(seeds: int, episodes: int):
    from benchmarks.startup import torch_process

    return lambda: torch_process(episodes, seeds)["steps_per_s"]


def one_thread(run):
    """`run` with the fused kernel's seeds on one thread (BCRL_FUSED_THREADS=1)."""

    def wrapped():
        old = os.environ.get("BCRL_FUSED_THREADS")
        os.environ["BCRL_FUSED_THREADS"] = "1"
        try:
            return run()
        finally:
            if old is None:
                del os.environ["BCRL_FUSED_THREADS"]
            else:
                os.environ["BCRL_FUSED_THREADS"] = old

    return wrapped


def env_floor(env_id: str):
    """The env's own step rate (random actions, no policy, no learning): the floor."""
    from benchmarks.floor import raw_step_rate

    steps = 200_000 if env_id.startswith("gymnax:") else 5_000  # compiled: more to time
    return lambda: raw_step_rate(env_id, steps=steps)


def rollout_floor(env_id: str, seeds: int, episodes: int):
    """What bcrl's Gymnasium path cannot go below: its host rollouts (the envs' steps and the
    NumPy policy forward for all seeds, as training plays them), no learning. The issue's
    floor; `env_floor` (random actions, no policy) is the env's own rate."""
    from functools import partial

    import jax
    import numpy as np

    from bcrl import envs
    from bcrl.algos import make_algorithm
    from bcrl.envs.rollout import GymnasiumRollout

    cfg = bcrl.TrainConfig(env=env_id, algo="reinforce-baseline", seeds=tuple(range(seeds)))
    spec = envs.resolve(env_id)
    algo = make_algorithm(cfg, spec)
    states = jax.vmap(algo.init)(jax.random.split(jax.random.PRNGKey(0), seeds))
    policy = jax.tree.map(np.asarray, algo.acting_params(states))

    def run():
        rollout = GymnasiumRollout(
            partial(envs.make_gymnasium, spec),
            range(seeds),
            spec.max_steps,
            spec.obs_dim,
            cfg.activation,
            algo.dist,
        )
        t0, steps = time.perf_counter(), 0
        for _ in range(episodes):
            steps += int(rollout.collect(policy).length.sum())
        rollout.close()
        return steps / (time.perf_counter() - t0)

    return run


def torch_e2e(env_id: str, seeds: int, episodes: int):
    from benchmarks import torch_reference

    def run():
        steps = secs = 0.0
        for s in range(seeds):  # one seed after another, as a user's script does
            out = torch_reference.train(env_id, s, episodes)
            steps, secs = steps + out["env_steps"], secs + out["seconds"]
        return steps / secs

    return run


# ---- checks, machine ------------------------------------------------------------------------


def same_math_check(T: int) -> dict:
    """Both contenders on one fixed episode from the same initial weights: equal returns, and
    equal parameters after one episode of backward per-step updates."""
    from benchmarks.torch_reference import Agent, load_flax_params
    from benchmarks.torch_reference import discounted_returns as torch_returns

    obs, act, rew = fixed_episode(T)
    rew = np.linspace(0.5, 1.5, T).astype(np.float32)
    g_bcrl = np.asarray(discounted_returns(jnp.asarray(rew), jnp.ones(T, bool), 0.99))
    g_torch = np.asarray(torch_returns(list(map(float, rew)), 0.99))
    spec = envs.EnvSpec("bench", "gymnax", "bench", 4, 2, T, None)
    algo = make_algorithm(bcrl.TrainConfig(lr=1e-3, kernel="jax"), spec)
    state = algo.init(jax.random.PRNGKey(3))
    traj = Trajectory(
        jnp.asarray(obs),
        jnp.asarray(act, jnp.int32),
        jnp.asarray(rew),
        jnp.int32(T),
        jnp.bool_(True),
        jnp.zeros(4, jnp.float32),
    )
    new, _ = algo.update(state, traj, jnp.int32(0), jax.random.PRNGKey(0))
    agent = Agent(4, 2, lr=1e-3)
    load_flax_params(agent.policy, state.params["policy"])
    load_flax_params(agent.value, state.params["value"])
    agent.train_episode(list(obs), list(act), list(rew))
    w_bcrl = np.asarray(new.params["policy"]["params"]["Dense_0"]["kernel"])
    w_torch = agent.policy[0].weight.detach().numpy().T
    w_start = np.asarray(state.params["policy"]["params"]["Dense_0"]["kernel"])
    moved = float(np.abs(w_bcrl - w_start).max())
    return {
        "returns_max_abs_diff": float(np.abs(g_bcrl - g_torch).max()),
        "params_max_abs_diff_after_episode": float(np.abs(w_bcrl - w_torch).max()),
        "params_max_abs_change": moved,
    }


def machine() -> dict:
    return {**provenance.machine(), "python": platform.python_version(), **versions()}


def peak_memory_mib(seeds: int, episodes: int) -> float:
    """Peak RSS of a fresh `bcrl train` process on gymnax CartPole with `seeds` seeds."""
    code = (
        "import bcrl, resource; bcrl.train(bcrl.TrainConfig(env='gymnax:CartPole-v1', "
        f"episodes={episodes}, seeds=tuple(range({seeds})), episodes_per_call=25, kernel='jax')); "
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    return int(out.stdout.strip().splitlines()[-1]) / 1024


def summarize(rates: list[float]) -> dict:
    return {
        "median": statistics.median(rates),
        "min": min(rates),
        "max": max(rates),
        "repeats": len(rates),
    }


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--size", choices=sorted(SIZES), default="full")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default="benchmarks/results.json")
    p.add_argument(
        "--skip",
        default="",
        help="comma-separated sections to skip: updates,cartpole,whole,lunar,memory",
    )
    args = p.parse_args(argv)
    size, skip = SIZES[args.size], set(filter(None, args.skip.split(",")))
    results = {
        "machine": machine(),
        "size": args.size,
        "check": same_math_check(size["T"]),
        "rows": [],
    }

    def section(name, contenders, unit, baseline, cold=()):
        """`cold`: contenders run without a warm-up (fresh processes with nothing to warm)."""
        runs = {label: make() for label, make in contenders}
        for label, run in runs.items():
            if label not in cold:
                run()  # warm-up: compilation, lazy initialisation, caches
        rates = {label: [] for label in runs}
        for i in range(args.repeats):  # alternate the contenders
            for label, run in runs.items():
                rates[label].append(run())
            # the finished sections and this one's repeats so far, should a long run stop
            partial = Path(args.out).with_suffix(".partial.json")
            partial.parent.mkdir(parents=True, exist_ok=True)
            now = {"section": name, "repeats": i + 1, "rates": rates}
            partial.write_text(json.dumps({**results, "running": now}, indent=1) + "\n")
        base = statistics.median(rates[baseline])
        for label, rs in rates.items():
            row = {
                "section": name,
                "contender": label,
                "unit": unit,
                **summarize(rs),
                "ratio_vs_torch": statistics.median(rs) / base,
            }
            results["rows"].append(row)

    T = size["T"]
    fused = _fused_available()
    if "updates" not in skip:
        contenders = [
            ("pytorch eager, 1 seed", lambda: _as_rate(*torch_update_fn(T))),
            ("pytorch eager, 1 seed, 1 thread", lambda: _as_rate(*torch_update_fn(T, threads=1))),
            ("bcrl, 1 seed", lambda: _as_rate(*bcrl_update_fn(1, T))),
            *(
                [("bcrl fused kernel, 1 seed", lambda: _as_rate(*bcrl_update_fn(1, T, "fused")))]
                if fused
                else []
            ),
            (
                f"bcrl, {size['seeds']} seeds (all seeds)",
                lambda: _as_rate(*bcrl_update_fn(size["seeds"], T)),
            ),
        ]
        section(
            "per-step updates/s (policy+value, 2x128, Adam)",
            contenders,
            "updates/s",
            "pytorch eager, 1 seed",
        )
    n = size["seeds"]
    if "cartpole" not in skip:
        e = size["cartpole_episodes"]
        section(
            f"end to end, CartPole-v1, {n} seeds, {e} episodes",
            [
                ("pytorch + gymnasium", lambda: torch_e2e("CartPole-v1", n, e)),
                ("bcrl gymnax", lambda: bcrl_e2e("gymnax:CartPole-v1", n, e)),
                *(
                    [
                        (
                            "bcrl gymnax, fused kernel",
                            lambda: bcrl_e2e("gymnax:CartPole-v1", n, e, "fused"),
                        )
                    ]
                    if fused
                    else []
                ),
                ("bcrl gymnasium", lambda: bcrl_e2e("CartPole-v1", n, e)),
            ],
            "env steps/s",
            "pytorch + gymnasium",
        )
    if "whole" not in skip:
        import tempfile

        e = size["whole_episodes"]
        with tempfile.TemporaryDirectory() as d:
            cache_env = {**os.environ, "BCRL_CACHE_DIR": str(Path(d) / "cache")}
            torch_label = f"pytorch + gymnasium, {n} seeds one after another"
            section(
                f"whole process, gymnax CartPole-v1, {n} seeds, {e} episodes",
                [
                    (torch_label, lambda: torch_whole_process(n, e)),
                    *(
                        [
                            (
                                "bcrl train (kernel auto: fused)",
                                lambda: whole_process(n, e, cache_env),
                            )
                        ]
                        if fused
                        else []
                    ),
                    (
                        "bcrl train --kernel jax",
                        lambda: whole_process(n, e, cache_env, "--kernel", "jax"),
                    ),
                    (  # the env's own rate, compiled: a reference, not a whole process
                        "env only (compiled, random actions, 10 envs)",
                        lambda: env_floor("gymnax:CartPole-v1"),
                    ),
                ],
                "env steps/s",
                torch_label,
                cold=(torch_label,),
            )
    if "lunar" not in skip:
        e = size["lunar_episodes"]
        section(
            f"end to end, LunarLander-v3, {n} seeds, {e} episodes",
            [
                ("pytorch + gymnasium", lambda: torch_e2e("LunarLander-v3", n, e)),
                ("bcrl gymnasium", lambda: bcrl_e2e("LunarLander-v3", n, e)),
                *(
                    [
                        (
                            "bcrl gymnasium, fused kernel",
                            lambda: bcrl_e2e("LunarLander-v3", n, e, "fused"),
                        ),
                        (  # the seeds' updates on one thread, as before they were split
                            "bcrl gymnasium, fused kernel, 1 thread",
                            lambda: one_thread(bcrl_e2e("LunarLander-v3", n, e, "fused")),
                        ),
                    ]
                    if fused
                    else []
                ),
                (
                    "host rollouts only (envs + policy forward, no learning)",
                    lambda: rollout_floor("LunarLander-v3", n, e),
                ),
                ("env only (random actions, no policy)", lambda: env_floor("LunarLander-v3")),
            ],
            "env steps/s",
            "pytorch + gymnasium",
        )
    if "memory" not in skip:
        results["peak_rss_mib"] = {
            f"{size['memory_seeds']} seeds gymnax CartPole": peak_memory_mib(
                size["memory_seeds"], 50
            )
        }
    results["self_peak_rss_mib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print_table(results)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(results, indent=2) + "\n")
    print(f"wrote {args.out}")
    return results


def _fused_available() -> bool:
    """The fused kernel builds here (a C++ compiler): its contenders run; else they are left out."""
    from bcrl.algos import fused
    from bcrl.errors import ConfigError

    try:
        fused.ensure_built()
        return True
    except ConfigError as e:
        print(f"fused kernel contenders left out: {e}", file=sys.stderr)
        return False


def _as_rate(run, n_work):
    def rate():
        t = time.perf_counter()
        run()
        return n_work / (time.perf_counter() - t)

    return rate


def print_table(results: dict) -> None:
    print(f"machine: {results['machine']['cpu']}, {results['machine']['cores']} cores")
    print(f"check: {results['check']}")
    section = None
    for row in results["rows"]:
        if row["section"] != section:
            section = row["section"]
            print(f"\n{section}")
            print(f"  {'contender':<52}{'median':>12}{'min-max':>24}{'vs torch':>10}")
        print(
            f"  {row['contender']:<52}{row['median']:>12,.0f}"
            f"{row['min']:>12,.0f}-{row['max']:<11,.0f}{row['ratio_vs_torch']:>9.1f}x"
        )
    if "peak_rss_mib" in results:
        print(f"\npeak RSS: {results['peak_rss_mib']}")


def markdown_table(results: dict) -> list[str]:
    """The results as the table at the top of docs/benchmarks.md (a test compares the two)."""
    out = [
        "| section | contender | median | min-max | vs PyTorch |",
        "|---|---|---:|---:|---:|",
    ]
    section = None
    for row in results["rows"]:
        head = row["section"] if row["section"] != section else ""
        section = row["section"]
        out.append(
            f"| {head} | {row['contender']} | {row['median']:,.0f} | "
            f"{row['min']:,.0f}-{row['max']:,.0f} | {row['ratio_vs_torch']:.1f}x |"
        )
    return out


if __name__ == "__main__":
    main()
