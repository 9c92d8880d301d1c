"""Environment registry: an id names a backend and an environment.

`gymnax:CartPole-v1` is a JAX-native gymnax env (the whole rollout compiles); any other id is
a Gymnasium env stepped from the host. Only discrete actions and flat vector observations are
supported, since the algorithms are categorical-policy REINFORCE variants.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from functools import lru_cache

from bcrl.errors import ConfigError

GYMNAX_PREFIX = "gymnax:"
ALIASES = {"LunarLander-v2": "LunarLander-v3"}  # Gymnasium 1.x removed v2
_SUPPORTED = (
    "supported: Gymnasium ids with a Discrete action space and a flat Box observation "
    "(e.g. CartPole-v1, LunarLander-v3, Acrobot-v1) or gymnax ids written "
    "gymnax:NAME (e.g. gymnax:CartPole-v1)"
)


@dataclass(frozen=True)
class EnvSpec:
    id: str  # canonical id, e.g. "CartPole-v1" or "gymnax:CartPole-v1"
    backend: str  # "gymnax" | "gymnasium"
    name: str  # id without the backend prefix
    obs_dim: int
    n_actions: int
    max_steps: int  # episode length cap (time limit), the size of a padded trajectory
    solve_threshold: float | None  # 100-episode moving average that counts as solved


def canonical_id(env_id: str) -> str:
    prefix = GYMNAX_PREFIX if env_id.startswith(GYMNAX_PREFIX) else ""
    name = env_id[len(prefix) :]
    if name in ALIASES:
        print(f"bcrl: {name} is not in Gymnasium 1.x; using {ALIASES[name]}", file=sys.stderr)
        name = ALIASES[name]
    return prefix + name


def _gymnasium_threshold(name: str) -> float | None:
    import gymnasium as gym

    try:
        return gym.spec(name).reward_threshold
    except gym.error.Error:
        return None


def _check_spaces(env_id: str, action_space, obs_shape: tuple[int, ...], discrete: bool) -> int:
    if not discrete:
        raise ConfigError(
            f"env {env_id!r} has a {type(action_space).__name__} action space; "
            f"only discrete actions are supported ({_SUPPORTED})"
        )
    if len(obs_shape) != 1:
        raise ConfigError(
            f"env {env_id!r} has observations of shape {obs_shape} (an image or "
            f"grid); only flat vector observations are supported ({_SUPPORTED})"
        )
    return obs_shape[0]


@lru_cache(maxsize=64)
def resolve(env_id: str) -> EnvSpec:
    """Check an env id and describe it; raises ConfigError naming what is wrong."""
    env_id = canonical_id(env_id)
    if env_id.startswith(GYMNAX_PREFIX):
        return _resolve_gymnax(env_id)
    return _resolve_gymnasium(env_id)


def _resolve_gymnasium(env_id: str) -> EnvSpec:
    import gymnasium as gym

    try:
        env = gym.make(env_id)
    except gym.error.Error as e:
        raise ConfigError(f"unknown env {env_id!r} ({type(e).__name__}); {_SUPPORTED}") from None
    except ImportError as e:
        raise ConfigError(f"env {env_id!r} needs a missing package ({e}); {_SUPPORTED}") from None
    try:
        obs_space, act_space = env.observation_space, env.action_space
        is_box = isinstance(obs_space, gym.spaces.Box)
        if not is_box:
            raise ConfigError(
                f"env {env_id!r} has a {type(obs_space).__name__} observation space; {_SUPPORTED}"
            )
        discrete = isinstance(act_space, gym.spaces.Discrete)
        obs_dim = _check_spaces(env_id, act_space, obs_space.shape, discrete)
        max_steps = env.spec.max_episode_steps or 10_000
        return EnvSpec(
            env_id,
            "gymnasium",
            env_id,
            obs_dim,
            int(act_space.n),
            int(max_steps),
            _gymnasium_threshold(env_id),
        )
    finally:
        env.close()


def _resolve_gymnax(env_id: str) -> EnvSpec:
    import gymnax
    from gymnax.environments import spaces

    name = env_id[len(GYMNAX_PREFIX) :]
    if name not in gymnax.registered_envs:
        raise ConfigError(f"unknown env {env_id!r}; {_SUPPORTED}")
    env, params = gymnax.make(name)
    act_space = env.action_space(params)
    obs_shape = tuple(env.observation_space(params).shape)
    obs_dim = _check_spaces(env_id, act_space, obs_shape, isinstance(act_space, spaces.Discrete))
    return EnvSpec(
        env_id,
        "gymnax",
        name,
        obs_dim,
        int(act_space.n),
        int(params.max_steps_in_episode),
        _gymnasium_threshold(name),
    )


def make_gymnax(spec: EnvSpec):
    import gymnax

    return gymnax.make(spec.name)


def make_gymnasium(spec: EnvSpec, **kwargs):
    import gymnasium as gym

    return gym.make(spec.name, **kwargs)
