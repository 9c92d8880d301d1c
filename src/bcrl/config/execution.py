"""How a store's runs are executed (`ExecOptions`): workers, seed batches, the backend. None of
these changes a result; the command line's options for them come from these fields."""

from __future__ import annotations

from dataclasses import dataclass

from bcrl.config.rules import option as _option
from bcrl.errors import ConfigError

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
            raise ConfigError(f"`workers` must be at least 1, got {self.workers}")
        if self.seed_batch is not None and not count(self.seed_batch):
            raise ConfigError(f"`seed_batch` must be at least 1, got {self.seed_batch}")
        if self.backend not in BACKENDS:
            raise ConfigError(f"unknown backend {self.backend!r}; allowed: {', '.join(BACKENDS)}")
        if not count(self.max_configs):
            raise ConfigError(f"`max_configs` must be at least 1, got {self.max_configs}")
        return self
