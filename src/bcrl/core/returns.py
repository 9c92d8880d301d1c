"""Discounted returns-to-go, the paper's return normalization (Equation 1), n-step targets and
generalized advantage estimates: pure functions of one padded episode (vmap them over seeds).

Every function takes `valid`, a (max_len,) bool mask of the episode's real steps, and gives 0
at padded steps."""

from __future__ import annotations

import jax
import jax.numpy as jnp

NORMALIZE_EPS = 1e-8


def discounted_returns(rewards: jax.Array, valid: jax.Array, gamma: float) -> jax.Array:
    """Returns-to-go G_t = r_t + gamma * G_{t+1} (G_T = 0), the REINFORCE target (Williams 1992).

    Args:
        rewards: (max_len,) r_t. valid: (max_len,) bool. gamma: the discount in [0, 1].
    Returns:
        (max_len,) G_t; 0 at padded steps.
    """
    rewards = jnp.where(valid, rewards, 0.0)

    def back(g_next, r):
        g = r + gamma * g_next
        return g, g

    _, g = jax.lax.scan(back, jnp.zeros((), rewards.dtype), rewards, reverse=True)
    return jnp.where(valid, g, 0.0)


def normalize_returns(
    returns: jax.Array, valid: jax.Array, eps: float = NORMALIZE_EPS
) -> jax.Array:
    """Ko (2023), Equation 1: (G_t - mean G) / (std G + eps) over the valid steps of one
    episode (population std). A one-step episode (std 0) gives 0, not NaN.

    Args:
        returns: (max_len,) G_t. valid: (max_len,) bool. eps: added to the std.
    Returns:
        (max_len,) normalized returns; 0 at padded steps.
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
    """The parameter-free parts of the n-step targets y_t = R_t + coef_t * V(s_{boot_t}) of
    A2C (Mnih et al. 2016), so that V can be evaluated with the current parameters at each step.

    R_t = sum_{k<m} gamma^k r_{t+k} with m = min(n, T - t) (n = 0: the whole rest of the
    episode); boot_t = t + m, an index into the T + 1 states s_0 .. s_T; coef_t = gamma^m, or 0
    when s_{boot_t} is the terminal state (a time limit still bootstraps).

    Args:
        rewards, valid: (max_len,). terminated: () bool, the episode ended in a terminal state.
        gamma: the discount. n: steps before bootstrapping (0: none).
    Returns:
        (R, boot, coef), each (max_len,); 0 at padded steps.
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
    """Generalized advantage estimates over one episode (Schulman et al. 2016), PPO's
    advantages (Schulman et al. 2017).

    delta_t = r_t + gamma V(s_{t+1}) - V(s_t); A_t = delta_t + gamma lam A_{t+1}.

    Args:
        rewards, values, valid: (max_len,); values[t] = V(s_t). last_value: () V(s_T), which
        the caller sets to 0 when s_T is terminal. gamma: the discount. lam: GAE's lambda.
    Returns:
        (max_len,) A_t; 0 at padded steps.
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
