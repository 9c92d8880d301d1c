"""Your own envs, as `bcrl.envs.register` keeps them: gymnax Environments by name, Gymnasium
factories by id (an env instance becomes a factory of copies, one per seed), and the checks a
registration passes (Gymnasium's env checker; no id of gymnax's own taken)."""

from __future__ import annotations

import copy
import warnings

from bcrl.envs import sparse
from bcrl.envs.gymnax_import import gymnax as _gymnax
from bcrl.errors import ConfigError

# Your own gymnax envs, by name (without the prefix): (env, params, solve threshold). Kept in
# this process only: runs with workers > 1 or on Ray need envs registered by id in Gymnasium
# or gymnax there too.
GYMNAX: dict[str, tuple] = {}
GYMNASIUM: dict[str, object] = {}  # id -> the factory registered under it


COPIED: dict[int, object] = {}  # id(instance) -> its factory: registering it again is the same env


def factory_of(env_id: str, env):
    """A Gymnasium env instance (wrapped or not), as users hold one, becomes a factory of deep
    copies (one per seed, so seeds share no state); one that cannot be copied is an error."""

    import gymnasium as gym

    if not isinstance(env, gym.Env):
        return env
    if id(env) in COPIED:
        return COPIED[id(env)]
    try:
        copy.deepcopy(env)
    except Exception as e:  # noqa: BLE001 - whatever stops a copy: one line, not a traceback
        raise ConfigError(
            f"env {env_id!r}: this {type(env).__name__} instance cannot be copied per seed "
            f"({type(e).__name__}: {e}); pass a function that makes one instead"
        ) from None

    def make():
        return copy.deepcopy(env)

    COPIED[id(env)] = make
    return make


def taken_by_gymnax(name: str, old) -> None:
    gymnax = _gymnax()

    if old is None and (name in gymnax.registered_envs or name in sparse.SPARSE_GYMNAX):
        raise ConfigError(f"env 'gymnax:{name}' is one of gymnax's own; pick another name")


def register_gymnasium(env_id, factory, max_episode_steps, threshold) -> None:
    import gymnasium as gym

    if ":" in env_id or not env_id.strip():
        raise ConfigError(f"env {env_id!r}: a Gymnasium id has no ':' (write e.g. MyEnv-v0)")
    if env_id in gym.registry:
        if GYMNASIUM.get(env_id) is factory:
            return
        raise ConfigError(f"env {env_id!r} is already registered in Gymnasium; pick another id")
    check_gymnasium_env(env_id, factory)
    gym.register(
        id=env_id,
        entry_point=factory,
        max_episode_steps=max_episode_steps,
        reward_threshold=threshold,
    )
    GYMNASIUM[env_id] = factory


def check_gymnasium_env(env_id: str, factory) -> None:
    """Gymnasium's env checker on a fresh env of `factory`; its message as a ConfigError."""

    from gymnasium.utils.env_checker import check_env

    try:
        env = factory()
    except Exception as e:  # noqa: BLE001 - the user's constructor: any failure is their env's
        raise ConfigError(f"env {env_id!r}: creating it failed ({type(e).__name__}: {e})") from None
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the checker's advice; its errors still raise
            check_env(getattr(env, "unwrapped", env), skip_render_check=True)
    except Exception as e:  # noqa: BLE001 - the checker raises AssertionError, TypeError, ...
        msg = " ".join(str(e).split()) or type(e).__name__
        raise ConfigError(f"env {env_id!r} fails Gymnasium's env checker: {msg}") from None
    finally:
        try:
            env.close()
        except Exception:  # noqa: BLE001, S110 - closing a broken env must not hide the error
            pass
