"""bcrl: backward curriculum reinforcement learning (Ko, RO-MAN 2023) on JAX.

>>> import bcrl
>>> cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", order="backward", episodes=300)
>>> result = bcrl.train(cfg)          # doctest: +SKIP
"""

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError

__version__ = "0.1.0"
# JAX-backed names load on first use, so `import bcrl` (and `bcrl --help`) stays fast.
_LAZY = {
    "Policy": "bcrl.agent",
    "load": "bcrl.agent",
    "TrainResult": "bcrl.training",
    "train": "bcrl.training",
    "register_env": "bcrl.envs",
    "reproduce": "bcrl.experiments.api",
    "report": "bcrl.experiments.api",
    "sweep": "bcrl.experiments.api",
}


def __getattr__(name: str):
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'bcrl' has no attribute {name!r}")


__all__ = [
    "ConfigError",
    "Policy",
    "TrainConfig",
    "TrainResult",
    "load",
    "register_env",
    "report",
    "reproduce",
    "sweep",
    "train",
]
