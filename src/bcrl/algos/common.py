"""What every algorithm shares: its state, optimizers, the divergence guard, per-step
statistics, and the curriculum wiring of one episode (`Algorithm.train_on_episode`)."""

from __future__ import annotations

import abc
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from bcrl.config import TrainConfig
from bcrl.core import order as curriculum
from bcrl.core import policies
from bcrl.core.networks import MLP, init_mlp, policy_network
from bcrl.core.trajectory import Trajectory
from bcrl.metrics import BASE_COLUMNS


class TrainState(NamedTuple):
    params: dict  # network name -> parameters; the rollout acts with params[algo.acting]
    opt_state: dict
    diverged: jax.Array  # () bool: a non-finite loss or parameter was seen; updates stop


class UpdateInfo(NamedTuple):
    policy_loss: jax.Array  # mean over the episode's optimizer steps, before each step
    value_loss: jax.Array
    updates: jax.Array  # number of optimizer steps taken
    policy_grad_norm: jax.Array  # mean over the optimizer steps of the global gradient norm
    value_grad_norm: jax.Array
    diverged: jax.Array
    diagnostics: tuple = ()  # cfg.diagnostics: bcrl.metrics.DIAGNOSTIC_COLUMNS, in order

    def columns(self) -> tuple:
        """The per-episode metric values in the order of `metric_columns` (diverged last),
        taken by name."""
        return (*(getattr(self, c) for c in BASE_COLUMNS), *self.diagnostics, self.diverged)


class StepStats(NamedTuple):
    """Sums over an episode's optimizer steps (each loss taken before its step; each norm the
    global gradient norm of its network)."""

    policy_loss: jax.Array
    value_loss: jax.Array
    policy_grad_norm: jax.Array
    value_grad_norm: jax.Array

    @classmethod
    def zero(cls) -> StepStats:
        return cls(*jnp.zeros(4))

    def add(self, other: StepStats) -> StepStats:
        return StepStats(*(a + b for a, b in zip(self, other, strict=True)))


def by_third(per_third: jax.Array) -> tuple:
    """(3, 3) sums of [steps, policy loss, policy grad norm] per third -> the six means (NaN
    where a third had no step)."""
    n = per_third[:, 0]
    mean = jnp.where((n > 0)[:, None], per_third[:, 1:] / jnp.maximum(n, 1)[:, None], jnp.nan)
    return (*mean[:, 0], *mean[:, 1])


def make_optimizer(cfg: TrainConfig, lr: float) -> optax.GradientTransformation:
    tx = optax.adam(lr) if cfg.optimizer == "adam" else optax.sgd(lr)
    if cfg.max_grad_norm is not None:
        tx = optax.chain(optax.clip_by_global_norm(cfg.max_grad_norm), tx)
    return tx


def apply_gradients(
    optimizers: dict, params: dict, opt_state: dict, grads: dict, names=("policy", "value")
):
    """One optimizer step per network; returns (params, opt_state, the gradient norms of the
    networks `names`, 0 for one without a gradient)."""
    params, opt_state = dict(params), dict(opt_state)
    for name, tx in optimizers.items():
        upd, opt_state[name] = tx.update(grads[name], opt_state[name], params[name])
        params[name] = optax.apply_updates(params[name], upd)
    norms = [optax.tree.norm(grads.get(name, {})) for name in names]
    return params, opt_state, norms


def guard_divergence(old, new, stats: StepStats):
    """A non-finite statistic or parameter marks the seed diverged; a diverged seed keeps its
    last finite state and takes no further steps."""
    finite = jnp.stack(
        [jnp.isfinite(jnp.stack(stats)).all()]
        + [jnp.isfinite(x).all() for x in jax.tree.leaves(new.params)]
    ).all()
    diverged = old.diverged | ~finite
    kept = jax.tree.map(lambda o, n: jnp.where(diverged, o, n), old, new)
    return kept._replace(diverged=diverged)


def episode_info(stats: StepStats, n_steps: jax.Array, diverged: jax.Array) -> UpdateInfo:
    """The per-episode means of `stats`, summed over the episode's n_steps optimizer steps."""
    m = StepStats(*(x / jnp.maximum(n_steps, 1).astype(jnp.float32) for x in stats))
    return UpdateInfo(
        m.policy_loss, m.value_loss, n_steps, m.policy_grad_norm, m.value_grad_norm, diverged
    )


class Algorithm(abc.ABC):
    """Base of the algorithms: networks sized for the env, hashable by what the compiled
    program depends on (not the seeds, not the episode budget), so jit caches are shared
    across `train` calls.

    The contract: `init(key)` -> state, `update(state, traj, episode, key)` ->
    (state, UpdateInfo), and `acting_output(params[self.acting], obs)`, what the rollout acts
    on: the parameters of `self.dist` (logits, Gaussian means and log standard deviations)
    it samples from, or action values where `epsilon(episode)` is not None (epsilon-greedy).
    `update_round` (num_envs > 1) and the rest have defaults.
    """

    acting = "policy"  # the network that acts (and that `--save` keeps)
    optimizers: dict[str, optax.GradientTransformation]  # network name -> its optimizer

    def __init__(self, cfg: TrainConfig, spec):
        self.cfg = cfg
        self.max_len, self.obs_dim, self.n_actions = spec.max_steps, spec.obs_dim, spec.n_actions
        self.dist = policies.for_env(spec, cfg.algo)
        self.order = cfg.parsed_order
        self.granularity = cfg.parsed_granularity

    def _key(self):
        return (
            type(self),
            self.cfg.result_fields().replace(episodes=self.cfg.num_envs),
            self.max_len,
            self.obs_dim,
            self.dist,
        )

    def __hash__(self):
        return hash(self._key())

    def __eq__(self, other):
        return isinstance(other, Algorithm) and self._key() == other._key()

    def epsilon(self, episode):
        return None  # sample from self.dist

    @abc.abstractmethod
    def init(self, key: jax.Array) -> Any:
        """A fresh state for one seed (params[name] for each network, optimizer states)."""

    @abc.abstractmethod
    def update(
        self, state: Any, traj: Trajectory, episode: jax.Array, key: jax.Array
    ) -> tuple[Any, UpdateInfo]:
        """Train on one episode (or, for `JointRounds`, N side by side); traceable."""

    @abc.abstractmethod
    def acting_output(self, acting_params, obs: jax.Array) -> jax.Array:
        """What the rollout acts on, from the acting network's parameters."""

    def acting_params(self, state) -> dict:
        return state.params[self.acting]

    def update_round(self, state: TrainState, trajs, episodes: jax.Array, keys: jax.Array):
        """A round of N episodes played side by side (num_envs), each trained with `update`
        in the order they finished (shortest first; ties by env). `episodes`, `keys`: (N,)
        episode numbers and order keys. Returns the state and the round's metric rows in that
        order: (returns, lengths, *UpdateInfo.columns()), each (N,)."""
        finished = jnp.argsort(trajs.length, stable=True)

        def one(state, j):
            traj = jax.tree.map(lambda x: x[finished[j]], trajs)
            state, info = self.update(state, traj, episodes[j], keys[j])
            return state, (traj.rewards.sum(), traj.length, *info.columns())

        return jax.lax.scan(one, state, jnp.arange(trajs.length.shape[0]))


class ActorCritic(Algorithm):
    """The policy-gradient base: a policy network and, where `uses_value`, a value network
    (same hidden sizes), each with its own optimizer (REINFORCE with or without baseline, A2C,
    PPO), and the curriculum wiring of an episode (`train_on_episode`): a subclass gives its
    `chunk_loss` and what `gather` hands it."""

    @property
    def uses_value(self) -> bool:
        return True

    def __init__(self, cfg: TrainConfig, spec):
        super().__init__(cfg, spec)
        self.policy = policy_network(cfg, self.dist)
        self.value = MLP(tuple(cfg.hidden), 1, cfg.activation)
        self.optimizers = {"policy": make_optimizer(cfg, cfg.lr)}
        if self.uses_value:
            self.optimizers["value"] = make_optimizer(cfg, cfg.value_rate)

    def init(self, key: jax.Array) -> TrainState:
        k_pi, k_v = jax.random.split(key)
        params = {"policy": init_mlp(k_pi, self.policy, self.obs_dim)}
        if self.uses_value:
            params["value"] = init_mlp(k_v, self.value, self.obs_dim)
        opt_state = {k: self.optimizers[k].init(p) for k, p in params.items()}
        return TrainState(params, opt_state, jnp.bool_(False))

    def acting_output(self, policy_params, obs: jax.Array) -> jax.Array:
        """The parameters of the action distribution `self.dist` (logits, or Gaussian means
        and log standard deviations)."""
        return self.policy.apply(policy_params, obs)  # type: ignore[return-value]

    def v(self, value_params, obs: jax.Array) -> jax.Array:
        out: jax.Array = self.value.apply(value_params, obs)  # type: ignore[assignment]
        return out[..., 0]

    @abc.abstractmethod
    def chunk_loss(self, params, *gathered) -> tuple[jax.Array, tuple]:
        """The loss of one optimizer step on a chunk of steps (what `gather` gives),
        returning (loss, (policy loss, value loss)); `sequential_steps` differentiates it."""

    def train_on_episode(
        self, state: TrainState, traj, episode, key, gather: Callable, gradient_at=None, third=None
    ) -> tuple[TrainState, UpdateInfo]:
        """The curriculum wiring of one episode, the same for every policy-gradient
        algorithm: the schedule of its chunks (order x granularity), one optimizer step per
        chunk in that order (`sequential_steps`), the divergence guard, the episode's
        statistics. An algorithm is then its `chunk_loss` and what `gather` gives it.
        With `third` (diagnostics), info.diagnostics holds the per-third means."""
        sched = curriculum.schedule(
            self.order, self.granularity, traj.length, self.max_len, episode, key
        )
        carry: tuple = (state.params, state.opt_state, StepStats.zero())
        if third is not None:
            carry = (*carry, jnp.zeros((3, 3)))
        params, opt_state, stats, *per_third = self.sequential_steps(
            carry, sched, gather, gradient_at, third
        )
        new = guard_divergence(state, TrainState(params, opt_state, state.diverged), stats)
        info = episode_info(stats, sched.n_chunks, new.diverged)
        if third is not None:
            info = info._replace(diagnostics=by_third(per_third[0]))
        return new, info

    def sequential_steps(self, carry, sched, gather: Callable, gradient_at=None, third=None):
        """The heart of every policy-gradient update here: for each chunk of `sched`, in
        curriculum order, one optimizer step per network on
        `self.chunk_loss(params, *gather(indices, valid))`, evaluated with the parameters the
        previous chunk left. carry = (params, opt_state, StepStats). `gradient_at`: fixed
        parameters to take every gradient at instead (the episode-start ablation).
        `third(indices, valid)` (diagnostics): which third of the episode a chunk lies in;
        the carry then has a fourth member, (3, 3) sums of [steps, policy loss, policy grad
        norm] per third."""

        def optimizer_step(carry, idx, valid):
            params, opt_state, stats, *per_third = carry
            loss_and_grad = jax.value_and_grad(self.chunk_loss, has_aux=True)
            at = params if gradient_at is None else gradient_at
            (_, losses), grads = loss_and_grad(at, *gather(idx, valid))
            params, opt_state, norms = apply_gradients(self.optimizers, params, opt_state, grads)
            stats = stats.add(StepStats(*losses, *norms))
            if third is None:
                return params, opt_state, stats
            row = jnp.stack([1.0, losses[0], norms[0]])
            return params, opt_state, stats, per_third[0].at[third(idx, valid)].add(row)

        return curriculum.apply_sequentially(optimizer_step, carry, sched)


class JointRounds(ActorCritic):
    """The actor-critics that learn from N envs at once (A2C, PPO)."""

    def update_round(self, state: TrainState, trajs, episodes: jax.Array, keys: jax.Array):
        """A2C and PPO: one update on all N episodes of the round, stepped through side by side
        (`bcrl.core.order.schedule`), as their vectorized-env implementations do. The update's
        statistics go on the round's last row (the others: NaN losses and norms, 0 updates)."""
        new, info = self.update(state, trajs, episodes[0], keys[0])
        n = trajs.length.shape[0]
        last = jnp.arange(n) == n - 1
        none = jnp.float32(jnp.nan)
        rows = (
            jnp.where(last, info.policy_loss, none),
            jnp.where(last, info.value_loss, none),
            jnp.where(last, info.updates, 0),
            jnp.where(last, info.policy_grad_norm, none),
            jnp.where(last, info.value_grad_norm, none),
            *(jnp.where(last, d, none) for d in info.diagnostics),
            jnp.where(last, info.diverged, state.diverged),
        )
        return new, (trajs.rewards.sum(-1), trajs.length, *rows)
