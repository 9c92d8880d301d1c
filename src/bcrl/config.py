"""Typed training configuration: the single source of the CLI's options and their checks.

One job: what a run is and how it is executed (`TrainConfig`, and `ExecOptions`, the
execution options that never change results). It is one module (~700 lines) because each
field's default, help, the algorithms it applies to and its validation belong together (the
CLI, specs, sweeps, stored runs and agents all read them from here), and the store key's
frozen field list (and KEY_DEFAULTS, the defaults stored runs were trained with) must sit
beside the fields it freezes. Most of its length is the fields themselves (one per option,
each with its help); ExecOptions and the seed and hidden-size parsers at its end are short."""

from __future__ import annotations

import dataclasses
import math
import re
import struct
from dataclasses import dataclass

from bcrl import registry
from bcrl.core.order import Granularity, Order
from bcrl.core.order import syntax as order_syntax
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


def fused_gap(cfg) -> str | None:
    """Why `cfg` cannot run on the fused kernel (what it does not cover), or None."""
    checks = [
        (cfg.algo in FUSED, f"algo {cfg.algo!r}"),
        # A2C's N envs of a round are one update over all their steps, another shape
        (cfg.algo != "a2c" or cfg.num_envs == 1, f"a2c with num-envs {cfg.num_envs}"),
        (1 <= len(cfg.hidden) <= 3, f"hidden {list(cfg.hidden)} (it takes 1-3 hidden layers)"),
        (cfg.granularity != "episode", "granularity 'episode' (one step: nothing to fuse)"),
        (not cfg.diagnostics, "diagnostics"),
    ]
    for ok, what in checks:
        if not ok:
            return what
    return None


def on_fused_kernel(cfg) -> bool:
    """Whether `cfg` trains on the fused kernel when it builds (--kernel auto or fused)."""
    return cfg.kernel in ("auto", "fused") and fused_gap(cfg) is None


WITH_VALUE_NET = registry.names(value_net=True)
WITH_CRITIC = registry.names(critic=True)
DQNS = registry.names(epsilon=True)
REPLAY = registry.names(replay=True)  # they learn from a replay memory of whole episodes


def _words(names: tuple[str, ...]) -> str:
    """'a, b and c': algorithm names in a sentence."""
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


def _option(default, help, applies: tuple[str, ...] = ALGOS):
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
    option = name.replace("_", "-")
    if not math.isfinite(f):
        raise ConfigError(
            f"{option} {v!r} is {f} in float32, the precision training uses; give at most 3.4e+38"
        )
    if v != 0 and abs(f) < FLOAT32_TINY:
        raise ConfigError(
            f"{option} {v!r} is {f!r} in float32, the precision training uses; give 0 or at "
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


@dataclass(frozen=True)
class TrainConfig:
    """One training configuration; `seeds` train together as one batch.

    Defaults follow the paper where it speaks (2x128 MLPs, Adam, per-step updates) and our
    calibration where it does not (lr 1e-4 for per-step updates, ReLU, gamma 0.99).
    """

    env: str = _option(
        "CartPole-v1",
        "Gymnasium id (CartPole-v1, LunarLander-v3, ...), gymnax:NAME (gymnax:CartPole-v1) or "
        "navix:NAME (navix:Navix-Empty-5x5-v0)",
    )
    algo: str = _option(
        "reinforce-baseline",
        registry.syntax,  # called when the help is read: the registry as it is then
    )
    order: str = _option(
        "backward",
        lambda: (
            f"{order_syntax()} (dqn-ebu, sac: the order of a replayed episode's "
            "minibatches; sac random: uniform replay)"
        ),
    )
    granularity: str = _option(
        "step", "step (one optimizer step per timestep) | chunk:K | episode (one summed step)"
    )
    normalize_returns: bool = _option(
        False, "Equation 1: standardize the episode's returns before the updates", REINFORCE
    )
    gamma: float = _option(0.99, "discount factor")
    # Off by default, as in most code and (by our reading) the paper.
    discount_policy_gradient: bool = _option(
        False, "multiply the step-t policy gradient by gamma^t (the textbook algorithm)", REINFORCE
    )
    # the paper's choice is not stated; Adam is the common one
    optimizer: str = _option("adam", "adam | sgd")
    lr: float = _option(1e-4, "learning rate (the policy's; dqn: the Q network's)")
    value_lr: float | None = _option(
        None, "value network learning rate (sac: the Q networks'; default: --lr)", WITH_CRITIC
    )
    hidden: tuple[int, ...] = _option((128, 128), "hidden layer sizes, e.g. 128,128 or 256,256,256")
    activation: str = _option("relu", "relu | tanh")
    episodes: int = _option(500, "episodes per seed")
    # Samples, not episodes, are what SB3's and rejax's budgets count (total_timesteps).
    total_steps: int | None = _option(
        None,
        "a budget in environment steps: each seed's run ends with the episode that reaches N "
        "steps (--episodes stays the upper bound on episodes)",
    )
    seeds: tuple[int, ...] = _option((0,), "which seeds: a range, list or one seed (0-9, 0,4,7, 3)")
    # What SB3's make_vec_env, rejax's and PureJaxRL's num_envs give: one learner, N envs.
    num_envs: int = _option(
        1,
        "envs per seed, each playing a whole episode with the same policy (a round); a2c and "
        "ppo train on the round's N episodes at once (backward: aligned at their ends), the "
        "others on each in the order they finished; --episodes counts every env's episodes",
    )
    # Results do not change with it: each worker steps the envs (and seeds) the process would.
    env_workers: int = _option(
        0,
        "Gymnasium envs: step a batch's envs in N worker processes at once (0: in this "
        "process, the faster on fast envs; see docs/benchmarks.md)",
    )
    # fewer host round-trips; progress updates between calls
    episodes_per_call: int = _option(50, "gymnax: episodes per compiled call")
    # Batched seeds step in lockstep, so a batch waits for its longest episode. Results do not
    # change with it.
    seed_batch: int | None = _option(
        None, "seeds per vmapped batch (default: 2 for gymnax and navix envs on a CPU, else all)"
    )

    # --- A2C, PPO and DQN ---
    n_steps: int = _option(5, "bootstrap from V after n steps (0: the whole episode)", ("a2c",))
    entropy_coef: float = _option(0.0, "weight of the policy's entropy bonus", ("a2c", "ppo"))
    gae_lambda: float = _option(0.95, "lambda of the advantage estimates", ("ppo",))
    clip_eps: float = _option(0.2, "half-width of the clipped probability ratio", ("ppo",))
    epochs: int = _option(4, "passes over each episode, each in curriculum order", ("ppo",))
    max_grad_norm: float | None = _option(
        None, "clip each network's gradient to this global norm (default: no clipping)"
    )
    buffer_episodes: int = _option(100, "replay memory size, in whole episodes", REPLAY)
    warmup_episodes: int = _option(10, "episodes collected before the first update", REPLAY)
    replay_ratio: int = _option(
        8,
        "stored episodes swept per episode played (dqn, and sac with order random: as many "
        "transitions drawn uniformly)",
        REPLAY,
    )
    target_every: int = _option(200, "optimizer steps between target-network copies", DQNS)
    epsilon_start: float = _option(1.0, "exploration rate at the first episode", DQNS)
    epsilon_end: float = _option(0.05, "exploration rate after epsilon-episodes", DQNS)
    epsilon_episodes: int = _option(100, "episodes of linear decay of epsilon", DQNS)
    ebu_beta: float = _option(0.5, "diffusion factor of the backward update", ("dqn-ebu",))
    tau: float = _option(
        0.005, "Polyak rate of the target Q networks, per optimizer step", ("sac",)
    )

    # --- Ablations of the per-step mechanism; no-ops at granularity episode. ---
    baseline: str = _option(
        "live",
        "delta_t = G_t - V(s_t) with the value net's current parameters "
        "(live) or those of the episode's start (frozen; the value net still trains per step)",
        ("reinforce-baseline",),
    )
    gradient_at: str = _option(
        "current",
        "each step's gradient at the current parameters "
        "(current) or at the episode's start (episode-start; the steps are still applied one "
        "after another, so order acts only through the optimizer's state)",
        REINFORCE,
    )

    diagnostics: bool = _option(
        False,
        "log per episode how far credit travelled: |G_0 - "
        "V(s_0)| before and after the episode's updates, the policy's KL before/after on the "
        "episode's states, policy loss and gradient norm per third of the episode",
        REINFORCE,
    )

    kernel: str = _option(
        "auto",
        "auto (fused where it applies, else jax; it says which) | jax (the reference) | fused "
        "(each episode's per-step updates in one C++ call: discrete or continuous actions, "
        "granularity step or chunk:K, 1-3 hidden layers, any optimizer, activation, baseline "
        "and gradient-at; a2c with one env per seed; compiled on first use with g++; agrees "
        "with jax to float32 rounding)",
        FUSED,
    )

    # --- Evaluation during training; never changes what is trained. ---
    eval_every: int = _option(
        0,
        "every N training episodes, evaluate each seed's policy (0: never); rows in eval.parquet",
    )
    eval_episodes: int = _option(
        10, "episodes per evaluation, with the sampled and the deterministic policy each"
    )
    init_from: str | None = _option(
        None,
        "start each seed's policy from a saved agent's (a `train --save` folder, the same "
        "seeds, network and env); the rest of the state starts fresh",
        registry.names(replay=False),  # on-policy: a replay learner's state is its memory too
    )

    @classmethod
    def help(cls, name: str) -> str:
        text = cls.__dataclass_fields__[name].metadata["help"]
        return text() if callable(text) else text  # help made from a registry when asked

    @classmethod
    def applies(cls, name: str) -> tuple[str, ...]:
        return cls.__dataclass_fields__[name].metadata["applies"]

    def ignored_options(self) -> list[str]:
        """The fields set away from their defaults that this config's algo ignores."""
        return [
            f.name
            for f in dataclasses.fields(self)
            if self.algo not in f.metadata["applies"] and getattr(self, f.name) != f.default
        ]

    def __post_init__(self):
        self.validate()

    @property
    def parsed_order(self) -> Order:
        return Order.parse(self.order)

    @property
    def parsed_granularity(self) -> Granularity:
        return Granularity.parse(self.granularity)

    @property
    def value_rate(self) -> float:
        """The value network's learning rate: value_lr, or lr where it is not set."""
        return self.lr if self.value_lr is None else self.value_lr

    def _validate_types(self) -> None:
        """Each field has its default's type: a TOML or API value like ["no"] for a boolean,
        or true for a number, is refused rather than read by truthiness."""
        for f in dataclasses.fields(self):
            v, d = getattr(self, f.name), f.default
            if isinstance(d, bool):
                ok, what = isinstance(v, bool), "true or false"
            elif isinstance(d, int) and f.name != "seed_batch":
                ok, what = isinstance(v, int) and not isinstance(v, bool), "an integer"
            elif isinstance(d, float) or f.name in ("value_lr", "max_grad_norm"):
                ok = (
                    v is None
                    and d is None
                    or (isinstance(v, int | float) and not isinstance(v, bool))
                )
                what = "a number"
            elif isinstance(d, str):
                ok, what = isinstance(v, str), "a string"
            else:
                continue
            if not ok:
                raise ConfigError(f"{f.name.replace('_', '-')} must be {what}, got {v!r}")

    def validate(self) -> None:
        self._validate_types()
        if self.algo not in ALGOS:
            raise ConfigError(f"unknown algo {self.algo!r}; allowed: {', '.join(ALGOS)}")
        Order.parse(self.order)
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(
                f"unknown optimizer {self.optimizer!r}; allowed: {', '.join(OPTIMIZERS)}"
            )
        Granularity.parse(self.granularity)
        for name in ("lr", "value_lr"):
            v = getattr(self, name)
            if v is None and name == "value_lr":
                continue
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v <= 0
            ):
                raise ConfigError(f"{name.replace('_', '-')} must be a positive number, got {v!r}")
            if not 0 < _float32(v) < math.inf:  # the optimizers compute in float32
                raise ConfigError(
                    f"{name.replace('_', '-')} {v!r} is {_float32(v)!r} in float32, the "
                    "precision training uses; give a rate between 1.4e-45 and 3.4e+38"
                )
        if not (isinstance(self.gamma, int | float) and 0.0 <= self.gamma <= 1.0):
            raise ConfigError(f"gamma must be in [0, 1], got {self.gamma!r}")
        check_float32("gamma", self.gamma)
        if (
            not isinstance(self.hidden, tuple)
            or not self.hidden
            or not all(
                isinstance(h, int) and not isinstance(h, bool) and h > 0 for h in self.hidden
            )
        ):
            raise ConfigError(f"hidden sizes must be positive integers, got {self.hidden!r}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(
                f"unknown activation {self.activation!r}; allowed: {', '.join(ACTIVATIONS)}"
            )
        for name in ("episodes", "episodes_per_call"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if self.episodes > MAX_EPISODES:
            raise ConfigError(
                f"episodes must be at most {MAX_EPISODES:,} (one run would take years), "
                f"got {self.episodes:,}"
            )
        if self.total_steps is not None and (
            not isinstance(self.total_steps, int)
            or isinstance(self.total_steps, bool)
            or not 1 <= self.total_steps <= MAX_TOTAL_STEPS
        ):
            raise ConfigError(
                f"total-steps must be an integer in [1, {MAX_TOTAL_STEPS:,}], got "
                f"{self.total_steps!r}"
            )
        if self.seed_batch is not None and (
            not isinstance(self.seed_batch, int)
            or isinstance(self.seed_batch, bool)
            or self.seed_batch < 1
        ):
            raise ConfigError(f"seed-batch must be a positive integer, got {self.seed_batch!r}")
        if not self.seeds or not all(
            isinstance(s, int) and not isinstance(s, bool) and 0 <= s <= MAX_SEED
            for s in self.seeds
        ):
            raise ConfigError(f"seeds must be integers in [0, {MAX_SEED}], got {self.seeds!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"seeds must not repeat, got {self.seeds!r}")
        if self.init_from is not None and not (isinstance(self.init_from, str) and self.init_from):
            raise ConfigError(f"init-from must be a saved agent's folder, got {self.init_from!r}")
        self._validate_algo_options()
        self._validate_num_envs()

    def _validate_num_envs(self) -> None:
        n = self.num_envs
        if not isinstance(n, int) or not 1 <= n <= MAX_NUM_ENVS:
            raise ConfigError(f"num-envs must be an integer in [1, {MAX_NUM_ENVS:,}], got {n!r}")
        w = self.env_workers
        if not isinstance(w, int) or isinstance(w, bool) or not 0 <= w <= MAX_ENV_WORKERS:
            raise ConfigError(
                f"env-workers must be an integer in [0, {MAX_ENV_WORKERS}], got {w!r}"
            )
        if w and self.env.startswith(("gymnax:", "navix:", "envpool:")):
            raise ConfigError(
                f"env-workers {w} applies to Gymnasium envs; {self.env} steps inside "
                + (
                    "envpool's own threads"
                    if self.env.startswith("envpool:")
                    else "the compiled rollout"
                )
            )
        self.check_intervals(episodes=self.episodes, eval_every=self.eval_every)

    def check_intervals(self, **every: int | None) -> None:
        """Intervals in episodes (checkpoint_every=, save_every=) fall at the end of a round
        of num_envs episodes."""
        for name, k in every.items():
            if k and k % self.num_envs:
                raise ConfigError(
                    f"{name.replace('_', '-')} {k} is not a multiple of num-envs "
                    f"{self.num_envs}: each round plays {self.num_envs} episodes"
                )

    def _validate_algo_options(self) -> None:
        def need(ok: bool, name: str, what: str):
            if not ok:
                raise ConfigError(f"{name} must be {what}, got {getattr(self, name)!r}")

        def integer(name, low, high):
            v = getattr(self, name)
            ok = isinstance(v, int) and not isinstance(v, bool) and low <= v <= high
            need(ok, name, f"an integer in [{low:,}, {high:,}]")

        def number(name, low, high):
            v = getattr(self, name)
            need(isinstance(v, int | float) and low <= v <= high, name, f"in [{low}, {high}]")
            check_float32(name, v)

        for name, (low, high) in INT_RANGES.items():
            integer(name, low, high)
        number("entropy_coef", 0.0, math.inf)
        for name in ("gae_lambda", "epsilon_start", "epsilon_end", "ebu_beta"):
            number(name, 0.0, 1.0)
        number("tau", 1e-6, 1.0)
        number("clip_eps", 1e-6, 1.0)
        if self.max_grad_norm is not None:
            number("max_grad_norm", 1e-12, math.inf)
        reinforce = self.algo in REINFORCE
        for name, allowed in (
            ("baseline", BASELINES),
            ("gradient_at", GRADIENT_AT),
            ("kernel", KERNELS),
        ):
            v = getattr(self, name)
            if v not in allowed:
                option = name.replace("_", "-")
                raise ConfigError(f"unknown {option} {v!r}; allowed: {', '.join(allowed)}")
        if self.kernel == "fused" and self.algo not in FUSED:
            raise ConfigError(f"kernel {self.kernel!r} applies to {_words(FUSED)} only")
        if self.baseline != "live" and self.algo != "reinforce-baseline":
            raise ConfigError(f"baseline {self.baseline!r} needs algo reinforce-baseline")
        if self.diagnostics and not reinforce:
            raise ConfigError(f"diagnostics apply to {_words(REINFORCE)} only")
        if self.gradient_at != "current" and not reinforce:
            raise ConfigError(
                f"gradient-at {self.gradient_at!r} applies to {_words(REINFORCE)} only"
            )
        if not reinforce and (self.normalize_returns or self.discount_policy_gradient):
            raise ConfigError(
                f"normalize-returns and discount-policy-gradient apply to {_words(REINFORCE)} "
                f"only, not to algo {self.algo!r}"
            )
        if self.algo == "dqn" and self.order != "forward":
            raise ConfigError(
                f"algo dqn samples transitions uniformly, so order {self.order!r} has no "
                "meaning; use --order forward (or algo dqn-ebu, whose order is the sweep's)"
            )
        if self.algo == "dqn" and self.granularity == "episode":
            raise ConfigError(
                "algo dqn needs a minibatch size: granularity step or chunk:K, not episode"
            )

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        d["seeds"] = list(self.seeds)
        return d

    @classmethod
    def from_mapping(cls, d, where: str | None = None) -> TrainConfig:
        """The one reader of a config written as a mapping (a spec's table, a sweep's point,
        config.json, an agent's metadata, the API): unknown fields, lists for tuples and seeds
        as text or a list; an error names `where` first."""
        prefix = f"{where}: " if where else ""
        if not isinstance(d, dict):
            raise ConfigError(f"{prefix}a config must be a table of fields, got {d!r}")
        check_fields(where or "config", d, set(cls.__dataclass_fields__))
        d = dict(d)
        try:
            if isinstance(d.get("hidden"), list):
                d["hidden"] = tuple(d["hidden"])
            if "seeds" in d and not isinstance(d["seeds"], tuple):
                d["seeds"] = parse_seeds(d["seeds"])
            return cls(**d)
        except ConfigError as e:
            raise ConfigError(f"{prefix}{e}") from None

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        """`from_mapping` without a location, for records (run.json, config.json, agents): a
        field a record predates holds the value it had then (KEY_DEFAULTS)."""
        return cls.from_mapping({**KEY_DEFAULTS, **d} if isinstance(d, dict) else d)

    def key_fields(self) -> dict:
        """The fields that name a run in a store: result_fields, without the options added
        after the first runs were stored while they hold their defaults (so adding an option
        never renames the runs already on disk)."""
        d = self.result_fields().to_dict()
        defaults = {f.name: f.default for f in dataclasses.fields(self)} | KEY_DEFAULTS
        for name in ADDED_FIELDS:
            if d[name] == defaults[name]:
                del d[name]
        return d

    def result_fields(self) -> TrainConfig:
        """The config with the fields that cannot change results set to their defaults (the
        kernel too, for the algorithms that have only the JAX path)."""
        kernel = self.kernel if self.algo in FUSED else "jax"
        return self.replace(
            seeds=(0,), episodes_per_call=50, seed_batch=None, kernel=kernel, env_workers=0
        )

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)


# Fields added after the first stored runs (the reproduction's): a store key omits each while
# it holds its default, so adding an option never renames a stored run. Frozen on purpose: a
# field joins the list when it is added, and none ever leaves it (that would rename runs).
ADDED_FIELDS = (
    "n_steps",
    "entropy_coef",
    "gae_lambda",
    "clip_eps",
    "epochs",
    "max_grad_norm",
    "buffer_episodes",
    "warmup_episodes",
    "replay_ratio",
    "target_every",
    "epsilon_start",
    "epsilon_end",
    "epsilon_episodes",
    "ebu_beta",
    "baseline",
    "gradient_at",
    "eval_every",
    "eval_episodes",
    "diagnostics",
    "tau",
    "kernel",
    "init_from",
    "total_steps",
    "num_envs",
    "env_workers",
)


BACKENDS = ("local", "ray")
MAX_SWEEP_CONFIGS = 10_000  # a larger grid is most likely a mistake: ask for max_configs


@dataclass(frozen=True)
class ExecOptions:
    """How a store's runs are executed, never what they compute: the results do not depend on
    any of these. One record from the command line (its options come from these fields) to
    the runner and its executors."""

    workers: int = _option(
        1, "seed batches trained at once in separate processes (2 uses both cores)"
    )
    seed_batch: int | None = _option(
        None, "seeds per vmapped batch (default: 2 for gymnax and navix envs on a CPU, else all)"
    )
    backend: str = _option("local", "local | ray")
    address: str | None = _option(
        None, "ray: a cluster to join ('auto': the running one); none starts a local one"
    )
    max_configs: int = _option(MAX_SWEEP_CONFIGS, "refuse a grid of more configs than this")

    @classmethod
    def help(cls, name: str) -> str:
        return cls.__dataclass_fields__[name].metadata["help"]

    def check(self) -> ExecOptions:
        """One line naming the first bad option and what is allowed."""

        def count(v) -> bool:
            return isinstance(v, int) and not isinstance(v, bool) and v >= 1

        if not count(self.workers):
            raise ConfigError(f"--workers must be at least 1, got {self.workers}")
        if self.seed_batch is not None and not count(self.seed_batch):
            raise ConfigError(f"--seed-batch must be at least 1, got {self.seed_batch}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"unknown backend {self.backend!r}; allowed: {', '.join(BACKENDS)}")
        if not count(self.max_configs):
            raise ConfigError(f"--max-configs must be at least 1, got {self.max_configs}")
        return self


# The value a field held before its default changed, which stored runs were trained with: a
# store key omits the field at this value, and a record without the field read it so.
KEY_DEFAULTS = {"kernel": "jax"}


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
