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


def n_step_targets(
    rewards: jax.Array, valid: jax.Array, terminated: jax.Array, gamma: float, n: int
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """The parameter-free parts of n-step targets y_t = R_t + coef_t * V(s_{boot_t}).

    R_t = sum_{k<m} gamma^k r_{t+k} with m = min(n, T - t) (n = 0: the whole rest of the
    episode); boot_t = t + m, an index into the T + 1 states s_0 .. s_T; coef_t = gamma^m, or 0
    when s_{boot_t} is the terminal state. Padded steps get 0 everywhere.
    """
    max_len = rewards.shape[-1]
    length = valid.sum()
    t = jnp.arange(max_len)
    m = length - t if n == 0 else jnp.minimum(n, length - t)
    if n == 0 or n >= max_len:
        r_sum = discounted_returns(rewards, valid, gamma)
    else:
        r = jnp.where(valid, rewards, 0.0)
        r_sum = sum((gamma**k * jnp.pad(r[k:], (0, k)) for k in range(1, n)), start=r)
    boot = jnp.where(valid, t + m, 0)
    ends_in_terminal = (boot == length) & terminated
    coef = jnp.where(valid & ~ends_in_terminal, gamma ** m.astype(jnp.float32), 0.0)
    return jnp.where(valid, r_sum, 0.0), boot.astype(jnp.int32), coef


def gae(
    rewards: jax.Array,
    values: jax.Array,
    last_value: jax.Array,
    valid: jax.Array,
    gamma: float,
    lam: float,
) -> jax.Array:
    """Generalized advantage estimates over one episode.

    values[t] = V(s_t); last_value = V(s_T), which the caller sets to 0 when s_T is terminal.
    delta_t = r_t + gamma V(s_{t+1}) - V(s_t); A_t = delta_t + gamma lam A_{t+1}.
    """
    length = valid.sum()
    t = jnp.arange(rewards.shape[-1])
    next_values = jnp.where(t == length - 1, last_value, jnp.roll(values, -1))
    delta = jnp.where(valid, rewards + gamma * next_values - values, 0.0)

    def back(a_next, d):
        a = d + gamma * lam * a_next
        return a, a

    _, adv = jax.lax.scan(back, jnp.zeros((), delta.dtype), delta, reverse=True)
    return jnp.where(valid, adv, 0.0)
