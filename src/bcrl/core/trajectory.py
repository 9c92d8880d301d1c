"""One episode, padded to the env's maximum length; or N episodes side by side (num_envs)."""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax


class Trajectory(NamedTuple):
    """Fields as below for one episode; N episodes played side by side (num_envs) add a leading
    axis of N to every field (`length` then has shape (N,))."""

    obs: jax.Array  # (max_len, obs_dim) float32; s_t, zeros after the episode ended
    actions: jax.Array  # (max_len,) int32
    rewards: jax.Array  # (max_len,) float32; r_t received after a_t
    length: jax.Array  # () int32: number of valid steps T
    terminated: jax.Array  # () bool: the last step reached a terminal state (not a time limit)
    # (obs_dim,) s_T, the observation after the last step: what a bootstrapping method needs
    # when the episode was cut by a time limit
    last_obs: jax.Array

    def valid(self) -> jax.Array:
        import jax.numpy as jnp

        return jnp.arange(self.rewards.shape[-1]) < self.length[..., None]

    def steps(self, x: jax.Array) -> jax.Array:
        """A per-step array of these episodes as a schedule indexes it: (max_len, ...) for one
        episode, (N * max_len, ...) for N side by side (episode i's step t at i * max_len + t)."""
        return x.reshape(-1, *x.shape[2:]) if self.length.ndim == 1 else x

    def per_episode(self, fn: Callable) -> tuple:
        """fn(one episode) -> per-step arrays, for this episode or each of N (vmapped), laid
        out as `steps` lays them out."""
        if self.length.ndim == 0:
            return fn(self)
        return tuple(self.steps(x) for x in jax.vmap(fn)(self))
