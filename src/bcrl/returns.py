"""Discounted returns-to-go and the paper's return normalization (Equation 1)."""

from __future__ import annotations

import jax
import jax.numpy as jnp

NORMALIZE_EPS = 1e-8


def discounted_returns(rewards: jax.Array, valid: jax.Array, gamma: float) -> jax.Array:
    """G_t = r_t + gamma * G_{t+1} over the valid steps; padded steps get 0."""
    rewards = jnp.where(valid, rewards, 0.0)

    def back(g_next, r):
        g = r + gamma * g_next
        return g, g

    _, g = jax.lax.scan(back, jnp.zeros((), rewards.dtype), rewards, reverse=True)
    return jnp.where(valid, g, 0.0)


def normalize_returns(
    returns: jax.Array, valid: jax.Array, eps: float = NORMALIZE_EPS
) -> jax.Array:
    """Equation 1: (G - mean G) / (std G + eps) over the valid steps of one episode.

    A one-step episode (std 0) gives 0, not NaN. Padded steps stay 0.
    """
    n = jnp.maximum(valid.sum(), 1)
    mean = jnp.where(valid, returns, 0.0).sum() / n
    var = jnp.where(valid, (returns - mean) ** 2, 0.0).sum() / n
    return jnp.where(valid, (returns - mean) / (jnp.sqrt(var) + eps), 0.0)


def discount_weights(max_len: int, gamma: float, enabled: bool) -> jax.Array:
    """The textbook gamma^t factor of the REINFORCE gradient, or ones when it is off."""
    t = jnp.arange(max_len, dtype=jnp.float32)
    return gamma**t if enabled else jnp.ones(max_len, jnp.float32)
