"""What a training config may hold: the allowed values and limits, every check `TrainConfig`
runs on itself, and the parsers of seeds and hidden sizes. Pure data and functions of a config
(no JAX): the fields themselves, with their defaults and help, are `bcrl.config.TrainConfig`."""

from __future__ import annotations

import dataclasses
import math
import re
import struct

from bcrl import registry
from bcrl.core.order import Granularity, Order
from bcrl.errors import ConfigError

MAX_SEED = 2**31 - 1  # seeds become int32 PRNG keys
MAX_SEEDS = 100_000  # in one command
MAX_EPISODES = 10**8
MAX_TOTAL_STEPS = 10**12
MAX_EVAL_EPISODES = 10_000  # per evaluation; they run side by side in memory
MAX_NUM_ENVS = 4096  # per seed; their episodes are held in memory together
MAX_ENV_WORKERS = 64  # worker processes stepping Gymnasium envs (env_workers)
ALGOS = registry.names()  # each algorithm's flags: bcrl.registry, declared once
VALUE_BASED = registry.names(value_based=True)  # their network gives action values; greedy
EVAL_MODES = ("sampled", "deterministic")  # how evaluation during training acts
OPTIMIZERS = ("adam", "sgd")
ACTIVATIONS = ("relu", "tanh")  # bcrl.core.networks implements each
BASELINES = ("live", "frozen")
GRADIENT_AT = ("current", "episode-start")
KERNELS = ("auto", "jax", "fused")


REINFORCE = registry.names(returns=True)
FUSED = registry.names(fused=True)  # the algorithms the fused kernel computes (--kernel)

WITH_VALUE_NET = registry.names(value_net=True)
WITH_CRITIC = registry.names(critic=True)
DQNS = registry.names(epsilon=True)
REPLAY = registry.names(replay=True)  # they learn from a replay memory of whole episodes


def _words(names: tuple[str, ...]) -> str:
    """'a, b and c': algorithm names in a sentence."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def option(default, help, applies: tuple[str, ...] = ALGOS):
    """A field with its help text and the algorithms it applies to: the CLI option, its
    --help and the notice for an option an algorithm ignores all come from here."""
    return dataclasses.field(default=default, metadata={"help": help, "applies": applies})


def _float32(v: float) -> float:
    """v rounded to float32 (what JAX and the fused kernel compute with), without NumPy."""

    try:
        return struct.unpack("f", struct.pack("f", v))[0]
    except OverflowError:
        return math.inf


FLOAT32_TINY = 2.0**-126  # float32's smallest normal number; below it XLA's CPU code may flush


def check_float32(name: str, v: float) -> None:
    """Refuse a value that float32 (what training computes in) would turn into infinity, or a
    nonzero one it would turn into 0 or a subnormal: the run would silently use another."""
    f = _float32(v)
    shown = name.replace("_", "-")
    if not math.isfinite(f):
        raise ConfigError(
            f"{shown} {v!r} is {f} in float32, the precision training uses; give at most 3.4e+38"
        )
    if v != 0 and abs(f) < FLOAT32_TINY:
        raise ConfigError(
            f"{shown} {v!r} is {f!r} in float32, the precision training uses; give 0 or at "
            "least 1.2e-38"
        )


# Integer options: the range each is checked against. The upper bounds are far past any use and
# within what the code takes (int32 counters and indices, the memory a buffer or a loop needs).
INT_RANGES = {
    "n_steps": (0, 1_000_000),  # past an episode's length it is the whole return
    "epochs": (1, 10_000),
    "buffer_episodes": (1, 100_000),
    "target_every": (1, MAX_EPISODES),
    "epsilon_episodes": (1, MAX_EPISODES),
    "replay_ratio": (1, 10_000),
    "warmup_episodes": (0, MAX_EPISODES),
    "eval_every": (0, MAX_EPISODES),
    "eval_episodes": (1, MAX_EVAL_EPISODES),
}


def _number(v) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


# A field's annotation -> (its check, what it must be). Tuples, optional integers and strings
# have rules of their own below.
TYPE_CHECKS = {
    "bool": (lambda v: isinstance(v, bool), "true or false"),
    "int": (lambda v: isinstance(v, int) and not isinstance(v, bool), "an integer"),
    "float": (_number, "a number"),
    "float | None": (lambda v: v is None or _number(v), "a number"),
    "str": (lambda v: isinstance(v, str), "a string"),
}


def _check_types(cfg) -> None:
    """Each field holds its annotation's type: a TOML or API value like ["no"] for a boolean,
    or true for a number, is refused rather than read by truthiness."""
    for f in dataclasses.fields(cfg):
        check = TYPE_CHECKS.get(str(f.type))
        v = getattr(cfg, f.name)
        if check and not check[0](v):
            raise ConfigError(f"{f.name.replace('_', '-')} must be {check[1]}, got {v!r}")


def check_train_config(cfg) -> None:
    """Every check of a TrainConfig: one line naming the first bad field and what is allowed."""
    _check_types(cfg)
    if cfg.algo not in ALGOS:
        raise ConfigError(f"unknown algo {cfg.algo!r}; allowed: {', '.join(ALGOS)}")
    Order.parse(cfg.order)
    if cfg.optimizer not in OPTIMIZERS:
        raise ConfigError(f"unknown optimizer {cfg.optimizer!r}; allowed: {', '.join(OPTIMIZERS)}")
    Granularity.parse(cfg.granularity)
    for name in ("lr", "value_lr"):
        v = getattr(cfg, name)
        if v is None and name == "value_lr":
            continue
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
            raise ConfigError(f"{name.replace('_', '-')} must be a positive number, got {v!r}")
        if not 0 < _float32(v) < math.inf:  # the optimizers compute in float32
            raise ConfigError(
                f"{name.replace('_', '-')} {v!r} is {_float32(v)!r} in float32, the "
                "precision training uses; give a rate between 1.4e-45 and 3.4e+38"
            )
    if not (isinstance(cfg.gamma, int | float) and 0.0 <= cfg.gamma <= 1.0):
        raise ConfigError(f"gamma must be in [0, 1], got {cfg.gamma!r}")
    check_float32("gamma", cfg.gamma)
    if (
        not isinstance(cfg.hidden, tuple)
        or not cfg.hidden
        or not all(isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in cfg.hidden)
    ):
        raise ConfigError(f"hidden sizes must be positive integers, got {cfg.hidden!r}")
    if cfg.activation not in ACTIVATIONS:
        raise ConfigError(
            f"unknown activation {cfg.activation!r}; allowed: {', '.join(ACTIVATIONS)}"
        )
    for name in ("episodes", "episodes_per_call"):
        v = getattr(cfg, name)
        if not isinstance(v, int) or v < 1:
            raise ConfigError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
    if cfg.episodes > MAX_EPISODES:
        raise ConfigError(
            f"episodes must be at most {MAX_EPISODES:,} (one run would take years), "
            f"got {cfg.episodes:,}"
        )
    if cfg.total_steps is not None and (
        not isinstance(cfg.total_steps, int)
        or isinstance(cfg.total_steps, bool)
        or not 1 <= cfg.total_steps <= MAX_TOTAL_STEPS
    ):
        raise ConfigError(
            f"total-steps must be an integer in [1, {MAX_TOTAL_STEPS:,}], got {cfg.total_steps!r}"
        )
    if cfg.seed_batch is not None and (
        not isinstance(cfg.seed_batch, int)
        or isinstance(cfg.seed_batch, bool)
        or cfg.seed_batch < 1
    ):
        raise ConfigError(f"seed-batch must be a positive integer, got {cfg.seed_batch!r}")
    if not cfg.seeds or not all(
        isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in cfg.seeds
    ):
        raise ConfigError(f"seeds must be integers in [0, {MAX_SEED}], got {cfg.seeds!r}")
    if len(set(cfg.seeds)) != len(cfg.seeds):
        raise ConfigError(f"seeds must not repeat, got {cfg.seeds!r}")
    if cfg.init_from is not None and not (isinstance(cfg.init_from, str) and cfg.init_from):
        raise ConfigError(f"init-from must be a saved agent's folder, got {cfg.init_from!r}")
    _check_algo_options(cfg)
    _check_num_envs(cfg)


def _check_num_envs(cfg) -> None:
    n = cfg.num_envs
    if not isinstance(n, int) or not 1 <= n <= MAX_NUM_ENVS:
        raise ConfigError(f"num-envs must be an integer in [1, {MAX_NUM_ENVS:,}], got {n!r}")
    w = cfg.env_workers
    if not isinstance(w, int) or isinstance(w, bool) or not 0 <= w <= MAX_ENV_WORKERS:
        raise ConfigError(f"env-workers must be an integer in [0, {MAX_ENV_WORKERS}], got {w!r}")
    if w and cfg.env.startswith(("gymnax:", "navix:", "envpool:")):
        raise ConfigError(
            f"env-workers {w} applies to Gymnasium envs; {cfg.env} steps inside "
            + (
                "envpool's own threads"
                if cfg.env.startswith("envpool:")
                else "the compiled rollout"
            )
        )
    check_intervals(cfg, episodes=cfg.episodes, eval_every=cfg.eval_every)


def check_intervals(cfg, **every: int | None) -> None:
    """Intervals in episodes (checkpoint_every=, save_every=) fall at the end of a round
    of num_envs episodes."""
    for name, k in every.items():
        if k and k % cfg.num_envs:
            raise ConfigError(
                f"{name.replace('_', '-')} {k} is not a multiple of num-envs "
                f"{cfg.num_envs}: each round plays {cfg.num_envs} episodes"
            )


def _check_algo_options(cfg) -> None:
    def need(ok: bool, name: str, what: str):
        if not ok:
            raise ConfigError(f"{name} must be {what}, got {getattr(cfg, name)!r}")

    def integer(name, low, high):
        v = getattr(cfg, name)
        ok = isinstance(v, int) and not isinstance(v, bool) and low <= v <= high
        need(ok, name, f"an integer in [{low:,}, {high:,}]")

    def number(name, low, high):
        v = getattr(cfg, name)
        need(isinstance(v, int | float) and low <= v <= high, name, f"in [{low}, {high}]")
        check_float32(name, v)

    for name, (low, high) in INT_RANGES.items():
        integer(name, low, high)
    number("entropy_coef", 0.0, math.inf)
    for name in ("gae_lambda", "epsilon_start", "epsilon_end", "ebu_beta"):
        number(name, 0.0, 1.0)
    number("tau", 1e-6, 1.0)
    number("clip_eps", 1e-6, 1.0)
    if cfg.max_grad_norm is not None:
        number("max_grad_norm", 1e-12, math.inf)
    reinforce = cfg.algo in REINFORCE
    for name, allowed in (
        ("baseline", BASELINES),
        ("gradient_at", GRADIENT_AT),
        ("kernel", KERNELS),
    ):
        v = getattr(cfg, name)
        if v not in allowed:
            option = name.replace("_", "-")
            raise ConfigError(f"unknown {option} {v!r}; allowed: {', '.join(allowed)}")
    if cfg.kernel == "fused" and cfg.algo not in FUSED:
        raise ConfigError(f"kernel {cfg.kernel!r} applies to {_words(FUSED)} only")
    if cfg.baseline != "live" and cfg.algo != "reinforce-baseline":
        raise ConfigError(f"baseline {cfg.baseline!r} needs algo reinforce-baseline")
    if cfg.diagnostics and not reinforce:
        raise ConfigError(f"diagnostics apply to {_words(REINFORCE)} only")
    if cfg.gradient_at != "current" and not reinforce:
        raise ConfigError(f"gradient-at {cfg.gradient_at!r} applies to {_words(REINFORCE)} only")
    if not reinforce and (cfg.normalize_returns or cfg.discount_policy_gradient):
        raise ConfigError(
            f"normalize-returns and discount-policy-gradient apply to {_words(REINFORCE)} "
            f"only, not to algo {cfg.algo!r}"
        )
    if cfg.algo == "dqn" and cfg.order != "forward":
        raise ConfigError(
            f"algo dqn samples transitions uniformly, so order {cfg.order!r} has no "
            "meaning; use `order` forward (or algo dqn-ebu, whose order is the sweep's)"
        )
    if cfg.algo == "dqn" and cfg.granularity == "episode":
        raise ConfigError(
            "algo dqn needs a minibatch size: granularity step or chunk:K, not episode"
        )


def check_fields(where: str, d, allowed) -> None:
    """The one unknown-field check: names the first unknown field and what is allowed."""
    unknown = sorted(set(d) - set(allowed))
    if unknown:
        raise ConfigError(
            f"{where}: unknown field {unknown[0]!r}; allowed: {', '.join(sorted(allowed))}"
        )


def seeds_text(seeds) -> str:
    """'seed 3', 'seeds 0-4' or 'seeds 1,5,9': seeds as the messages name them."""
    seeds = list(seeds)
    if len(seeds) == 1:
        return f"seed {seeds[0]}"
    if seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"seeds {seeds[0]}-{seeds[-1]}"
    return f"seeds {','.join(map(str, seeds))}"


def parse_seeds(value) -> tuple[int, ...]:
    """The one seed parser: text '0-9' -> 0..9, '3' -> (3,), '0,4,7', parts combined
    ('0-2,7'); or a list of distinct seeds. (A bare count is each command's own notation.)"""
    if isinstance(value, list | tuple):
        if (
            not value
            or len(value) > MAX_SEEDS
            or len(set(value)) != len(value)
            or not all(
                isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED for s in value
            )
        ):
            raise ConfigError(
                f"seeds must be a list of distinct integers in [0, {MAX_SEED}] (at most "
                f"{MAX_SEEDS:,}), got {list(value)!r}"
            )
        return tuple(value)
    if not isinstance(value, str):
        raise ConfigError(f"bad seeds {value!r}; write e.g. 0-9, 3 or 0,4,7, or a list")
    text = value
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part, re.ASCII)  # not superscripts, other digits
        if not m:
            raise ConfigError(f"bad seeds {text!r}; write e.g. 0-9, 3 or 0,4,7")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if hi < lo:
            raise ConfigError(f"bad seed range {part!r} in {text!r}: end before start")
        if hi > MAX_SEED:
            raise ConfigError(f"seed {hi} in {text!r} is too large; seeds lie in [0, {MAX_SEED}]")
        if len(seeds) + hi - lo + 1 > MAX_SEEDS:
            raise ConfigError(f"seeds {text!r} name more than {MAX_SEEDS:,} seeds")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds {text!r} repeat a seed")
    return tuple(seeds)


def parse_hidden(text: str) -> tuple[int, ...]:
    """'128,128' -> (128, 128)."""
    parts = [x.strip() for x in str(text).split(",")]
    if not all(x.isascii() and x.isdigit() for x in parts):  # int() also reads other digits
        raise ConfigError(f"hidden sizes must be positive integers like 128,128, got {text!r}")
    sizes = tuple(int(x) for x in parts)
    if not sizes or any(s <= 0 for s in sizes):
        raise ConfigError(f"hidden sizes must be positive integers like 128,128, got {text!r}")
    return sizes
