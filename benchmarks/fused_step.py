"""#16's fused per-step kernel against its decision gate: one episode of per-step REINFORCE
with baseline (2x128 ReLU, categorical policy, Adam) with `--kernel fused` (one XLA FFI call
into C++, `bcrl/algos/fused_episode.cc`) against bcrl's JAX path (`--kernel jax`), both
`Reinforce.update` jitted, on a fixed 500-step episode, 1 seed, side by side in one process.
It checks first that both paths end the sweep at the same parameters (float32 tolerance), in
both orders, then times them. The gate (#16): keep the kernel only if it is at least 2x the
JAX path at 1 seed. `--algo a2c`: A2C with --n-steps 1 (#22), whose targets read the value
net at s_t+1 as it is at each step: one more forward pass per step on both paths.

    python -m benchmarks.fused_step [--algo reinforce-baseline|a2c] [--out FILE]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import jax
import jax.numpy as jnp
import numpy as np

from bcrl import TrainConfig, envs
from bcrl.algos import make_algorithm
from bcrl.core.trajectory import Trajectory
from benchmarks import write_result

T = 500
SEEDS = 10  # updates/s count every seed's updates


def episode() -> Trajectory:
    rng = np.random.default_rng(0)
    return Trajectory(
        obs=jnp.asarray(rng.normal(size=(T, 4)), jnp.float32),
        actions=jnp.asarray(rng.integers(0, 2, T), jnp.int32),
        rewards=jnp.ones(T, jnp.float32),
        length=jnp.int32(T),
        terminated=jnp.bool_(True),
        last_obs=jnp.zeros(4, jnp.float32),
    )


ALGOS = {  # --algo: the config's own options, the default results file
    "reinforce-baseline": ({}, "benchmarks/fused_step.json"),
    "a2c": ({"n_steps": 1}, "benchmarks/fused_step_a2c.json"),
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", choices=sorted(ALGOS), default="reinforce-baseline")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    options, default_out = ALGOS[args.algo]
    spec = envs.resolve("gymnax:CartPole-v1")
    traj = episode()
    key = jax.random.PRNGKey(1)
    agreement = {}
    contenders = {}
    for order in ("backward", "forward"):
        cfg = TrainConfig(
            env="gymnax:CartPole-v1", algo=args.algo, order=order, kernel="jax", **options
        )
        algo = make_algorithm(cfg, spec)
        state = algo.init(jax.random.PRNGKey(0))
        jax_path = jax.jit(algo.update)
        fused = jax.jit(make_algorithm(cfg.replace(kernel="fused"), spec).update)
        ref, _ = jax_path(state, traj, jnp.int32(0), key)
        got, _ = fused(state, traj, jnp.int32(0), key)
        diffs = [
            float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
            for x, y in zip(jax.tree.leaves(ref.params), jax.tree.leaves(got.params), strict=True)
        ]
        scale = max(float(np.max(np.abs(np.asarray(x)))) for x in jax.tree.leaves(ref.params))
        moved = max(
            float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
            for x, y in zip(jax.tree.leaves(ref.params), jax.tree.leaves(state.params), strict=True)
        )
        agreement[order] = {
            "max_abs_param_diff": max(diffs),
            "largest_param": scale,
            "largest_move_in_the_sweep": moved,
        }
        if order == "backward":
            ten = jax.vmap(algo.init)(jax.random.split(jax.random.PRNGKey(0), SEEDS))
            batched = jax.vmap(algo.update, in_axes=(0, None, None, None))
            batched_fused = jax.vmap(
                make_algorithm(cfg.replace(kernel="fused"), spec).update,
                in_axes=(0, None, None, None),
            )
            contenders = {
                "jax path": (jax_path, state, 1),
                "fused ffi": (fused, state, 1),
                "jax path, 10 seeds": (jax.jit(batched), ten, SEEDS),
                "fused ffi, 10 seeds": (jax.jit(batched_fused), ten, SEEDS),
            }
    rates: dict[str, list[float]] = {n: [] for n in contenders}
    for _ in range(7):
        for name, (f, state, seeds) in contenders.items():
            f(state, traj, jnp.int32(0), key)  # compiled before the clock starts
            t = time.perf_counter()
            for _ in range(10 if seeds == 1 else 2):
                new, _ = f(state, traj, jnp.int32(0), key)
            jax.block_until_ready(new)
            sweeps = 10 if seeds == 1 else 2
            rates[name].append(sweeps * T * seeds / (time.perf_counter() - t))
    out = {
        "load": os.getloadavg()[0],
        "network": "2x128 ReLU, CartPole (4 inputs, 2 actions), Adam",
        "algo": args.algo,
        "options": options,
        "updates_per_s": {
            n: {"median": statistics.median(r), "min": min(r), "max": max(r)}
            for n, r in rates.items()
        },
        "agreement_after_one_500_step_sweep": agreement,
    }
    med = {n: r["median"] for n, r in out["updates_per_s"].items()}
    out["ratio_fused_over_jax"] = med["fused ffi"] / med["jax path"]
    out["ratio_fused_over_jax_10_seeds"] = med["fused ffi, 10 seeds"] / med["jax path, 10 seeds"]
    write_result(out, args.out or default_out)
    return 0


def markdown_table(out: dict) -> list[str]:
    """The results as docs/benchmarks.md shows them (a test compares the two)."""
    rows = ["| contender | updates/s, median | min-max |", "|---|---:|---:|"]
    for name, r in out["updates_per_s"].items():
        rows.append(f"| {name} | {r['median']:,.0f} | {r['min']:,.0f}-{r['max']:,.0f} |")
    rows.append(
        f"| fused / JAX path | {out['ratio_fused_over_jax']:.2f}x at 1 seed, "
        f"{out['ratio_fused_over_jax_10_seeds']:.2f}x at 10 | |"
    )
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
