"""What `bcrl.train` works out once, before any episode: the plan (env, algorithm, seed
batches), your own env or VectorEnv registered under its id, the default seed batch, the
compilation cache, and the checks that can refuse a config before any work (memory, the env's
fit, a saved starting agent)."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import jax

from bcrl import cache, envs
from bcrl.algos import Algorithm, make_algorithm
from bcrl.config import TrainConfig
from bcrl.envs import host
from bcrl.errors import ConfigError
from bcrl.io import agent
from bcrl.metrics import metric_columns


@dataclass(frozen=True)
class TrainPlan:
    """What a training call works out once, before any episode: the config (your own env
    registered under its id), its env, the algorithm, the seed batches and the metric columns.
    `bcrl.train_to` makes it to check a config before any folder exists, then hands it on."""

    cfg: TrainConfig
    spec: envs.EnvSpec
    algo: Algorithm
    batches: tuple[tuple[int, ...], ...]
    columns: tuple[str, ...]  # the metric columns (`metrics.metric_columns`), worked out once

    @property
    def episodes(self) -> int:
        """Episodes the whole call plays (what a progress bar counts to)."""
        return self.cfg.episodes * len(self.batches)


def make_plan(cfg: TrainConfig, env=None) -> TrainPlan:
    """The plan of `cfg`; an env the algorithm does not fit, or parameters that do not fit in
    memory, fail here."""
    cfg = with_own_env(cfg, env)
    _enable_compile_cache()
    spec = envs.resolve(cfg.env)
    check_memory(cfg, spec)
    algo = make_algorithm(cfg, spec)
    k = seeds_per_batch(cfg, spec)
    batches = tuple(tuple(cfg.seeds[i : i + k]) for i in range(0, len(cfg.seeds), k))
    return TrainPlan(cfg, spec, algo, batches, metric_columns(cfg))


def with_own_env(cfg: TrainConfig, env) -> TrainConfig:
    """`cfg` with your own `env` registered under `cfg.env` (the default id is Gymnasium's,
    so it is then named after yours); `cfg` as it is without one."""
    if env is None:
        return cfg
    if host.is_vector_env(env):
        return _with_vector_env(cfg, env)
    if cfg.env == TrainConfig().env:
        cfg = cfg.replace(env=envs.own_id(env))
    envs.register(cfg.env, *(env if isinstance(env, tuple) else (env,)))
    return cfg


def _with_vector_env(cfg: TrainConfig, vec) -> TrainConfig:
    """A Gymnasium VectorEnv as a learner's envs (`host.vector_env_settings`): its id and
    size, which must agree with `cfg`'s where `cfg` sets them."""
    env_id, n, workers = host.vector_env_settings(vec)
    default = TrainConfig()
    for name, value in (("env", env_id), ("num_envs", n)):
        mine = getattr(cfg, name)
        if mine != getattr(default, name) and mine != value:
            raise ConfigError(f"{name} {mine!r} differs from the VectorEnv's {value!r}")
    where = "in worker processes" if workers else "in this process"
    print(
        f"bcrl: {n} envs of {env_id} per seed, {where} (your VectorEnv gives the id and the "
        "number; bcrl makes its own envs for each seed)",
        file=sys.stderr,
    )
    return cfg.replace(env=env_id, num_envs=n, env_workers=workers or cfg.env_workers)


def seeds_per_batch(cfg: TrainConfig, spec: envs.EnvSpec) -> int:
    """`cfg.seed_batch`, else 2 for compiled (gymnax, navix) rollouts on a CPU, else every
    seed at once. Batched seeds step in lockstep, so a batch waits for its longest episode; on
    a CPU the batch buys little per update (measured: 10 CartPole seeds x 400 episodes ran 1.5x
    faster in batches of 2 than in one), on an accelerator it is the point. Results do not
    depend on it."""
    if cfg.seed_batch:
        return cfg.seed_batch
    if spec.backend == "gymnax" and jax.default_backend() == "cpu":
        return min(2, len(cfg.seeds))
    return len(cfg.seeds)


def compile_cache_dir() -> Path | None:
    """Where compiled programs are kept between processes: $BCRL_CACHE_DIR, else
    $XDG_CACHE_HOME/bcrl, else ~/.cache/bcrl; None when BCRL_COMPILE_CACHE=0. Safe to delete."""

    if os.environ.get("BCRL_COMPILE_CACHE", "1") == "0":
        return None
    return cache.root() / "jax"


def _enable_compile_cache() -> None:
    """JAX's persistent compilation cache: a repeated config skips XLA compilation (tracing
    still runs). Programs that compile in under 0.5 s are not worth a file."""
    d = compile_cache_dir()
    if d is None or getattr(jax.config, "jax_compilation_cache_dir", None) == str(d):
        return
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return  # an unwritable home: compile every time, as before
    jax.config.update("jax_compilation_cache_dir", str(d))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.5)


def parameter_bytes(cfg: TrainConfig, spec: envs.EnvSpec) -> int:
    """Memory the networks need for one batch: float32 parameters, their gradients and
    Adam's two moments, for the policy and the value network, per seed in the batch."""

    def count(out: int) -> int:
        sizes = [spec.obs_dim, *cfg.hidden, out]
        return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))

    n = count(max(spec.n_actions, 2 * spec.action_dim, 1)) + count(1)
    batch = max(2, seeds_per_batch(cfg, spec))  # a lone seed trains beside a copy
    return n * 4 * 4 * batch


def _available_bytes() -> int:
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")


def check_memory(cfg: TrainConfig, spec: envs.EnvSpec) -> None:
    """Refuse, before allocating, networks that cannot fit in memory."""
    need, have = parameter_bytes(cfg, spec), _available_bytes()
    if need > have:
        raise ConfigError(
            f"hidden sizes {','.join(map(str, cfg.hidden))} with {seeds_per_batch(cfg, spec)}"
            f" seeds per batch need about {need / 2**30:.1f} GiB for parameters and optimizer "
            f"state alone; {have / 2**30:.1f} GiB is available"
        )


def preflight(configs, seeds) -> None:
    """Every check that can be made before a store exists, for each config of an experiment
    on `seeds`: its env resolves, its algorithm fits the env, its networks fit in memory, its
    saved starting agent fits it. A ConfigError names the first that fails."""
    fitted = set()
    for cfg in configs:
        spec = envs.resolve(cfg.env)
        check_memory(cfg, spec)
        if (cfg.env, cfg.algo) not in fitted:
            make_algorithm(cfg.replace(kernel="jax"), spec)  # the fit, not the kernel's build
            fitted.add((cfg.env, cfg.algo))
        if cfg.init_from is not None:
            agent.starting_policies(cfg, spec, tuple(seeds))
