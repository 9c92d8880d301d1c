"""Environment registry: an id names a backend and an environment.

`gymnax:CartPole-v1` is a JAX-native gymnax env (the whole rollout compiles); any other id is
a Gymnasium env stepped from the host. Actions are discrete (a categorical policy) or a 1-D
Box (a diagonal Gaussian policy, `bcrl.core.policies`); observations are flat vectors (gymnax grid
observations, as DeepSea's, are flattened). gymnax constructor options follow a '?':
`gymnax:DeepSea-bsuite?size=10`. `navix:<id>` is a navix gridworld (`bcrl.envs.navix`), run
through the gymnax interface (backend "gymnax": the whole rollout compiles). `envpool:<id>` is
envpool's C++ env (the `envpool` extra), stepped from the host in one batch (`bcrl.envs.host`).
Sparse-reward variants are in `bcrl.envs.sparse`. Your own envs: `register` (a gymnax
`Environment` instance or a Gymnasium env factory; `bcrl.register_env`; kept by
`bcrl.envs.custom`). The backends' own code is in `sparse.py`, `navix.py`, `rollout.py`,
`host.py` and `gymnax_import.py`; this module is the one error contract of an id (with its
hints: other versions, did-you-mean, envs that download) and the `EnvSpec` cache.
"""

from __future__ import annotations

import difflib
import sys
from dataclasses import dataclass
from functools import lru_cache, partial

from bcrl.envs import custom, host, navix, sparse
from bcrl.envs.gymnax_import import gymnax as _gymnax
from bcrl.errors import ConfigError

GYMNAX_PREFIX = "gymnax:"
ALIASES = {"LunarLander-v2": "LunarLander-v3"}  # Gymnasium 1.x removed v2
# Solve thresholds of envs Gymnasium does not know. DeepSea: the treasure pays 1 minus a move
# cost of 0.01 in all; an average of 0.9 means it is found in about 90% of the episodes.
THRESHOLDS = {"DeepSea-bsuite": 0.9}
_SUPPORTED = (
    "supported: Gymnasium ids with a Discrete or 1-D Box action space and a flat Box "
    "observation (e.g. CartPole-v1, LunarLander-v3, Pendulum-v1) or gymnax ids written "
    "gymnax:NAME (e.g. gymnax:CartPole-v1)"
)


@dataclass(frozen=True)
class EnvSpec:
    id: str  # canonical id, e.g. "CartPole-v1" or "gymnax:CartPole-v1"
    backend: str  # "gymnax" (JAX envs, navix's too: compiled rollouts) | "gymnasium" | "envpool"
    name: str  # id without the backend prefix
    obs_dim: int
    n_actions: int  # discrete actions; 0 for a continuous action space
    max_steps: int  # episode length cap (time limit), the size of a padded trajectory
    solve_threshold: float | None  # 100-episode moving average that counts as solved
    action_dim: int = 0  # continuous (Box) actions: their number; 0 for discrete
    action_low: tuple[float, ...] = ()  # Box bounds, one per action dimension
    action_high: tuple[float, ...] = ()

    def actions_shape(self) -> tuple[int, int]:
        """(discrete actions, continuous action dimensions): what a saved policy must match."""
        return self.n_actions, self.action_dim


def canonical_id(env_id: str) -> str:
    prefix = GYMNAX_PREFIX if env_id.startswith(GYMNAX_PREFIX) else ""
    name = env_id[len(prefix) :]
    if name in ALIASES:
        print(f"bcrl: {name} is not in Gymnasium 1.x; using {ALIASES[name]}", file=sys.stderr)
        name = ALIASES[name]
    return prefix + name


def _gymnasium_threshold(name: str) -> float | None:
    import gymnasium as gym

    sparse.register_gymnasium()
    name = sparse.SPARSE_GYMNAX.get(name, name)
    try:
        return gym.spec(name).reward_threshold
    except gym.error.Error:
        return None


def _check_spaces(env_id: str, action_space, obs_shape: tuple[int, ...], discrete: bool) -> int:
    box = type(action_space).__name__ == "Box" and len(action_space.shape) == 1
    if not (discrete or box):
        shape = getattr(action_space, "shape", None)
        raise ConfigError(
            f"env {env_id!r} has a {type(action_space).__name__} action space of shape "
            f"{shape}; only Discrete and 1-D Box actions are supported ({_SUPPORTED})"
        )
    if len(obs_shape) != 1:
        raise ConfigError(
            f"env {env_id!r} has observations of shape {obs_shape} (an image or "
            f"grid); only flat vector observations are supported ({_SUPPORTED})"
        )
    return obs_shape[0]


def _actions(env_id: str, action_space, discrete: bool) -> dict:
    """EnvSpec fields of an action space (Gymnasium's or gymnax's)."""
    import numpy as np

    if discrete:
        return {"n_actions": int(action_space.n)}
    shape = action_space.shape
    low = np.broadcast_to(np.asarray(action_space.low, float), shape)
    high = np.broadcast_to(np.asarray(action_space.high, float), shape)
    if not (np.isfinite(low).all() and np.isfinite(high).all()):
        raise ConfigError(
            f"env {env_id!r} has unbounded Box actions (low {low}, high {high}); "
            "a Gaussian policy here needs finite bounds to clip to"
        )
    return {
        "n_actions": 0,
        "action_dim": int(shape[0]),
        "action_low": tuple(map(float, low)),
        "action_high": tuple(map(float, high)),
    }


def own_id(env) -> str:
    """An id for your own env, named after it: 'Corridor-v0' for a Gymnasium env (class,
    factory or instance), 'gymnax:NAME' for a gymnax Environment (or (env, params))."""
    one = env[0] if isinstance(env, tuple) else env
    if hasattr(one, "step_env"):
        return f"{GYMNAX_PREFIX}{type(one).__name__}"
    name = getattr(one, "__name__", None) or type(getattr(one, "unwrapped", one)).__name__
    return f"{name}-v0"


def register(
    env_id: str,
    env,
    params=None,
    *,
    max_episode_steps: int | None = None,
    threshold: float | None = None,
) -> str:
    """Make your own env trainable under `env_id` (returned).

    - a gymnax `Environment` instance (its `params`, default: `env.default_params`): `env_id`
      is `gymnax:NAME`; the whole rollout compiles as for gymnax's own envs;
    - a callable returning a Gymnasium env (a class or a factory): it must pass Gymnasium's
      env checker (`gymnasium.utils.env_checker.check_env`), whose message is the error when
      it does not; it is registered in Gymnasium under `env_id` with `max_episode_steps`.

    Registering a taken id again is allowed only with the same env (ids name runs)."""
    if not isinstance(env_id, str) or not env_id:
        raise ConfigError(f"env id must be a non-empty string, got {env_id!r}")
    if env_id.startswith(GYMNAX_PREFIX):
        name = env_id[len(GYMNAX_PREFIX) :]
        if not hasattr(env, "step_env") or not hasattr(env, "reset_env"):
            raise ConfigError(
                f"env {env_id!r}: a gymnax: id needs a gymnax Environment instance, got "
                f"{type(env).__name__}"
            )
        if not name or "?" in name or ":" in name:
            raise ConfigError(f"env {env_id!r}: write gymnax:NAME (no '?' options, no ':')")
        params = env.default_params if params is None else params
        old = custom.GYMNAX.get(name)
        if old is not None and (old[0] is not env or old[1] is not params):
            raise ConfigError(f"env {env_id!r} is already registered with another env")
        custom.taken_by_gymnax(name, old)
        custom.GYMNAX[name] = (env, params, threshold)
    else:
        env = custom.factory_of(env_id, env)
        if not callable(env):
            raise ConfigError(
                f"env {env_id!r}: give a gymnax Environment (under a gymnax: id), a Gymnasium "
                f"env, or a callable returning one, got {type(env).__name__}"
            )
        custom.register_gymnasium(env_id, env, max_episode_steps, threshold)
    resolve.cache_clear()
    return env_id


register_env = register  # as `bcrl.register_env`


@lru_cache(maxsize=64)
def resolve(env_id: str) -> EnvSpec:
    """Check an env id and describe it; raises ConfigError naming what is wrong."""

    env_id = canonical_id(env_id)
    if env_id.startswith(GYMNAX_PREFIX):
        return _resolve_gymnax(env_id)
    if env_id.startswith(navix.NAVIX_PREFIX):
        name = env_id[len(navix.NAVIX_PREFIX) :]
        return EnvSpec(env_id, "gymnax", name, solve_threshold=None, **navix.describe(env_id))
    if env_id.startswith(host.ENVPOOL_PREFIX):
        return _resolve_envpool(env_id)
    return _resolve_gymnasium(env_id)


def _resolve_envpool(env_id: str) -> EnvSpec:
    """`envpool:NAME`: envpool's C++ env NAME, stepped from the host in one batch."""
    import gymnasium as gym

    name = env_id[len(host.ENVPOOL_PREFIX) :]
    obs_space, act_space, limit, threshold = host.envpool_spaces(env_id, name)
    discrete = isinstance(act_space, gym.spaces.Discrete)
    obs_dim = _check_spaces(env_id, act_space, tuple(obs_space.shape or ()), discrete)
    return EnvSpec(
        id=env_id,
        backend="envpool",
        name=name,
        obs_dim=obs_dim,
        max_steps=limit,
        solve_threshold=None if threshold is None else float(threshold),
        **_actions(env_id, act_space, discrete),
    )


def _registered_gymnasium_id(env_id: str) -> str:
    """Refuse Gymnasium's 'module:Env' ids: gym.make would import that module (from the
    working directory, say), so a stored agent or spec could run code."""
    import gymnasium as gym

    sparse.register_gymnasium()
    if ":" in env_id:
        raise ConfigError(
            f"env {env_id!r}: ids of the form module:Env import a module and are refused; "
            "register your env with gymnasium.register() in your own code and pass its id"
        )
    if env_id not in gym.registry:
        raise ConfigError(
            f"unknown env {env_id!r}{_hint(env_id, list(gym.registry))}; {_SUPPORTED}"
        )
    return env_id


def _hint(env_id: str, known: list[str]) -> str:
    """' (Gymnasium has Taxi-v3's newer version Taxi-v4)', ' (did you mean CartPole-v1?)',
    or '': what Gymnasium's own error would have said, or the closest registered id."""

    base, _, version = env_id.rpartition("-v")
    if base and version.isascii() and version.isdigit():
        versions = sorted(
            int(k.rpartition("-v")[2])
            for k in known
            if k.rpartition("-v")[0] == base and k.rpartition("-v")[2].isdigit()
        )
        if versions:
            return f" (Gymnasium has {base} as version {', '.join(f'v{v}' for v in versions)})"
    lower = {k.lower(): k for k in known}
    if env_id.lower() in lower:
        return f" (did you mean {lower[env_id.lower()]}?)"
    close = difflib.get_close_matches(env_id, known, n=1, cutoff=0.8)
    return f" (did you mean {close[0]}?)" if close else ""


def _user_env(env_id: str) -> bool:
    """Registered by the user (their own code), not by Gymnasium or bcrl."""
    import gymnasium as gym

    entry = gym.spec(env_id).entry_point
    ours = env_id in sparse.SPARSE_GYMNASIUM or env_id in custom.GYMNASIUM
    return not ours and not (isinstance(entry, str) and entry.startswith("gymnasium."))


def _resolve_gymnasium(env_id: str) -> EnvSpec:
    import gymnasium as gym

    _registered_gymnasium_id(env_id)
    if _user_env(env_id):  # bcrl.register_env checked it already
        custom.check_gymnasium_env(env_id, lambda: gym.make(env_id))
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
        obs_dim = _check_spaces(env_id, act_space, tuple(obs_space.shape or ()), discrete)
        max_steps = (env.spec.max_episode_steps if env.spec else None) or 10_000
        return EnvSpec(
            id=env_id,
            backend="gymnasium",
            name=env_id,
            obs_dim=obs_dim,
            max_steps=int(max_steps),
            solve_threshold=_gymnasium_threshold(env_id),
            **_actions(env_id, act_space, discrete),
        )
    finally:
        env.close()


# gymnax envs that fetch a data set when made (this machine, and many, reach no such host)
NEEDS_DOWNLOAD = {"MNISTBandit-bsuite": "MNIST"}


def _gymnax_options(env_id: str, text: str) -> dict:
    """'size=10,seed=3' -> {'size': 10, 'seed': 3} (integers, floats or words)."""
    options: dict[str, int | float | str] = {}
    for part in filter(None, text.split(",")):
        key, sep, text_value = part.partition("=")
        if not sep or not key.isidentifier():
            raise ConfigError(f"bad option {part!r} in env {env_id!r}; write e.g. ?size=10")
        value: int | float | str = text_value
        for parse in (int, float) if text_value.isascii() else ():  # not other scripts' digits
            try:
                value = parse(text_value)
                break
            except ValueError:
                pass
        if key == "size" and not (isinstance(value, int) and value >= 1):
            raise ConfigError(f"env {env_id!r}: size must be an integer >= 1, got {text_value!r}")
        options[key] = value
    return options


def make_gymnax(spec: EnvSpec):
    """(env, params) for a gymnax id: registered gymnax envs, with options, or bcrl's sparse
    variants."""
    gymnax = _gymnax()

    if spec.id.startswith(navix.NAVIX_PREFIX):
        return navix.make(spec.name)
    base, _, opts = spec.name.partition("?")
    if base in custom.GYMNAX:
        return custom.GYMNAX[base][:2]
    options = _gymnax_options(spec.id, opts)
    if base in sparse.SPARSE_GYMNAX:
        env, params = gymnax.make(sparse.SPARSE_GYMNAX[base], **options)
        return sparse.SparseRewardGymnax(env), params
    return gymnax.make(base, **options)


def _resolve_gymnax(env_id: str) -> EnvSpec:
    gymnax = _gymnax()
    from gymnax.environments import spaces

    name = env_id[len(GYMNAX_PREFIX) :]
    base = name.partition("?")[0]
    own = base in custom.GYMNAX
    if not own and base not in gymnax.registered_envs and base not in sparse.SPARSE_GYMNAX:
        raise ConfigError(f"unknown env {env_id!r}; {_SUPPORTED}")
    if base in NEEDS_DOWNLOAD:
        raise ConfigError(
            f"env {env_id!r} downloads {NEEDS_DOWNLOAD[base]} when made; bcrl fetches no data, "
            "so it is not supported"
        )
    spec = EnvSpec(env_id, "gymnax", name, 0, 0, 0, None)
    try:
        env, params = make_gymnax(spec)
        env.action_space(params), env.observation_space(params)
    except ConfigError:
        raise
    except Exception as e:  # noqa: BLE001 - an option the env does not take or cannot hold
        raise ConfigError(f"env {env_id!r} rejects its options ({type(e).__name__}: {e})") from None
    act_space = env.action_space(params)
    obs_shape = tuple(env.observation_space(params).shape)
    discrete = isinstance(act_space, spaces.Discrete)
    if len(obs_shape) == 2:
        obs_shape = (obs_shape[0] * obs_shape[1],)  # a grid, flattened by the rollout
    obs_dim = _check_spaces(env_id, act_space, obs_shape, discrete)
    if own:
        threshold = custom.GYMNAX[base][2]
    else:
        threshold = THRESHOLDS.get(base, _gymnasium_threshold(base))
    return EnvSpec(
        id=env_id,
        backend="gymnax",
        name=name,
        obs_dim=obs_dim,
        max_steps=int(params.max_steps_in_episode),
        solve_threshold=threshold,
        **_actions(env_id, act_space, discrete),
    )


def make_gymnasium(spec: EnvSpec, **kwargs):
    """One host env of `spec` (Gymnasium's, or an envpool env behind the same calls)."""
    import gymnasium as gym

    if spec.backend == "envpool":
        if kwargs:
            raise ConfigError(
                f"env {spec.id!r}: envpool envs draw no frames; `bcrl evaluate` plays it"
            )
        return host.EnvpoolEnv(spec.name)
    return gym.make(_registered_gymnasium_id(spec.name), **kwargs)


def host_source(spec: EnvSpec, env_workers: int = 0):
    """What a host rollout makes its envs from (`host.make_group`): envpool's maker, a factory
    that worker processes can unpickle (Gymnasium's registration of the id, which carries a
    user's env), or `make_gymnasium`."""
    import gymnasium as gym

    if spec.backend == "envpool":
        return host.EnvpoolMaker(spec.name)
    if env_workers > 0:
        return partial(gym.make, gym.spec(_registered_gymnasium_id(spec.name)))
    return partial(make_gymnasium, spec)
