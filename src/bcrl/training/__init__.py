"""The episodes loop over a batch of seeds: rollout -> update (in curriculum order) -> metrics.

Seeds train as one batch under `jax.vmap`. `train` runs a plan's batches (`plan.make_plan`:
env, algorithm and seed batches, worked out once); each batch's loop (`loop._episode_loop`)
runs blocks of episodes on one of two backends (`bcrl.episodes`: compiled gymnax blocks, or
Gymnasium episodes played on the host) and does what a block leaves (`loop._Hooks`). This
module starts a batch (keys, states, a resumed checkpoint) and assembles the result."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import pandas as pd

from bcrl import envs
from bcrl.algos import TrainState, fused
from bcrl.callbacks import Callbacks
from bcrl.config import TrainConfig, seeds_text
from bcrl.episodes import GymnasiumEpisodes, GymnaxEpisodes, env_bundle
from bcrl.io import agent, store
from bcrl.io.checkpoint import BatchProgress, Checkpointer
from bcrl.io.provenance import versions
from bcrl.metrics import solved_episode
from bcrl.training.loop import _episode_loop, _Hooks, _to_frame
from bcrl.training.plan import (
    TrainPlan,
    check_memory,
    compile_cache_dir,
    make_plan,
    parameter_bytes,
    preflight,
    seeds_per_batch,
    with_own_env,
)

# progress(done, total, mean return of the last 100 episodes): episodes, or env steps (the
# slowest seed's) where the config has a step budget
Progress = Callable[[int, int, float], None]

# Episode metrics as a sink sees them: (seeds, first episode, {column: (seeds, episodes) array}).
MetricsSink = Callable[[tuple, int, dict], None]


@dataclass(frozen=True)
class Snapshots:
    """Call `fn(seeds, episodes_done, state)` every `every` episodes with the state of those
    seeds (e.g. to save intermediate policies)."""

    every: int
    fn: Callable[[tuple, int, TrainState], None]


@dataclass
class TrainResult:
    config: TrainConfig
    spec: envs.EnvSpec
    metrics: pd.DataFrame  # one row per seed and episode; a diverged seed stops at divergence
    state: TrainState  # final per-seed state, leaves with a leading seed axis
    wall_time_s: float
    status: dict[int, str] = field(default_factory=dict)  # seed -> "done" | "diverged"
    # evaluation during training (cfg.eval_every > 0): bcrl.periodic_eval.COLUMNS rows
    evaluations: pd.DataFrame | None = None
    kernel: str = "jax"  # what ran the updates: "fused", "jax", or "jax (why auto fell back)"
    kernel_build: dict | None = None  # the fused kernel's build (fused.build_record), if used

    def solved(self) -> dict[int, int | None]:
        """Seed -> episodes until the 100-episode moving average reached the threshold."""
        return {
            s: solved_episode(g["return"].to_numpy(), self.spec.solve_threshold)
            for s, g in self.metrics.groupby("seed")
        }

    def summary(self) -> dict:
        return {
            "config": self.config.to_dict(),
            "env": self.spec.__dict__,
            "status": {str(k): v for k, v in self.status.items()},
            "solved_episode": {str(k): v for k, v in self.solved().items()},
            "wall_time_s": self.wall_time_s,
            "versions": versions(),
            **({"kernel_build": self.kernel_build} if self.kernel_build else {}),
        }

    def save(self, out: str | Path) -> None:
        """The metrics and the config (what `bcrl train --out` writes); the policies are
        `save_agent`'s."""
        store.write_train_folder(Path(out), self.summary(), self.metrics, self.evaluations)

    @property
    def acting_params(self) -> dict:
        """The per-seed parameters of the network that acts (policy, or DQN's Q network)."""
        from bcrl.algos import acting_network

        return self.state.params[acting_network(self.config)]

    def save_agent(self, out: str | Path) -> None:
        """Each seed's final policy, as `bcrl train --save` writes it (`bcrl.load`,
        `bcrl evaluate` and `bcrl render` read it)."""
        agent.save(
            out,
            self.config,
            self.spec,
            self.acting_params,
            metrics=self.metrics,
            evaluations=self.evaluations,
        )


# A fresh state's programs compile at XLA's optimization level 1: in about half the time of
# the default, to the same bits (tests/training/test_init_compile.py checks every algorithm);
# level 0 gives other bits, and so do levels 1 and 2 for the training block.
QUICK_COMPILE = {"xla_backend_optimization_level": 1}


@partial(jax.jit, compiler_options=QUICK_COMPILE)
def _seed_keys(seeds) -> tuple[jax.Array, jax.Array]:
    keys = jax.vmap(lambda s: jax.random.split(jax.random.PRNGKey(s)))(jnp.asarray(seeds))
    return keys[:, 0], keys[:, 1]  # init keys, run keys


# One compiled program each, not dozens of eagerly dispatched ops (~50 ms to compile apiece,
# none worth a cache file): most of a repeated run's start-up.
@partial(jax.jit, static_argnums=0, compiler_options=QUICK_COMPILE)
def _init_states(algo, init_keys) -> TrainState:
    return jax.vmap(algo.init)(init_keys)


@partial(jax.jit, static_argnums=1)
def _first_seeds(state, n: int):
    return jax.tree.map(lambda x: x[:n], state)


def train(
    cfg: TrainConfig | TrainPlan,
    progress: Progress | None = None,
    checkpoint: Checkpointer | None = None,
    resume: bool = False,
    log: MetricsSink | None = None,
    snapshots: Snapshots | None = None,
    env=None,
    callbacks=None,
) -> TrainResult:
    """Train every seed of `cfg` (a config, or its `make_plan`), in vmapped batches of
    `seeds_per_batch` seeds; returns metrics and the final states. Results do not depend on
    the batching.

    With a `checkpoint`, each batch saves every `checkpoint.every` episodes; `resume=True`
    continues from the saved checkpoints and gives the same metrics as an uninterrupted run.
    `log` receives each block of new episode metrics as it is made (TensorBoard), and, if it
    has an `evaluation(rows)` method, each evaluation's rows; `snapshots` sees the state every
    N episodes. `env`: your own env, registered under `cfg.env` first (`envs.register`: a
    gymnax Environment, or (env, params), under a gymnax: id, or a callable returning a
    Gymnasium env). `callbacks`: `bcrl.callbacks.Callback`s, told each episode and
    evaluation; one that returns False ends its batch's training (`bcrl.callbacks`)."""
    the_plan = cfg if isinstance(cfg, TrainPlan) else make_plan(cfg, env)
    cfg, spec, algo, groups = the_plan.cfg, the_plan.spec, the_plan.algo, the_plan.batches
    columns = the_plan.columns
    cfg.check_intervals(
        checkpoint_every=checkpoint.every if checkpoint else None,
        save_every=snapshots.every if snapshots else None,
    )
    t0 = time.perf_counter()
    parts, evaluations = [], []
    if checkpoint:
        checkpoint.bind(cfg)
    unit = cfg.total_steps or cfg.episodes  # what progress counts: env steps under a budget
    for g, seeds in enumerate(groups):
        offset = g * unit

        def group_progress(done, total, ma, offset=offset):
            assert progress is not None  # only passed on where there is one
            progress(offset + done, unit * len(groups), ma)

        bar = group_progress if progress else None
        evaluator = _evaluator(cfg, spec, algo)
        hooks = _Hooks(
            tuple(seeds), columns, checkpoint, log, snapshots, evaluator, algo.acting,
            cfg.total_steps, cfg.num_envs, Callbacks(callbacks, seeds) if callbacks else None,
        )  # fmt: skip
        parts.append(_train_batch(cfg, spec, algo, seeds, bar, t0, hooks, resume))
        evaluations.append(evaluator)
    if checkpoint and not checkpoint.keep:  # kept until every batch is done: a resumed
        for seeds in groups:  # call retrains none twice
            checkpoint.clear(seeds)
    states, blocks = zip(*parts, strict=True)
    state = jax.tree.map(lambda *x: jnp.concatenate(x), *states)
    frames = [
        _to_frame(seeds, r, columns, cfg.total_steps, cfg.num_envs)
        for seeds, r in zip(groups, blocks, strict=True)
    ]
    metrics = pd.concat([f for f, _ in frames], ignore_index=True)
    status = {s: v for _, st in frames for s, v in st.items()}
    evals = None
    if cfg.eval_every:
        ends = metrics.groupby("seed")["episode"].max().add(1).to_dict()
        evals = pd.concat([e.frame(ends) for e in evaluations], ignore_index=True)
    return TrainResult(
        cfg,
        spec,
        metrics,
        state,
        time.perf_counter() - t0,
        status,
        evals,
        kernel_text(algo),
        kernel_build(algo),
    )


def kernel_text(algo) -> str:
    """'fused', 'jax', or 'jax (why)' where --kernel auto fell back to the JAX path."""
    kernel, why = getattr(algo, "kernel", "jax"), getattr(algo, "kernel_why", None)
    return kernel if why is None else f"{kernel} ({why})"


def kernel_build(algo) -> dict | None:
    """The fused kernel's build record where it trained, else None."""
    if getattr(algo, "kernel", "jax") != "fused":
        return None
    return fused.build_record()


def _evaluator(cfg, spec, algo):
    if not cfg.eval_every:
        return None
    from bcrl.periodic_eval import Evaluator

    bundle = env_bundle(spec) if spec.backend == "gymnax" else None
    return Evaluator(cfg, spec, algo, bundle)


def _train_batch(cfg, spec, algo, seeds, progress, t0, hooks, resume=False):
    """One vmapped batch of seeds. XLA picks other kernels for a batch of one (rounding differs
    in the last bit), so a lone seed runs beside a discarded copy of itself: its numbers then
    equal those in any batch."""
    batch = seeds if len(seeds) > 1 else seeds * 2
    init_keys, run_keys = _seed_keys(jnp.asarray(batch))
    state = _init_states(algo, init_keys)
    if cfg.init_from is not None:  # a saved agent's policies, per seed; the rest fresh
        params = {**state.params, algo.acting: agent.starting_policies(cfg, spec, batch)}
        state = state._replace(params=params)
    start = BatchProgress(0, state)
    if hooks.checkpoint and resume:
        saved = hooks.checkpoint.load(seeds, state, hooks.columns)
        if saved is not None:  # one line per batch: each resumes from its own checkpoint
            start = saved
            print(
                f"{seeds_text(seeds)}: resumed at episode {start.episodes_done} of {cfg.episodes}",
                flush=True,
            )
    if hooks.evaluator:
        hooks.evaluator.rows = list(start.evals)
    if start.finished:
        state, blocks = start.state, start.blocks
    else:
        episodes = (
            GymnaxEpisodes(cfg, spec, algo, run_keys, hooks.columns)
            if spec.backend == "gymnax"
            else GymnasiumEpisodes(
                cfg, spec, algo, run_keys, batch, start.extra, len(seeds), hooks.columns
            )
        )
        state, blocks = _episode_loop(cfg, episodes, start, len(seeds), progress, t0, hooks)
        if hooks.checkpoint:
            done = sum(map(len, blocks))
            wall = float(blocks[-1].wall[-1]) if blocks else 0.0
            extra = episodes.extra() if callable(episodes.extra) else episodes.extra
            hooks.checkpoint.save(
                seeds,
                BatchProgress(done, state, blocks, wall, extra or {}, True, hooks.eval_rows()),
                hooks.columns,
            )
    return _first_seeds(state, len(seeds)), blocks


__all__ = [
    "MetricsSink", "Progress", "Snapshots", "TrainPlan", "TrainResult", "check_memory",
    "compile_cache_dir", "kernel_build", "kernel_text", "make_plan", "parameter_bytes",
    "preflight", "seeds_per_batch", "train", "with_own_env",
]  # fmt: skip
