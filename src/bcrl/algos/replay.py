"""Replay memory of whole episodes (DQN, DQN-EBU, SAC): a ring of padded trajectories, one
stored episode picked for a sweep in curriculum order, or minibatches drawn uniformly over
every stored transition (the usual replay, the control)."""

from __future__ import annotations

import abc
from typing import NamedTuple

import jax
import jax.numpy as jnp

from bcrl.algos.common import Algorithm, StepStats, UpdateInfo, episode_info, guard_divergence
from bcrl.core.trajectory import Trajectory


class Transitions(NamedTuple):
    obs: jax.Array  # s_t
    actions: jax.Array  # a_t
    rewards: jax.Array  # r_t
    next_obs: jax.Array  # s_{t+1} (last_obs after an episode's last step)
    alive: jax.Array  # bool: s_{t+1} bootstraps (not the terminal state of its episode)


def empty_memory(n: int, max_len: int, obs_dim: int, dist) -> Trajectory:
    """n episode slots of max_len steps, actions of `dist`'s shape and type."""
    return Trajectory(
        obs=jnp.zeros((n, max_len, obs_dim), jnp.float32),
        actions=jnp.zeros((n, max_len, *dist.action_shape), dist.action_dtype),
        rewards=jnp.zeros((n, max_len), jnp.float32),
        length=jnp.zeros(n, jnp.int32),
        terminated=jnp.zeros(n, bool),
        last_obs=jnp.zeros((n, obs_dim), jnp.float32),
    )


def store(memory: Trajectory, stored: jax.Array, traj: Trajectory) -> tuple[Trajectory, jax.Array]:
    """Write `traj` into the ring's next slot; returns (memory, episodes stored so far)."""
    slot = stored % memory.length.shape[0]
    return jax.tree.map(lambda m, x: m.at[slot].set(x), memory, traj), stored + 1


def pick(memory: Trajectory, stored: jax.Array, key: jax.Array) -> Trajectory:
    """One stored episode, uniformly."""
    n_stored = jnp.minimum(stored, memory.length.shape[0])
    i = jax.random.randint(key, (), 0, n_stored)
    return jax.tree.map(lambda x: x[i], memory)


def next_states(traj: Trajectory) -> jax.Array:
    """s_{t+1} for every step t: the next row of obs, and last_obs after the last step."""
    shifted = jnp.concatenate([traj.obs[1:], jnp.zeros_like(traj.obs[:1])])
    t = jnp.arange(traj.obs.shape[0])
    return jnp.where((t == traj.length - 1)[:, None], traj.last_obs, shifted)


def episode_transitions(traj: Trajectory) -> Transitions:
    """Every step of one episode as a transition (padding included; mask with traj.valid())."""
    t = jnp.arange(traj.obs.shape[0])
    alive = ~((t == traj.length - 1) & traj.terminated)
    return Transitions(traj.obs, traj.actions, traj.rewards, next_states(traj), alive)


def uniform(memory: Trajectory, key: jax.Array, batch: int) -> Transitions:
    """`batch` transitions drawn uniformly over every stored step (episodes weighted by
    their length)."""
    max_len = memory.obs.shape[1]
    weights = jnp.log(memory.length.astype(jnp.float32))  # -inf for empty slots
    k_ep, k_t = jax.random.split(key)
    e = jax.random.categorical(k_ep, weights, shape=(batch,))
    t = jnp.floor(jax.random.uniform(k_t, (batch,)) * memory.length[e]).astype(int)
    t = jnp.minimum(t, memory.length[e] - 1)
    last = t == memory.length[e] - 1
    nxt = jnp.where(
        last[:, None], memory.last_obs[e], memory.obs[e, jnp.minimum(t + 1, max_len - 1)]
    )
    return Transitions(
        memory.obs[e, t],
        memory.actions[e, t],
        memory.rewards[e, t],
        nxt,
        ~(last & memory.terminated[e]),
    )


class ReplayAlgorithm(Algorithm):
    """An algorithm that learns from the memory: after each episode, store it, then (once
    `warmup_episodes` are stored) either `replay_ratio` sweeps `_sweep(state, key, episode,
    ready)` over stored episodes in curriculum order, or, where `self.uniform`,
    ceil(replay_ratio T / minibatch_size) minibatches drawn uniformly by
    `_uniform_replay(state, key, n_updates)`: as many transitions either way."""

    uniform: bool
    minibatch_size: int

    @abc.abstractmethod
    def _sweep(self, state, key, episode, ready):
        """One sweep over stored episodes in curriculum order: ((state, StepStats), steps)."""

    @abc.abstractmethod
    def _uniform_replay(self, state, key, n_updates):
        """n_updates minibatches drawn uniformly: ((state, StepStats), steps)."""

    def update(self, state, traj: Trajectory, episode: jax.Array, key: jax.Array):
        memory, stored = store(state.memory, state.stored, traj)
        before = state._replace(memory=memory, stored=stored)
        ready = stored >= jnp.maximum(self.cfg.warmup_episodes, 1)
        if self.uniform:
            n_updates = jnp.where(
                ready, -(-self.cfg.replay_ratio * traj.length // self.minibatch_size), 0
            )
            (new, stats), n = self._uniform_replay(before, key, n_updates)
        else:

            def sweep(carry, k):
                (state, stats), n = self._sweep(carry[0], k, episode, ready)
                return (state, carry[1].add(stats), carry[2] + n), None

            keys = jax.random.split(key, self.cfg.replay_ratio)
            zero = (before, StepStats.zero(), jnp.int32(0))
            (new, stats, n), _ = jax.lax.scan(sweep, zero, keys)
        new = guard_divergence(before, new, stats)
        info: UpdateInfo = episode_info(stats, n, new.diverged)
        return new, info
