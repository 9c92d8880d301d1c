"""Evaluate a saved policy: returns of full episodes, no training. A gymnax agent plays the
Gymnasium env of the same name where there is one, else its gymnax env (DeepSea, say)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bcrl import envs
from bcrl.envs.rollout import GymnaxEnv, play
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


def evaluate(
    policy: Policy, env_id: str, episodes: int = 100, deterministic: bool = False, seed: int = 0
) -> Evaluation:
    spec = playing_spec(env_id)
    check_compatible(spec, policy, env_id)
    gymnax = spec.backend == "gymnax"
    env = GymnaxEnv(*envs.make_gymnax(spec)) if gymnax else envs.make_gymnasium(spec)
    try:
        returns, _ = play(policy, env, episodes, deterministic, seed)
    finally:
        env.close()
    return Evaluation(np.array(returns), spec.solve_threshold, spec.id)
