"""Evaluate a saved policy on a Gymnasium env: returns of full episodes, no training."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bcrl import envs
from bcrl.agent import Policy
from bcrl.errors import ConfigError


@dataclass
class Evaluation:
    returns: np.ndarray
    threshold: float | None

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


def evaluate(
    policy: Policy, env_id: str, episodes: int = 100, deterministic: bool = False, seed: int = 0
) -> Evaluation:
    spec = envs.resolve(gymnasium_id(env_id))
    check_compatible(spec, policy, env_id)
    env = envs.make_gymnasium(spec)
    rng = np.random.default_rng(seed)
    returns = []
    try:
        for ep in range(episodes):
            obs, _ = env.reset(seed=seed if ep == 0 else None)
            total, done = 0.0, False
            while not done:
                obs, r, term, trunc, _ = env.step(policy.act(obs, deterministic, rng))
                total += float(r)
                done = term or trunc
            returns.append(total)
    finally:
        env.close()
    return Evaluation(np.array(returns), spec.solve_threshold)
