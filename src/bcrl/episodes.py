"""The two backends of the training loop's episodes: `GymnaxEpisodes` (a block of episodes,
rollouts and updates, in one compiled call) and `GymnasiumEpisodes` (episodes played on the
host, each followed by a batched update; on the fused kernel two lanes of seeds take turns).

Both have the one interface `bcrl.training`'s loop reads: `run(state, first, n, steps)` trains
episodes first .. first+n-1 (fewer only where the step budget ran out or every seed diverged)
and returns the new state and the block's `metrics.Block`; `max_block` (the most episodes one
`run` takes); `extra` (what a checkpoint must keep besides the state); `close()`.
"""

from __future__ import annotations

from functools import lru_cache, partial
from typing import Any, cast

import jax
import jax.numpy as jnp
import numpy as np

from bcrl import envs
from bcrl.algos import TrainState
from bcrl.envs.rollout import GymnasiumRollout, gymnax_rollout
from bcrl.metrics import Block


def _episode_keys(run_key: jax.Array, episode) -> tuple[jax.Array, jax.Array]:
    """Per seed and episode: (rollout key, order key); independent of batching and chunking."""
    k = jax.random.split(jax.random.fold_in(run_key, episode))
    return k[0], k[1]


INT32_MAX = 2**31 - 1


def budget_left(steps, total_steps: int, batch: int) -> np.ndarray:
    """Each batch seed's env steps left of its budget (int32, saturated; a seed with none left
    is at or below 0). Past the real seeds, the batch's padding (a lone seed's twin, which
    plays the same episodes) spends the first seed's budget with it, so a block can stop."""
    n = len(steps)
    left = np.clip(total_steps - np.asarray(steps, np.int64), -1, INT32_MAX)
    return np.concatenate([left, np.full(batch - n, left[0])]).astype(np.int32)


def _select(active, new, old):
    """Per seed, `new` where `active` is true, else `old`: a seed that has spent its step
    budget keeps its state while the others of its batch train on."""
    return jax.tree.map(
        lambda a, b: jnp.where(
            jnp.reshape(active, active.shape + (1,) * (a.ndim - active.ndim)), a, b
        ),
        new,
        old,
    )


_keep_spent = jax.jit(_select)


@partial(jax.jit, static_argnums=(0, 1, 2), donate_argnums=(3,))
def _gymnax_block(algo, env_bundle, n_episodes: int, state, run_keys, first_episode, left=None):
    """`left`: each seed's env steps left of its budget (None: no budget); a seed trains the
    episode (or round) that spends it, then plays episodes of no steps (a lane that played on
    would make each step of the batch wait for its episodes) and keeps its state for the rest
    of the block. Once every seed of the batch has spent its budget, the block's remaining
    episodes are skipped. Rows past a seed's budget are never read."""
    env, env_params = env_bundle.env, env_bundle.params
    spec, n_envs = env_bundle.spec, algo.cfg.num_envs

    def one_episode(state, run_key, episode, active=True):
        k_roll, k_order = _episode_keys(run_key, episode)
        traj = gymnax_rollout(
            env,
            env_params,
            algo.acting_output,
            algo.dist,
            algo.acting_params(state),
            k_roll,
            spec.max_steps,
            spec.obs_dim,
            algo.epsilon(episode),
            play=active,
        )
        state, info = algo.update(state, traj, episode, k_order)
        return state, (traj.rewards.sum(), traj.length, *info.columns())

    def one_round(state, run_key, first, active=True):  # num_envs > 1: N episodes side by side
        episodes = first + jnp.arange(n_envs)
        k_roll, k_order = jax.vmap(partial(_episode_keys, run_key))(episodes)
        play = partial(
            gymnax_rollout,
            env,
            env_params,
            algo.acting_output,
            algo.dist,
            algo.acting_params(state),
            max_len=spec.max_steps,
            obs_dim=spec.obs_dim,
            epsilon=algo.epsilon(first),
            play=active,
        )
        return algo.update_round(state, jax.vmap(play)(key=k_roll), episodes, k_order)

    one = one_episode if n_envs == 1 else one_round
    every_seed = jax.vmap(one, in_axes=(0, 0, None))  # the batch's seeds, one episode (round)
    while_left = jax.vmap(one, in_axes=(0, 0, None, 0))  # a seed without steps left plays none

    if n_envs == 1:
        xs = first_episode + jnp.arange(n_episodes)
    else:
        xs = first_episode + n_envs * jnp.arange(n_episodes // n_envs)
    if left is None:

        def body(state, x):
            return every_seed(state, run_keys, x)

        state, out = jax.lax.scan(body, state, xs)
    else:

        def run(carry, x):
            state, left_now = carry
            new, out = while_left(state, run_keys, x, left_now > 0)
            lengths = out[1]  # (seeds,) or (seeds, N): the episode's or round's lengths
            spent = lengths if n_envs == 1 else lengths.sum(-1)
            return (_select(left_now > 0, new, state), left_now - spent), out

        # scan's own loop, which also ends once no seed has steps left: the same body, so
        # the same bits as a run without a budget (a lax.cond around it rounds otherwise)
        shapes = jax.eval_shape(run, (state, left), xs[0])[1]
        rows = jax.tree.map(lambda s: jnp.zeros((len(xs), *s.shape), s.dtype), shapes)

        def more(c):
            return (c[0] < len(xs)) & jnp.any(c[1][1] > 0)

        def play_next(c):
            i, carry, rows = c
            carry, out = run(carry, xs[i])
            return i + 1, carry, jax.tree.map(lambda r, o: r.at[i].set(o), rows, out)

        _, (state, _), out = jax.lax.while_loop(
            more, play_next, (jnp.int32(0), (state, left), rows)
        )
    # (episodes or rounds, seeds[, N]) -> (seeds, episodes)
    out = tuple(jnp.swapaxes(x, 0, 1).reshape(x.shape[1], -1) for x in out)
    return state, out


class _EnvBundle:
    """gymnax env + params + spec, hashable by identity so it can be a static jit argument."""

    def __init__(self, spec):
        self.spec = spec
        self.env, self.params = envs.make_gymnax(spec)


_BUNDLES: dict[str, _EnvBundle] = {}


def env_bundle(spec) -> _EnvBundle:
    """The gymnax env of `spec`, made once per process: a static jit argument, so the blocks
    and evaluations of every run of that env share their compiled programs."""
    if spec.id not in _BUNDLES:
        _BUNDLES[spec.id] = _EnvBundle(spec)
    return _BUNDLES[spec.id]


class GymnaxEpisodes:
    """Blocks of up to episodes_per_call episodes, rollouts and updates in one compiled call."""

    extra = None  # the env's randomness is in the run keys: nothing else to checkpoint

    def __init__(self, cfg, spec, algo, run_keys, columns):
        self.bundle = env_bundle(spec)
        self.algo, self.run_keys = algo, run_keys
        self.total_steps = cfg.total_steps
        n = cfg.num_envs  # a block is whole rounds
        self.max_block = max(n, cfg.episodes_per_call // n * n)
        self.columns = columns  # the plan's metric columns

    def run(self, state, first: int, n: int, steps=None):
        left = None
        if self.total_steps is not None and steps is not None:
            left = jnp.asarray(budget_left(steps, self.total_steps, len(self.run_keys)))
        state, out = _gymnax_block(
            self.algo, self.bundle, n, state, self.run_keys, jnp.int32(first), left
        )
        return state, Block(self.columns, [np.asarray(x) for x in out])

    def close(self) -> None:
        pass


# Per seed, the order key of an episode; compiled once per process, not per train() call.
_order_keys = jax.jit(jax.vmap(lambda k, e: _episode_keys(k, e)[1], in_axes=(0, None)))


# Per seed, the order keys of a round's episodes (num_envs > 1).
_round_keys = jax.jit(
    jax.vmap(jax.vmap(lambda k, e: _episode_keys(k, e)[1], in_axes=(None, 0)), in_axes=(0, None))
)


@lru_cache(maxsize=16)
def _batched_update(algo):
    """One episode per seed (num_envs 1): `update`; a round of N per seed: `update_round`."""
    if algo.cfg.num_envs == 1:
        return jax.jit(jax.vmap(algo.update, in_axes=(0, 0, None, 0)), donate_argnums=(0,))
    return jax.jit(jax.vmap(algo.update_round, in_axes=(0, 0, None, 0)), donate_argnums=(0,))


@partial(jax.jit, static_argnums=1)
def _split_seeds(state, at: int):
    """The state's seeds [:at] and [at:] in one compiled call: slicing leaf by leaf dispatched
    two ops per leaf every episode, about a tenth of a 10-seed LunarLander run."""
    return jax.tree.map(lambda x: x[:at], state), jax.tree.map(lambda x: x[at:], state)


@jax.jit
def _join_seeds(first, second):
    return jax.tree.map(lambda x, y: jnp.concatenate([x, y]), first, second)


# Episodes per block of the two-lane pipeline: the one update a block cannot hide is about a
# tenth of the learning time, and the progress line still moves every few seconds.
PIPELINE_EPISODES = 10


def _episode_columns(lane) -> list[np.ndarray]:
    """A lane's episodes [(returns, lengths, info), ...] as (lane seeds, episodes) columns."""
    rows = [(ret, length, *map(np.asarray, info.columns())) for ret, length, info in lane]
    return [np.stack(c, 1) for c in zip(*rows, strict=True)]


class GymnasiumEpisodes:
    """Episodes played on the host, each followed by a batched update.

    On the fused kernel, with 4 or more seeds, the seeds are two lanes (halves) with their
    own envs, generators and state. A lane's update is dispatched (XLA runs it on its own
    thread) and the host goes on to play the other lane's episode, so learning hides behind
    the envs on 2 cores. With one env per seed a block runs up to `PIPELINE_EPISODES`
    episodes this way, and a lane waits only for its own last update, never for the other's.
    The kernel computes each seed alone (its arithmetic does not depend on the batch) and
    each seed has its own env and generator, so lanes give the numbers one batch gives
    (tested). The step budget and the all-diverged stop are checked after every episode, as
    one episode at a time would. The JAX path keeps one batch, whose vmapped ops could round
    differently at another batch size."""

    def __init__(self, cfg, spec, algo, run_keys, seeds, rng_state, n_real, columns):
        self.algo, self.run_keys = algo, run_keys
        self.columns = columns  # the plan's metric columns
        self.num_envs = cfg.num_envs
        self.n_real, self.total_steps = n_real, cfg.total_steps
        n = len(seeds)
        split = getattr(algo, "kernel", "jax") == "fused" and n >= 4
        self.parts = [slice(0, n // 2), slice(n // 2, n)] if split else [slice(0, n)]
        self.pipelined = split and cfg.num_envs == 1
        self.update = _batched_update(algo)
        self.max_block = PIPELINE_EPISODES if self.pipelined else cfg.num_envs  # or a round
        self.rollouts = [
            GymnasiumRollout(
                envs.host_source(spec, cfg.env_workers),
                list(seeds)[part],
                spec.max_steps,
                spec.obs_dim,
                cfg.activation,
                algo.dist,
                cfg.num_envs,
                cfg.env_workers,
            )
            for part in self.parts
        ]
        if rng_state:
            self._set_rng_state(rng_state)

    def extra(self) -> dict:
        """The envs' and samplers' RNG states (checkpoints), one list over all seeds."""
        states = [r.rng_state() for r in self.rollouts]
        return {
            "first": states[0]["first"],
            "actions": [a for s in states for a in s["actions"]],
            "envs": [e for s in states for e in s["envs"]],
        }

    def _set_rng_state(self, state: dict) -> None:
        k = self.num_envs
        for r, part in zip(self.rollouts, self.parts, strict=True):
            envs = slice(part.start * k, part.stop * k)  # the part's seeds' envs
            r.set_rng_state(
                {
                    "first": state["first"],
                    "actions": state["actions"][envs],
                    "envs": state["envs"][envs],
                }
            )

    def run(self, state, episode: int, n: int, steps):
        """Episodes episode .. episode+n-1 (fewer where the step budget is spent or every seed
        diverged); `steps`: each real seed's env steps so far."""
        if self.pipelined:
            return self._run_lanes(state, episode, n, steps)
        eps = self.algo.epsilon(episode)
        eps = None if eps is None else float(eps)
        if self.num_envs == 1:
            keys, at = _order_keys(self.run_keys, episode), jnp.int32(episode)
        else:
            at = jnp.arange(episode, episode + self.num_envs, dtype=jnp.int32)
            keys = _round_keys(self.run_keys, at)
        halves = (
            [state]  # one batch: no copy per episode
            if len(self.parts) == 1
            else list(_split_seeds(state, self.parts[0].stop))
        )
        active = self._active(steps, sum(p.stop - p.start for p in self.parts))
        done = []
        for rollout, part, half in zip(self.rollouts, self.parts, halves, strict=True):
            policy = jax.tree.map(np.asarray, self.algo.acting_params(half))
            traj = rollout.collect(policy, eps)
            # dispatched, not awaited: the next half's episodes are played meanwhile
            done.append((traj, *self._update(half, traj, at, keys[part], active, part)))
        if len(done) == 1:
            state = done[0][1]
        else:
            state = _join_seeds(done[0][1], done[1][1])
        if self.num_envs == 1:  # a row per seed and episode: (seeds,) -> (seeds, 1)
            parts = [
                [x[:, None] for x in (t.rewards.sum(1), t.length, *map(np.asarray, i.columns()))]
                for t, _, i in done
            ]
        else:  # update_round gave the rows, (seeds, N) each
            parts = [list(map(np.asarray, rows)) for _, _, rows in done]
        out: list[Any] = [np.concatenate(cols) for cols in zip(*parts, strict=True)]
        return cast(TrainState, state), Block(self.columns, out)

    def _run_lanes(self, state, first: int, n: int, steps):
        lanes = list(_split_seeds(state, self.parts[0].stop))
        rows: list[list] = [[] for _ in lanes]  # per lane, per episode: (return, length, info)
        steps = np.array(steps)
        for episode in range(first, first + n):
            eps = self.algo.epsilon(episode)
            eps = None if eps is None else float(eps)
            keys, at = _order_keys(self.run_keys, episode), jnp.int32(episode)
            for j, (rollout, part) in enumerate(zip(self.rollouts, self.parts, strict=True)):
                # waits for this lane's last update only; the other lane's may still run
                policy = jax.tree.map(np.asarray, self.algo.acting_params(lanes[j]))
                traj = rollout.collect(policy, eps)
                active = self._active(steps, self.parts[-1].stop)
                lanes[j], info = self._update(lanes[j], traj, at, keys[part], active, part)
                rows[j].append((traj.rewards.sum(1), traj.length, info))
            steps = steps + np.concatenate([r[-1][1] for r in rows])[: self.n_real]
            spent = self.total_steps and np.all(steps >= self.total_steps)
            if spent or self._all_diverged(rows):
                break
        per_lane = [_episode_columns(lane) for lane in rows]
        columns = [np.concatenate(c) for c in zip(*per_lane, strict=True)]
        return cast(TrainState, _join_seeds(*lanes)), Block(self.columns, columns)

    def _active(self, steps, batch: int) -> np.ndarray | None:
        """Which batch seeds still have env steps left of the budget (None: all, or none
        set)."""
        if self.total_steps is None:
            return None
        active = budget_left(steps, self.total_steps, batch) > 0
        return None if active.all() else active

    def _update(self, state, traj, at, keys, active, part):
        """The batched update; a seed that has spent its step budget keeps its state (the
        update donates its input, so those seeds' state is copied first)."""
        if active is None:
            return self.update(state, traj, at, keys)
        kept = jax.tree.map(jnp.copy, state)
        new, info = self.update(state, traj, at, keys)
        return _keep_spent(jnp.asarray(active[part]), new, kept), info

    def _all_diverged(self, rows) -> bool:
        """Whether every real seed diverged in the last episode; the second lane's update is
        awaited only when every real seed of the first diverged."""
        real = self.n_real
        for lane, part in zip(rows, self.parts, strict=True):
            flags = np.asarray(lane[-1][2].diverged)[: max(0, real - part.start)]
            if not np.all(flags):
                return False
        return True

    def close(self) -> None:
        for r in self.rollouts:
            r.close()
