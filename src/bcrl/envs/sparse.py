"""Sparse-reward variants: the episode's whole return paid at its last step, zero before.

The paper motivates backward ordering by sparse rewards but tests only dense ones. These keep
the task (dynamics, time limit, solve threshold) and move all reward to the end, where only
credit assignment back through the episode can find it.

    Gymnasium: bcrl/SparseCartPole-v1, bcrl/SparseLunarLander-v3 (registered on import)
    gymnax:    gymnax:SparseCartPole-v1
"""

from __future__ import annotations

import gymnasium as gym
import jax.numpy as jnp

SPARSE_GYMNASIUM = {
    "bcrl/SparseCartPole-v1": "CartPole-v1",
    "bcrl/SparseLunarLander-v3": "LunarLander-v3",
}
SPARSE_GYMNAX = {"SparseCartPole-v1": "CartPole-v1"}


class SparseReward(gym.Wrapper):
    """Pays the sum of the inner env's rewards at the step that ends the episode."""

    def reset(self, **kwargs):
        self.total = 0.0
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        self.total += float(reward)
        paid = self.total if (terminated or truncated) else 0.0
        return obs, paid, terminated, truncated, info


def _make_sparse(inner_id: str, **kwargs):
    return SparseReward(gym.make(inner_id, **kwargs))


def register_gymnasium() -> None:
    for env_id, inner in SPARSE_GYMNASIUM.items():
        if env_id in gym.registry:
            continue
        base = gym.spec(inner)
        gym.register(
            env_id,
            entry_point=_make_sparse,  # type: ignore[arg-type]  # a factory taking kwargs
            kwargs={"inner_id": inner},
            max_episode_steps=base.max_episode_steps,
            reward_threshold=base.reward_threshold,
        )


class SparseRewardGymnax:
    """The same for a gymnax env, through the calls bcrl's rollout makes (reset_env, step_env,
    is_truncated and the spaces); the running total lives beside the inner state."""

    def __init__(self, inner):
        self.inner = inner

    @property
    def default_params(self):
        return self.inner.default_params

    def action_space(self, params):
        return self.inner.action_space(params)

    def observation_space(self, params):
        return self.inner.observation_space(params)

    def reset_env(self, key, params):
        obs, state = self.inner.reset_env(key, params)
        return obs, (state, jnp.float32(0.0))

    def is_truncated(self, state, params):
        return self.inner.is_truncated(state[0], params)

    def step_env(self, key, state, action, params):
        inner_state, total = state
        obs, inner_state, reward, terminated, info = self.inner.step_env(
            key, inner_state, action, params
        )
        total = total + reward
        done = terminated | self.inner.is_truncated(inner_state, params)
        return obs, (inner_state, total), jnp.where(done, total, 0.0), terminated, info
