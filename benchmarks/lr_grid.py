"""A tuning grid in one compiled program (#16 target 3), measured before it is built.

Today each learning rate is its own config, so its own compiled program: a panel's grid of R
rates x S seeds compiles R programs and trains R batches of S seeds. Here the rate is a traced
value (`optax.inject_hyperparams`), so one program trains all R x S lanes in one vmapped batch.
Side by side in one process, on gymnax CartPole, REINFORCE with baseline, backward, per step:

    python -m benchmarks.lr_grid [--episodes 100] [--out benchmarks/lr_grid.json]

Reports both wall times (compilation included: it is what a grid pays) and whether the lanes'
returns equal those of the per-rate runs (bit for bit, or the largest difference).
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

LRS = (1e-5, 3e-5, 1e-4, 3e-4, 1e-3)
SEEDS = (100, 101, 102, 103, 104)


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default="benchmarks/lr_grid.json")
    args = p.parse_args(argv)
    os.environ.setdefault("BCRL_COMPILE_CACHE", "0")  # both sides compile from scratch

    import jax
    import jax.numpy as jnp
    import optax

    from bcrl import TrainConfig, envs
    from bcrl.algos.reinforce import Reinforce
    from bcrl.episodes import GymnaxEpisodes
    from bcrl.metrics import metric_columns
    from bcrl.training import _seed_keys, train

    base = TrainConfig(
        env="gymnax:CartPole-v1",
        algo="reinforce-baseline",
        order="backward",
        kernel="jax",  # the JAX path, as its documented figures
        episodes=args.episodes,
        seeds=SEEDS,
    )
    t = time.perf_counter()
    per_rate = {lr: train(base.replace(lr=lr)).metrics for lr in LRS}
    separate = time.perf_counter() - t

    class TracedRate(Reinforce):
        """Adam with its rate in the optimizer state, so lanes may differ in it."""

        def __init__(self, cfg, spec):
            super().__init__(cfg, spec)
            adam = optax.inject_hyperparams(optax.adam)
            self.optimizers = {k: adam(learning_rate=cfg.lr) for k in self.optimizers}

        def _key(self):
            return (*super()._key(), "traced-rate")

    spec = envs.resolve(base.env)
    t = time.perf_counter()
    algo = TracedRate(base, spec)
    lanes = [(lr, s) for lr in LRS for s in SEEDS]
    init_keys, run_keys = _seed_keys([s for _, s in lanes])
    state = jax.vmap(algo.init)(init_keys)
    opt = {}
    for k, st in state.opt_state.items():  # one array per network: the block donates them
        rates = jnp.array([lr for lr, _ in lanes], jnp.float32)
        opt[k] = st._replace(hyperparams={**st.hyperparams, "learning_rate": rates})
    state = state._replace(opt_state=opt)
    episodes = GymnaxEpisodes(base, spec, algo, run_keys, metric_columns(base))  # training's blocks
    returns, done = [], 0
    while done < args.episodes:
        n = min(episodes.max_block, args.episodes - done)
        state, out = episodes.run(state, done, n)
        returns.append(out["return"])
        done += n
    grid_returns = np.concatenate(returns, axis=1)
    one_program = time.perf_counter() - t

    worst, equal = 0.0, True
    for i, (lr, s) in enumerate(lanes):
        m = per_rate[lr]
        ref = m[m.seed == s]["return"].to_numpy()
        equal &= bool(np.array_equal(ref, grid_returns[i]))
        worst = max(worst, float(np.abs(ref - grid_returns[i]).max()))
    out = {
        "grid": f"{len(LRS)} rates x {len(SEEDS)} seeds, {args.episodes} episodes",
        "separate_programs_s": round(separate, 2),
        "one_program_s": round(one_program, 2),
        "speedup": round(separate / one_program, 2),
        "returns_bit_identical": equal,
        "largest_return_difference": worst,
        "load": os.getloadavg()[0],
    }
    print(json.dumps(out, indent=2))
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
