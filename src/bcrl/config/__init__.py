"""Typed training configuration: the single source of the CLI's options.

`TrainConfig` is what a run is: each field's default, help and the algorithms it applies to
sit together (the CLI, specs, sweeps, stored runs and agents all read them from here), beside
the store key's frozen field list (`ADDED_FIELDS`, `KEY_DEFAULTS`) that must not drift from
the fields. What a field may hold and the checks are `bcrl.config.rules`; how runs are
executed, `bcrl.config.execution` (`ExecOptions`)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from bcrl import registry
from bcrl.config import rules
from bcrl.config.execution import BACKENDS, MAX_SWEEP_CONFIGS, ExecOptions
from bcrl.config.rules import (
    ACTIVATIONS,
    ALGOS,
    BASELINES,
    DQNS,
    EVAL_MODES,
    FUSED,
    GRADIENT_AT,
    INT_RANGES,
    KERNELS,
    MAX_ENV_WORKERS,
    MAX_EPISODES,
    MAX_EVAL_EPISODES,
    MAX_NUM_ENVS,
    MAX_SEED,
    MAX_SEEDS,
    MAX_TOTAL_STEPS,
    OPTIMIZERS,
    REINFORCE,
    REPLAY,
    VALUE_BASED,
    WITH_CRITIC,
    WITH_VALUE_NET,
    check_fields,
    check_float32,
    parse_hidden,
    parse_seeds,
    seeds_text,
)
from bcrl.config.rules import option as _option
from bcrl.core.order import Granularity, Order
from bcrl.core.order import syntax as order_syntax
from bcrl.errors import ConfigError

__all__ = [
    "ACTIVATIONS",
    "ADDED_FIELDS",
    "ALGOS",
    "BACKENDS",
    "BASELINES",
    "DQNS",
    "EVAL_MODES",
    "FUSED",
    "GRADIENT_AT",
    "INT_RANGES",
    "KERNELS",
    "KEY_DEFAULTS",
    "MAX_ENV_WORKERS",
    "MAX_EPISODES",
    "MAX_EVAL_EPISODES",
    "MAX_NUM_ENVS",
    "MAX_SEED",
    "MAX_SEEDS",
    "MAX_SWEEP_CONFIGS",
    "MAX_TOTAL_STEPS",
    "OPTIMIZERS",
    "REINFORCE",
    "REPLAY",
    "VALUE_BASED",
    "WITH_CRITIC",
    "WITH_VALUE_NET",
    "ExecOptions",
    "TrainConfig",
    "check_fields",
    "check_float32",
    "fused_gap",
    "on_fused_kernel",
    "parse_hidden",
    "parse_seeds",
    "seeds_text",
]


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

    def validate(self) -> None:
        rules.check_train_config(self)

    def check_intervals(self, **every: int | None) -> None:
        """Intervals in episodes (checkpoint_every=, save_every=) fall at the end of a round
        of num_envs episodes."""
        rules.check_intervals(self, **every)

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


# The value a field held before its default changed, which stored runs were trained with: a
# store key omits the field at this value, and a record without the field read it so.
KEY_DEFAULTS = {"kernel": "jax"}
