"""Evaluate a saved policy: returns of full episodes, no training. A gymnax agent plays the
Gymnasium env of the same name where there is one, else its gymnax env (DeepSea, say)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bcrl import envs
from bcrl.errors import ConfigError
from bcrl.io.agent import Policy


@dataclass
class Evaluation:
    returns: np.ndarray
    threshold: float | None
    env_id: str = ""  # the env that ran, with its backend's prefix (gymnax:...) where gymnax

    def summary(self) -> dict:
        r = self.returns
        out = {
            "episodes": len(r),
            "mean": float(r.mean()),
            "std": float(r.std()),
            "min": float(r.min()),
            "max": float(r.max()),
        }
        if self.threshold is not None:
            out["at_or_above_threshold"] = float((r >= self.threshold).mean())
        return out


def gymnasium_id(env_id: str) -> str:
    """A gymnax id evaluates on the Gymnasium env of the same name (same dynamics, float64);
    a sparse variant on its dense original (the same episode return)."""
    from bcrl.envs.sparse import SPARSE_GYMNAX

    name = envs.canonical_id(env_id).removeprefix(envs.GYMNAX_PREFIX)
    return SPARSE_GYMNAX.get(name, name)


def check_compatible(spec: envs.EnvSpec, policy: Policy, env_id: str) -> None:
    if (spec.obs_dim, spec.actions_shape()) != (policy.env.obs_dim, policy.env.actions_shape()):
        raise ConfigError(
            f"env {env_id!r} has {spec.obs_dim} observations and {_actions(spec)}; the agent "
            f"was trained on {policy.env.id} ({policy.env.obs_dim}, {_actions(policy.env)})"
        )


def _actions(spec: envs.EnvSpec) -> str:
    if spec.action_dim:
        return f"{spec.action_dim} continuous actions"
    return f"{spec.n_actions} actions"


def playing_spec(env_id: str) -> envs.EnvSpec:
    """The env an agent trained on `env_id` plays: Gymnasium's of the same name, else (an
    env only gymnax has) the gymnax env itself."""
    try:
        return envs.resolve(gymnasium_id(env_id))
    except ConfigError:
        if not envs.canonical_id(env_id).startswith(envs.GYMNAX_PREFIX):
            raise
        return envs.resolve(env_id)


class _GymnaxEnv:
    """A gymnax env behind the Gymnasium calls `play` makes (reset, step, close), its steps
    compiled. gymnax's own GymnaxToGymWrapper steps uncompiled (milliseconds a step) and
    resets inside `step`."""

    def __init__(self, spec: envs.EnvSpec):
        import jax

        self._env, self._params = envs.make_gymnax(spec)
        self._reset, self._step = jax.jit(self._env.reset_env), jax.jit(self._env.step_env)
        self._truncated = jax.jit(self._env.is_truncated)
        self._split, self._prng_key = jax.random.split, jax.random.PRNGKey
        self._key: Any = None  # set by the first reset
        self._state: Any = None

    def reset(self, seed=None):
        if seed is not None or self._key is None:
            self._key = self._prng_key(0 if seed is None else seed)
        self._key, k = self._split(self._key)
        obs, self._state = self._reset(k, self._params)
        return np.asarray(obs, np.float32).ravel(), {}

    def step(self, action):
        self._key, k = self._split(self._key)
        obs, self._state, r, term, _ = self._step(k, self._state, action, self._params)
        trunc = bool(self._truncated(self._state, self._params))
        return np.asarray(obs, np.float32).ravel(), float(r), bool(term), trunc, {}

    def close(self) -> None:
        pass


def evaluate(
    policy: Policy, env_id: str, episodes: int = 100, deterministic: bool = False, seed: int = 0
) -> Evaluation:
    spec = playing_spec(env_id)
    check_compatible(spec, policy, env_id)
    env = _GymnaxEnv(spec) if spec.backend == "gymnax" else envs.make_gymnasium(spec)
    try:
        returns, _ = play(policy, env, episodes, deterministic, seed)
    finally:
        env.close()
    return Evaluation(np.array(returns), spec.solve_threshold, spec.id)


def play(policy: Policy, env, episodes: int, deterministic: bool, seed: int, before_step=None):
    """The one way a saved agent plays (evaluate, render; a gymnax env through `_GymnaxEnv`):
    `episodes` episodes, the first reset with `seed`, actions drawn from an RNG seeded with it.
    before_step(ep, step, return so far) runs before each step (render draws a frame).
    Returns (the episodes' returns, their lengths)."""
    rng = np.random.default_rng(seed)
    returns, steps = [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        total, n, done = 0.0, 0, False
        while not done:
            if before_step:
                before_step(ep, n, total)
            obs, r, term, trunc, _ = env.step(policy.act(obs, deterministic, rng))
            total, n, done = total + float(r), n + 1, term or trunc
        returns.append(total)
        steps.append(n)
    return returns, steps
