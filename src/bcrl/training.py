"""The episodes loop over a batch of seeds: rollout -> update (in curriculum order) -> metrics.

Seeds train as one batch under `jax.vmap`. The loop (`_episode_loop`) runs blocks of episodes
on one of two backends (`bcrl.episodes`: compiled gymnax blocks, or Gymnasium episodes played
on the host) and does what a block leaves: checkpoints, metric sinks, snapshots, evaluation,
the step budget and the all-diverged stop.

One job: the training loop of `bcrl.train`, from its plan (`TrainPlan`: env, algorithm and
seed batches, worked out once) to its result. It is one module (~580 lines) because the loop,
the hooks it calls and the batch bookkeeping that makes results independent of batching and
resumable bit for bit all read the same private state (`BatchProgress`, `_Hooks`); split
apart, each piece would export that state. The pre-flight checks (memory, compilation cache,
the default seed batch) and `kernel_text` are the only separable parts, and are short.
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from bcrl import cache, envs
from bcrl.algos import Algorithm, TrainState, fused, make_algorithm
from bcrl.callbacks import CallbackError, Callbacks
from bcrl.config import TrainConfig, seeds_text
from bcrl.envs import host
from bcrl.episodes import GymnasiumEpisodes, GymnaxEpisodes, env_bundle
from bcrl.errors import ConfigError
from bcrl.io import agent, store
from bcrl.io.checkpoint import BatchProgress, Checkpointer
from bcrl.io.provenance import versions
from bcrl.metrics import Block, metric_columns, solved_episode

# progress(episodes_done, total, mean over seeds of the 100-episode moving average so far)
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


@jax.jit
def _seed_keys(seeds) -> tuple[jax.Array, jax.Array]:
    keys = jax.vmap(lambda s: jax.random.split(jax.random.PRNGKey(s)))(jnp.asarray(seeds))
    return keys[:, 0], keys[:, 1]  # init keys, run keys


# One compiled program each, not dozens of eagerly dispatched ops (~50 ms to compile apiece,
# none worth a cache file): most of a repeated run's start-up.
@partial(jax.jit, static_argnums=0)
def _init_states(algo, init_keys) -> TrainState:
    return jax.vmap(algo.init)(init_keys)


@partial(jax.jit, static_argnums=1)
def _first_seeds(state, n: int):
    return jax.tree.map(lambda x: x[:n], state)


@dataclass(frozen=True)
class TrainPlan:
    """What a training call works out once, before any episode: the config (your own env
    registered under its id), its env, the algorithm and the seed batches. `bcrl.train_to`
    makes it to check a config before any folder exists, then hands it to `train`."""

    cfg: TrainConfig
    spec: envs.EnvSpec
    algo: Algorithm
    batches: tuple[tuple[int, ...], ...]

    @property
    def episodes(self) -> int:
        """Episodes the whole call plays (what a progress bar counts to)."""
        return self.cfg.episodes * len(self.batches)


def make_plan(cfg: TrainConfig, env=None) -> TrainPlan:
    """The plan of `cfg`; an env the algorithm does not fit, or parameters that do not fit in
    memory, fail here."""
    cfg = with_own_env(cfg, env)
    _enable_compile_cache()
    spec = envs.resolve(cfg.env)
    check_memory(cfg, spec)
    algo = make_algorithm(cfg, spec)
    k = seeds_per_batch(cfg, spec)
    batches = tuple(tuple(cfg.seeds[i : i + k]) for i in range(0, len(cfg.seeds), k))
    return TrainPlan(cfg, spec, algo, batches)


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
            tuple(seeds), metric_columns(cfg), checkpoint, log, snapshots, evaluator, algo.acting,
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
        _to_frame(seeds, r, metric_columns(cfg), cfg.total_steps, cfg.num_envs)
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


def with_own_env(cfg: TrainConfig, env) -> TrainConfig:
    """`cfg` with your own `env` registered under `cfg.env` (the default id is Gymnasium's,
    so it is then named after yours); `cfg` as it is without one."""
    if env is None:
        return cfg
    if host.is_vector_env(env):
        return _with_vector_env(cfg, env)
    if cfg.env == TrainConfig().env:
        cfg = cfg.replace(env=envs.own_id(env))
    envs.register(cfg.env, *(env if isinstance(env, tuple) else (env,)))
    return cfg


def _with_vector_env(cfg: TrainConfig, vec) -> TrainConfig:
    """A Gymnasium VectorEnv as a learner's envs (`host.vector_env_settings`): its id and
    size, which must agree with `cfg`'s where `cfg` sets them."""
    env_id, n, workers = host.vector_env_settings(vec)
    default = TrainConfig()
    for name, value in (("env", env_id), ("num_envs", n)):
        mine = getattr(cfg, name)
        if mine != getattr(default, name) and mine != value:
            raise ConfigError(f"{name} {mine!r} differs from the VectorEnv's {value!r}")
    where = "in worker processes" if workers else "in this process"
    print(
        f"bcrl: {n} envs of {env_id} per seed, {where} (your VectorEnv gives the id and the "
        "number; bcrl makes its own envs for each seed)",
        file=sys.stderr,
    )
    return cfg.replace(env=env_id, num_envs=n, env_workers=workers or cfg.env_workers)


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


def seeds_per_batch(cfg: TrainConfig, spec: envs.EnvSpec) -> int:
    """`cfg.seed_batch`, else 2 for compiled (gymnax, navix) rollouts on a CPU, else every
    seed at once. Batched seeds step in lockstep, so a batch waits for its longest episode; on
    a CPU the batch buys little per update (measured: 10 CartPole seeds x 400 episodes ran 1.5x
    faster in batches of 2 than in one), on an accelerator it is the point. Results do not
    depend on it."""
    if cfg.seed_batch:
        return cfg.seed_batch
    if spec.backend == "gymnax" and jax.default_backend() == "cpu":
        return min(2, len(cfg.seeds))
    return len(cfg.seeds)


def compile_cache_dir() -> Path | None:
    """Where compiled programs are kept between processes: $BCRL_CACHE_DIR, else
    $XDG_CACHE_HOME/bcrl, else ~/.cache/bcrl; None when BCRL_COMPILE_CACHE=0. Safe to delete."""

    if os.environ.get("BCRL_COMPILE_CACHE", "1") == "0":
        return None
    return cache.root() / "jax"


def _enable_compile_cache() -> None:
    """JAX's persistent compilation cache: a repeated config skips XLA compilation (tracing
    still runs). Programs that compile in under 0.5 s are not worth a file."""
    d = compile_cache_dir()
    if d is None or getattr(jax.config, "jax_compilation_cache_dir", None) == str(d):
        return
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # an unwritable home: compile every time, as before
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def parameter_bytes(cfg: TrainConfig, spec: envs.EnvSpec) -> int:
    """Memory the networks need for one batch: float32 parameters, their gradients and
    Adam's two moments, for the policy and the value network, per seed in the batch."""

    def count(out: int) -> int:
        sizes = [spec.obs_dim, *cfg.hidden, out]
        return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))

    n = count(max(spec.n_actions, 2 * spec.action_dim, 1)) + count(1)
    batch = max(2, seeds_per_batch(cfg, spec))  # a lone seed trains beside a copy
    return n * 4 * 4 * batch


def _available_bytes() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(cfg: TrainConfig, spec: envs.EnvSpec) -> None:
    """Refuse, before allocating, networks that cannot fit in memory."""
    need, have = parameter_bytes(cfg, spec), _available_bytes()
    if need > have:
        raise ConfigError(
            f"hidden sizes {','.join(map(str, cfg.hidden))} with {seeds_per_batch(cfg, spec)}"
            f" seeds per batch need about {need / 2**30:.1f} GiB for parameters and optimizer "
            f"state alone; {have / 2**30:.1f} GiB is available"
        )


def preflight(configs, seeds) -> None:
    """Every check that can be made before a store exists, for each config of an experiment
    on `seeds`: its env resolves, its algorithm fits the env, its networks fit in memory, its
    saved starting agent fits it. A ConfigError names the first that fails."""
    fitted = set()
    for cfg in configs:
        spec = envs.resolve(cfg.env)
        check_memory(cfg, spec)
        if (cfg.env, cfg.algo) not in fitted:
            make_algorithm(cfg.replace(kernel="jax"), spec)  # the fit, not the kernel's build
            fitted.add((cfg.env, cfg.algo))
        if cfg.init_from is not None:
            agent.starting_policies(cfg, spec, tuple(seeds))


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
            GymnaxEpisodes(cfg, spec, algo, run_keys)
            if spec.backend == "gymnax"
            else GymnasiumEpisodes(cfg, spec, algo, run_keys, batch, start.extra, len(seeds))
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


class _Hooks:
    """What a batch does besides training: checkpoints, metric logging, snapshots,
    evaluation."""

    def __init__(
        self, seeds, columns, checkpoint, log, snapshots, evaluator=None, acting="policy",
        total_steps: int | None = None, num_envs: int = 1, callbacks=None,
    ):  # fmt: skip
        self.seeds, self.checkpoint, self.log, self.snapshots = seeds, checkpoint, log, snapshots
        self.callbacks = callbacks  # bcrl.callbacks.Callbacks of this batch, or None
        self.acting = acting  # the network the evaluator plays
        self.columns = columns  # names of the metric arrays of `after`
        self.evaluator = evaluator
        self.intervals = [h.every for h in (checkpoint, snapshots, evaluator) if h]
        self.total_steps, self.num_envs = total_steps, num_envs  # the step budget, if any
        self._before: np.ndarray | None = None  # env steps of the blocks counted so far
        self._counted = 0

    def env_steps(self, out, blocks) -> tuple[np.ndarray, np.ndarray]:
        """Each seed's env steps at the end of each episode of `out` (the last of `blocks`),
        NaN past the round that spends its step budget (the rows the metrics drop), and its
        env steps trained after them."""
        n = len(self.seeds)
        if self._before is None:
            self._before, self._counted = np.zeros(n, np.int64), 0
        for block in blocks[self._counted : len(blocks) - 1]:  # each block counted once
            self._before = self._before + np.asarray(block["length"][:n], np.int64).sum(1)
        self._counted = len(blocks) - 1
        before = self._before
        lengths = np.asarray(out["length"][:n], np.int64)
        steps = before[:, None] + np.cumsum(lengths, 1)
        kept = np.ones(steps.shape, bool)
        if self.total_steps is not None:
            start = steps - lengths  # before each episode; a round starts with its first
            k = self.num_envs if lengths.shape[1] % self.num_envs == 0 else 1  # blocks: rounds
            rounds = start.reshape(n, -1, k)[:, :, :1]
            kept = np.broadcast_to(rounds < self.total_steps, rounds.shape[:2] + (k,))
            kept = kept.reshape(n, -1)
        trained = before + np.where(kept, lengths, 0).sum(1)
        return np.where(kept, steps, np.nan), trained

    def eval_rows(self):
        return self.evaluator.rows if self.evaluator else None

    def next_stop(self, done: int, limit: int) -> int:
        """Episodes to run before the next hook is due (at most `limit`)."""
        return min([limit] + [(done // k + 1) * k - done for k in self.intervals])

    def after(self, first, done, out, state, blocks, wall_s, extra=None) -> bool:
        """After episodes first .. done-1 (their metrics `out`, each (batch seeds, n)); True
        where a callback asked to stop."""
        n, stop, at = len(self.seeds), False, {}
        if self.log or self.callbacks:
            steps, trained = self.env_steps(out, blocks)
            block = {**{c: x[:n] for c, x in out.items()}, "env_steps": steps}
            at = dict(zip(self.seeds, trained.tolist(), strict=True))  # env steps trained
        if self.log:  # an evaluation is logged only where there is a log
            self.log(self.seeds, first, block)
        try:
            if self.callbacks:
                stop = self.callbacks.episodes(self.seeds, first, block)
            if self.evaluator and self.evaluator.due(done):  # before the checkpoint keeps it
                new = self.evaluator(self.seeds, done, state.params[self.acting])
                rows = [{**r, "env_steps": at[r["seed"]]} for r in new] if at else new
                if self.log and hasattr(self.log, "evaluation"):
                    self.log.evaluation(rows)
                if self.callbacks:
                    stop |= self.callbacks.evaluations(rows)
        except CallbackError:
            if self.checkpoint:  # what was trained is kept: --resume goes on from it
                self._save(done, state, blocks, wall_s, extra)
            raise
        if self.checkpoint and self.checkpoint.due(done):
            self._save(done, state, blocks, wall_s, extra)
        if self.snapshots and done % self.snapshots.every == 0:
            self.snapshots.fn(self.seeds, done, jax.tree.map(lambda x: x[:n], state))
        return stop

    def _save(self, done, state, blocks, wall_s, extra) -> None:
        extra = extra() if callable(extra) else extra
        self.checkpoint.save(
            self.seeds,
            BatchProgress(done, state, blocks, wall_s, extra, False, self.eval_rows()),
            self.columns,
        )


def _episode_loop(cfg, episodes, start, n_real, progress, t0, hooks):
    """The one loop over a batch's episodes, for either backend: `episodes.run` trains the
    next n episodes (a compiled block for gymnax; for Gymnasium one host-rolled episode, or a
    block of them in two lanes on the fused kernel) and returns their `metrics.Block`."""
    done, state, blocks = start.episodes_done, start.state, list(start.blocks)
    t0 -= start.wall_s
    returns_so_far = [b["return"] for b in blocks]
    steps = sum((b["length"][:n_real].sum(1) for b in blocks), np.zeros(n_real))
    try:
        while done < cfg.episodes and not (cfg.total_steps and np.all(steps >= cfg.total_steps)):
            n = hooks.next_stop(done, min(episodes.max_block, cfg.episodes - done))
            n = -(-n // cfg.num_envs) * cfg.num_envs  # whole rounds (hooks fall on rounds' ends)
            state, out = episodes.run(state, done, n, steps)
            n = len(out)  # fewer where the step budget ran out or every seed diverged
            wall = time.perf_counter() - t0
            out = out.at(done, wall)
            blocks.append(out)
            done += n
            stop = hooks.after(done - n, done, out, state, blocks, wall, episodes.extra)
            played = (out["length"][:n_real] > 0).any(0)  # a stopped block's rest: not played
            returns_so_far.append(out["return"][:, played])
            steps = steps + out["length"][:n_real].sum(1)
            if progress:  # episodes done, or under a step budget the slowest seed's steps
                ma = _mean_moving_average(np.concatenate(returns_so_far, 1))
                if cfg.total_steps:
                    progress(min(int(steps.min()), cfg.total_steps), cfg.total_steps, ma)
                else:
                    progress(done, cfg.episodes, ma)
            if stop or np.all(out["diverged"][:n_real, -1]):
                break  # a callback asked to stop, or every seed diverged
    finally:
        episodes.close()
    return state, blocks


def _mean_moving_average(returns: np.ndarray) -> float:
    """Mean over seeds of the trailing moving average (shorter window before 100 episodes)."""
    w = min(100, returns.shape[1])
    return float(returns[:, -w:].mean())


def _to_frame(
    seeds, blocks, columns, total_steps=None, num_envs: int = 1
) -> tuple[pd.DataFrame, dict[int, str]]:
    first = np.concatenate([b.episodes for b in blocks])
    cols = Block.concat(blocks)
    wall = cols.wall
    frames, status = [], {}
    for j, seed in enumerate(seeds):
        diverged = cols["diverged"][j].astype(bool)
        steps = np.cumsum(cols["length"][j].astype(np.int64))
        if total_steps is not None and steps[-1] >= total_steps:
            # the step budget: the episode (or round of num_envs) that reaches it is the last;
            # the seed's state stopped there while its batch trained on
            last = int(np.argmax(steps >= total_steps))
            diverged = diverged[: (last // num_envs + 1) * num_envs]
        end = int(np.argmax(diverged)) + 1 if diverged.any() else len(diverged)
        status[seed] = "diverged" if diverged.any() else "done"
        length = cols["length"][j][:end].astype(np.int64)
        frames.append(
            pd.DataFrame(
                {
                    "seed": seed,
                    "episode": first[:end],
                    "return": cols["return"][j][:end].astype(np.float64),
                    "length": length,
                    "env_steps": np.cumsum(length),
                    "wall_time_s": wall[:end],
                    **{c: cols[c][j][:end] for c in columns[2:-1]},
                }
            ).astype({"updates": np.int64})
        )
    return pd.concat(frames, ignore_index=True), status
