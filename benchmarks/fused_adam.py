"""One fused optimizer pass over all leaves (#16, "cheaper wins" before a C++ kernel): Adam on
the parameters flattened into one vector (`optax.flatten`) against Adam per leaf, per-step
REINFORCE with baseline on a fixed 500-step episode, 1 seed, side by side in one process.

    python -m benchmarks.fused_adam [--out benchmarks/fused_adam.json]
"""

import os
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

from bcrl import TrainConfig, envs
from bcrl.algos import make_algorithm
from bcrl.core.trajectory import Trajectory
from benchmarks import write_result

T = 500


def main(argv=None) -> int:
    out_path = (argv or sys.argv[1:] + ["--out", "benchmarks/fused_adam.json"])[1]
    spec = envs.resolve("gymnax:CartPole-v1")
    rng = np.random.default_rng(0)
    traj = Trajectory(
        obs=jnp.asarray(rng.normal(size=(T, 4)), jnp.float32),
        actions=jnp.asarray(rng.integers(0, 2, T), jnp.int32),
        rewards=jnp.ones(T, jnp.float32),
        length=jnp.int32(T),
        terminated=jnp.bool_(True),
        last_obs=jnp.zeros(4, jnp.float32),
    )
    cfg = TrainConfig(
        env="gymnax:CartPole-v1", algo="reinforce-baseline", order="backward", kernel="jax"
    )
    contenders, params = {}, {}
    for name in ("adam per leaf", "adam flattened"):
        algo = make_algorithm(cfg, spec)
        if name == "adam flattened":
            algo.optimizers = {k: optax.flatten(optax.adam(cfg.lr)) for k in algo.optimizers}
        state = algo.init(jax.random.PRNGKey(0))
        f = jax.jit(algo.update)
        new, _ = f(state, traj, jnp.int32(0), jax.random.PRNGKey(1))  # compile
        params[name] = jax.block_until_ready(new.params)
        contenders[name] = (f, state)
    rates: dict[str, list[float]] = {n: [] for n in contenders}
    for _ in range(5):
        for name, (f, state) in contenders.items():
            t = time.perf_counter()
            for _ in range(10):
                new, _ = f(state, traj, jnp.int32(0), jax.random.PRNGKey(1))
            jax.block_until_ready(new)
            rates[name].append(10 * T / (time.perf_counter() - t))
    a, b = (jax.tree.leaves(params[n]) for n in contenders)
    out = {
        "load": os.getloadavg()[0],
        "updates_per_s": {
            n: {"median": statistics.median(r), "min": min(r), "max": max(r)}
            for n, r in rates.items()
        },
        "max_param_diff_after_one_sweep": max(
            float(np.max(np.abs(np.asarray(x) - np.asarray(y)))) for x, y in zip(a, b, strict=True)
        ),
    }
    out["ratio_flattened_over_per_leaf"] = (
        out["updates_per_s"]["adam flattened"]["median"]
        / out["updates_per_s"]["adam per leaf"]["median"]
    )
    write_result(out, out_path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
