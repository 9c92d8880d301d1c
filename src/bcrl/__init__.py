"""bcrl: backward curriculum reinforcement learning (Ko, RO-MAN 2023) on JAX.

>>> import bcrl
>>> cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", order="backward", episodes=300)
>>> result = bcrl.train(cfg)          # doctest: +SKIP
"""

import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError

__version__ = "0.1.0"
# JAX-backed names load on first use, so `import bcrl` (and `bcrl --help`) stays fast.
_LAZY = {
    "Policy": "bcrl.io.agent",
    "load": "bcrl.io.agent",
    "TrainResult": "bcrl.training",
    "train": "bcrl.experiments.api",  # training.train, with a progress bar when watched
    "register_env": "bcrl.envs",
    "compare": "bcrl.experiments.comparison",
    "reproduce": "bcrl.experiments.api",
    "report": "bcrl.experiments.api",
    "sweep": "bcrl.experiments.api",
}


# Modules that moved into the layers (core, io, envs, tools): the old path still imports, as
# the same module object, with a DeprecationWarning.
MOVED = {
    **{
        f"bcrl.{m}": f"bcrl.core.{m}"
        for m in ("order", "returns", "trajectory", "policies", "networks")
    },
    **{
        f"bcrl.{m}": f"bcrl.io.{m}"
        for m in ("store", "checkpoint", "agent", "provenance", "tensorboard")
    },
    "bcrl.rollout": "bcrl.envs.rollout",
    **{f"bcrl.{m}": f"bcrl.tools.{m}" for m in ("evaluate", "render", "plots")},
}


class _MovedModules(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    def find_spec(self, fullname, path=None, target=None):
        if fullname in MOVED:
            return importlib.machinery.ModuleSpec(fullname, self)
        return None

    def create_module(self, spec):
        new = MOVED[spec.name]
        warnings.warn(f"{spec.name} is now {new}", DeprecationWarning, stacklevel=2)
        return importlib.import_module(new)

    def exec_module(self, module):
        pass  # the module at its new path is already executed


if not any(isinstance(f, _MovedModules) for f in sys.meta_path):
    sys.meta_path.append(_MovedModules())


def __dir__() -> list[str]:
    """The lazily loaded API too (dir(bcrl) hid train, load, reproduce)."""
    return sorted(set(globals()) | set(_LAZY))


def __getattr__(name: str):
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bcrl' has no attribute {name!r}")


__all__ = [
    "ConfigError",
    "Policy",
    "TrainConfig",
    "TrainResult",
    "compare",
    "load",
    "register_env",
    "report",
    "reproduce",
    "sweep",
    "train",
]
