"""Typed training configuration: the single source of the CLI's options and their checks."""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass

from bcrl.errors import ConfigError
from bcrl.networks import ACTIVATIONS
from bcrl.order import Granularity, Order

ALGOS = ("reinforce", "reinforce-baseline")
OPTIMIZERS = ("adam", "sgd")


@dataclass(frozen=True)
class TrainConfig:
    """One training configuration; `seeds` train together as one batch.

    Defaults follow the paper where it speaks (2x128 MLPs, Adam, per-step updates) and our
    calibration where it does not (lr 1e-4 for per-step updates, ReLU, gamma 0.99).
    """

    env: str = "CartPole-v1"
    algo: str = "reinforce-baseline"
    order: str = "backward"
    granularity: str = "step"
    normalize_returns: bool = False
    gamma: float = 0.99
    # Multiply the step-t policy gradient by gamma^t (the textbook algorithm). Off by default, as
    # in most code and (by our reading) the paper.
    discount_policy_gradient: bool = False
    optimizer: str = "adam"  # the paper's choice is not stated; Adam is the common one
    lr: float = 1e-4
    value_lr: float | None = None  # None: same as lr
    hidden: tuple[int, ...] = (128, 128)
    activation: str = "relu"
    episodes: int = 500
    seeds: tuple[int, ...] = (0,)
    # gymnax only: episodes per compiled call (fewer host round-trips; progress updates between)
    episodes_per_call: int = 50
    # Seeds per vmapped batch (None: all). Batched seeds step in lockstep, so a batch waits for
    # its longest episode; on a 2-core CPU batches of 2 train fastest. Results do not change.
    seed_batch: int | None = None

    def __post_init__(self):
        self.validate()

    @property
    def parsed_order(self) -> Order:
        return Order.parse(self.order)

    @property
    def parsed_granularity(self) -> Granularity:
        return Granularity.parse(self.granularity)

    @property
    def critic_lr(self) -> float:
        return self.lr if self.value_lr is None else self.value_lr

    def validate(self) -> None:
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
            if not isinstance(v, int | float) or not math.isfinite(v) or v <= 0:
                raise ConfigError(f"{name.replace('_', '-')} must be a positive number, got {v!r}")
        if not (isinstance(self.gamma, int | float) and 0.0 <= self.gamma <= 1.0):
            raise ConfigError(f"gamma must be in [0, 1], got {self.gamma!r}")
        if not self.hidden or not all(isinstance(h, int) and h > 0 for h in self.hidden):
            raise ConfigError(f"hidden sizes must be positive integers, got {self.hidden!r}")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(
                f"unknown activation {self.activation!r}; allowed: {', '.join(ACTIVATIONS)}"
            )
        for name in ("episodes", "episodes_per_call"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"{name.replace('_', '-')} must be a positive integer, got {v!r}")
        if self.seed_batch is not None and (
            not isinstance(self.seed_batch, int) or self.seed_batch < 1
        ):
            raise ConfigError(f"seed-batch must be a positive integer, got {self.seed_batch!r}")
        if not self.seeds or not all(isinstance(s, int) and s >= 0 for s in self.seeds):
            raise ConfigError(f"seeds must be non-negative integers, got {self.seeds!r}")
        if len(set(self.seeds)) != len(self.seeds):
            raise ConfigError(f"seeds must not repeat, got {self.seeds!r}")

    def to_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d["hidden"] = list(self.hidden)
        d["seeds"] = list(self.seeds)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> TrainConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(
                f"unknown config field {unknown[0]!r}; allowed: {', '.join(sorted(known))}"
            )
        d = dict(d)
        for key in ("hidden", "seeds"):
            if key in d and isinstance(d[key], list):
                d[key] = tuple(d[key])
        return cls(**d)

    def result_fields(self) -> TrainConfig:
        """The config with the fields that cannot change results set to their defaults."""
        return self.replace(seeds=(0,), episodes_per_call=50, seed_batch=None)

    def replace(self, **changes) -> TrainConfig:
        return dataclasses.replace(self, **changes)


def parse_seeds(text: str) -> tuple[int, ...]:
    """'0-9' -> 0..9; '3' -> (3,); '0,4,7' -> (0, 4, 7); parts combine: '0-2,7'."""
    seeds: list[int] = []
    for part in str(text).split(","):
        part = part.strip()
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if not m:
            raise ConfigError(f"bad seeds {text!r}; write e.g. 0-9, 3 or 0,4,7")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if hi < lo:
            raise ConfigError(f"bad seed range {part!r} in {text!r}: end before start")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise ConfigError(f"seeds {text!r} repeat a seed")
    return tuple(seeds)


def parse_hidden(text: str) -> tuple[int, ...]:
    """'128,128' -> (128, 128)."""
    try:
        sizes = tuple(int(x) for x in str(text).split(","))
    except ValueError:
        raise ConfigError(
            f"hidden sizes must be positive integers like 128,128, got {text!r}"
        ) from None
    if not sizes or any(s <= 0 for s in sizes):
        raise ConfigError(f"hidden sizes must be positive integers like 128,128, got {text!r}")
    return sizes
