"""Action distributions: how a policy network's output becomes actions and log-probabilities.

The network outputs the distribution's parameters; the algorithms see only `log_prob`,
`entropy` and (in the rollout) `sample`, so each algorithm reads the same for discrete and
continuous actions.

- `Categorical(n)`: the output is n logits (Discrete action spaces).
- `DiagGaussian(low, high)`: the output is the mean of each action dimension followed by a
  state-independent log standard deviation (a parameter of the network, initially 0), the
  usual choice for on-policy methods (as in CleanRL's and SB3's continuous PPO). Samples are
  stored unclipped (their log-probability is exact) and clipped to the bounds only when sent
  to the env.
- `TanhGaussian(low, high)`: SAC's policy. The output is the mean and the log standard
  deviation of each action dimension (both depend on the state), the sample is squashed by tanh
  and scaled to the bounds, and that squashed action is what is stored and sent to the env (the
  Q networks take it), as in CleanRL's and SB3's SAC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np


@dataclass(frozen=True)
class Categorical:
    n: int

    discrete = True
    appended_log_std = 0  # log standard deviations the policy network appends as parameters

    @property
    def out_dim(self) -> int:
        return self.n

    @property
    def action_shape(self) -> tuple[int, ...]:
        return ()

    action_dtype = jnp.int32

    def log_prob(self, out: jax.Array, actions: jax.Array) -> jax.Array:
        logp = jax.nn.log_softmax(out)
        return jnp.take_along_axis(logp, actions[..., None], axis=-1)[..., 0]

    def entropy(self, out: jax.Array) -> jax.Array:
        logp = jax.nn.log_softmax(out)
        return -jnp.sum(jnp.exp(logp) * logp, axis=-1)

    def sample(self, key: jax.Array, out: jax.Array) -> jax.Array:
        return jax.random.categorical(key, out).astype(jnp.int32)

    def mode(self, out: jax.Array) -> jax.Array:
        return jnp.argmax(out, axis=-1).astype(jnp.int32)

    def kl(self, p: jax.Array, q: jax.Array) -> jax.Array:
        """KL(p || q) of the distributions with outputs p and q."""
        logp, logq = jax.nn.log_softmax(p), jax.nn.log_softmax(q)
        return jnp.sum(jnp.exp(logp) * (logp - logq), axis=-1)

    def env_action(self, action):
        return action

    # NumPy, for host rollouts and saved agents
    def np_weights(self, out: np.ndarray, epsilon: float | None = None) -> np.ndarray:
        """Each row's action probabilities up to a factor: softmax's numerators, or with
        `epsilon` (out read as action values) epsilon-greedy's probabilities."""
        if epsilon is None:
            return np.exp(out - out.max(axis=1, keepdims=True))
        k = out.shape[1]
        return (1.0 - epsilon) * np.eye(k)[out.argmax(axis=1)] + epsilon / k

    def np_sample(self, rngs, out: np.ndarray, epsilon: float | None = None) -> np.ndarray:
        """One action per row of `out`, row j drawn with `rngs[j]` (one uniform number each).
        With `epsilon`, `out` are action values and the draw is epsilon-greedy."""
        cdf = np.cumsum(self.np_weights(out, epsilon), axis=1)
        k = cdf.shape[1]
        # one uniform number per row from its own generator, scaled as a scalar of the cdf's
        # dtype would be; a row's action is searchsorted(cdf, u, side="right") (the count of
        # cdf values <= u, NaN u counting as above all), capped at the last action
        u = np.array([rng.random() for rng in rngs], cdf.dtype) * cdf[:, -1]
        below = np.where(np.isnan(u), k, (cdf <= u[:, None]).sum(1))
        return np.minimum(below, k - 1).astype(np.int32)

    def np_mode(self, out: np.ndarray) -> np.ndarray:
        return np.argmax(out, axis=-1).astype(np.int32)

    def np_env_action(self, action):
        return int(action)


@dataclass(frozen=True)
class DiagGaussian:
    low: tuple[float, ...]
    high: tuple[float, ...]

    discrete = False

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def out_dim(self) -> int:
        return self.dim  # the means; the network appends its log standard deviations

    @property
    def appended_log_std(self) -> int:
        return self.dim

    @property
    def action_shape(self) -> tuple[int, ...]:
        return (self.dim,)

    action_dtype = jnp.float32

    def _split(self, out):
        return out[..., : self.dim], out[..., self.dim :]

    def log_prob(self, out: jax.Array, actions: jax.Array) -> jax.Array:
        mean, log_std = self._split(out)
        z = (actions - mean) * jnp.exp(-log_std)
        return jnp.sum(-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi), axis=-1)

    def entropy(self, out: jax.Array) -> jax.Array:
        _, log_std = self._split(out)
        return jnp.sum(log_std + 0.5 * math.log(2 * math.pi * math.e), axis=-1)

    def sample(self, key: jax.Array, out: jax.Array) -> jax.Array:
        mean, log_std = self._split(out)
        return mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)

    def mode(self, out: jax.Array) -> jax.Array:
        return self._split(out)[0]

    def kl(self, p: jax.Array, q: jax.Array) -> jax.Array:
        (m1, s1), (m2, s2) = self._split(p), self._split(q)
        ratio = jnp.exp(2 * (s1 - s2))
        return jnp.sum(s2 - s1 + 0.5 * (ratio + (m1 - m2) ** 2 * jnp.exp(-2 * s2) - 1), axis=-1)

    def env_action(self, action):
        return jnp.clip(action, jnp.asarray(self.low), jnp.asarray(self.high))

    def np_sample(self, rngs, out: np.ndarray, epsilon: float | None = None) -> np.ndarray:
        mean, log_std = self._split(out)
        noise = np.stack([rng.standard_normal(self.dim) for rng in rngs])
        return (mean + np.exp(log_std) * noise).astype(np.float32)

    def np_mode(self, out: np.ndarray) -> np.ndarray:
        return self._split(out)[0].astype(np.float32)

    def np_env_action(self, action):
        return np.clip(action, self.low, self.high).astype(np.float32)


# SAC's log standard deviation is squashed into this range (CleanRL's and SB3's bounds)
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0
_SQUASH_EPS = 1e-6  # keeps log(1 - tanh(u)^2) finite where tanh saturates


@dataclass(frozen=True)
class TanhGaussian:
    low: tuple[float, ...]
    high: tuple[float, ...]

    discrete = False
    appended_log_std = 0

    @property
    def dim(self) -> int:
        return len(self.low)

    @property
    def out_dim(self) -> int:
        return 2 * self.dim  # means, then (unsquashed) log standard deviations

    @property
    def action_shape(self) -> tuple[int, ...]:
        return (self.dim,)

    action_dtype = jnp.float32

    def _split(self, out, xp=jnp):
        mean, raw = out[..., : self.dim], out[..., self.dim :]
        log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (xp.tanh(raw) + 1.0)
        return mean, log_std

    def _half_and_center(self, xp=jnp):
        lo, hi = xp.asarray(self.low, xp.float32), xp.asarray(self.high, xp.float32)
        return 0.5 * (hi - lo), 0.5 * (hi + lo)

    def sample_with_log_prob(self, key: jax.Array, out: jax.Array):
        """A reparameterized sample a = center + half tanh(mean + std eps) and its
        log-probability (the Gaussian's, minus log |da/du| per dimension)."""
        mean, log_std = self._split(out)
        u = mean + jnp.exp(log_std) * jax.random.normal(key, mean.shape)
        return self._squash(u), self._log_prob_u(u, mean, log_std)

    def _squash(self, u):
        half, center = self._half_and_center()
        return center + half * jnp.tanh(u)

    def _log_prob_u(self, u, mean, log_std):
        half, _ = self._half_and_center()
        z = (u - mean) * jnp.exp(-log_std)
        gauss = -0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)
        return jnp.sum(gauss - jnp.log(half * (1.0 - jnp.tanh(u) ** 2) + _SQUASH_EPS), axis=-1)

    def log_prob(self, out: jax.Array, actions: jax.Array) -> jax.Array:
        """Of stored (squashed) actions, through atanh; actions on the bounds are moved
        inside them by 1e-6 of the half-width."""
        mean, log_std = self._split(out)
        half, center = self._half_and_center()
        y = jnp.clip((actions - center) / half, -1.0 + _SQUASH_EPS, 1.0 - _SQUASH_EPS)
        return self._log_prob_u(jnp.arctanh(y), mean, log_std)

    def entropy(self, out: jax.Array) -> jax.Array:
        raise NotImplementedError("a tanh-squashed Gaussian has no closed-form entropy")

    def kl(self, p: jax.Array, q: jax.Array) -> jax.Array:
        raise NotImplementedError("a tanh-squashed Gaussian has no closed-form KL divergence")

    def sample(self, key: jax.Array, out: jax.Array) -> jax.Array:
        return self.sample_with_log_prob(key, out)[0]

    def mode(self, out: jax.Array) -> jax.Array:
        return self._squash(self._split(out)[0])

    def env_action(self, action):
        return jnp.clip(action, jnp.asarray(self.low), jnp.asarray(self.high))

    def np_sample(self, rngs, out: np.ndarray, epsilon: float | None = None) -> np.ndarray:
        mean, log_std = self._split(out, np)
        noise = np.stack([rng.standard_normal(self.dim) for rng in rngs])
        half, center = self._half_and_center(np)
        return (center + half * np.tanh(mean + np.exp(log_std) * noise)).astype(np.float32)

    def np_mode(self, out: np.ndarray) -> np.ndarray:
        half, center = self._half_and_center(np)
        return (center + half * np.tanh(self._split(out, np)[0])).astype(np.float32)

    def np_env_action(self, action):
        return np.clip(action, self.low, self.high).astype(np.float32)


SQUASHED = ("sac",)  # algorithms whose continuous policy is a TanhGaussian


def for_env(spec, algo: str | None = None) -> Categorical | DiagGaussian | TanhGaussian:
    """The action distribution of an env's action space (`EnvSpec`), for `algo` (SAC's
    continuous policy is squashed; the others' is a plain Gaussian)."""
    if spec.action_dim:
        if algo in SQUASHED:
            return TanhGaussian(tuple(spec.action_low), tuple(spec.action_high))
        return DiagGaussian(tuple(spec.action_low), tuple(spec.action_high))
    return Categorical(spec.n_actions)
