"""One episode, padded to the env's maximum length."""

from __future__ import annotations

from typing import NamedTuple

import jax


class Trajectory(NamedTuple):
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
