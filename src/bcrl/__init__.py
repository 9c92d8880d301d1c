"""bcrl: backward curriculum reinforcement learning (Ko, RO-MAN 2023) on JAX.

>>> import bcrl
>>> cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", order="backward", episodes=300)
>>> result = bcrl.train(cfg)          # doctest: +SKIP
"""

import importlib
from typing import TYPE_CHECKING

from bcrl.config import ExecOptions, TrainConfig
from bcrl.errors import ConfigError

if TYPE_CHECKING:  # what a user's type checker sees; at run time these load on first use
    from bcrl.api import (
        compare,
        evaluate_agent,
        export,
        export_agent,
        plot,
        render_agent,
        report,
        reproduce,
        search,
        sweep,
        train,
        train_to,
    )
    from bcrl.envs import register_env
    from bcrl.io.agent import Policy, load
    from bcrl.training import TrainPlan, TrainResult

from bcrl._version import __version__ as __version__

# JAX-backed names load on first use, so `import bcrl` (and `bcrl --help`) stays fast.
_LAZY = {
    "Policy": "bcrl.io.agent",
    "load": "bcrl.io.agent",
    "TrainResult": "bcrl.training",
    "train": "bcrl.api",  # training.train, with a progress bar when watched
    "register_env": "bcrl.envs",
    "train_to": "bcrl.api",  # what `bcrl train --out` does
    "compare": "bcrl.api",
    "plot": "bcrl.api",
    "export": "bcrl.api",
    "reproduce": "bcrl.api",
    "report": "bcrl.api",
    "sweep": "bcrl.api",
    "search": "bcrl.api",
    "evaluate_agent": "bcrl.api",
    "render_agent": "bcrl.api",
    "export_agent": "bcrl.api",
    "TrainPlan": "bcrl.training",
}


def __dir__() -> list[str]:
    """The lazily loaded API too (dir(bcrl) hid train, load, reproduce)."""
    return sorted(set(globals()) | set(_LAZY))


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bcrl' has no attribute {name!r}")


__all__ = [
    "ConfigError",
    "ExecOptions",
    "Policy",
    "TrainConfig",
    "TrainPlan",
    "TrainResult",
    "compare",
    "evaluate_agent",
    "export",
    "export_agent",
    "load",
    "plot",
    "register_env",
    "render_agent",
    "report",
    "reproduce",
    "search",
    "sweep",
    "train",
    "train_to",
]
