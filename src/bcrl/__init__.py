"""bcrl: backward curriculum reinforcement learning (Ko, RO-MAN 2023) on JAX.

>>> import bcrl
>>> cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", order="backward", episodes=300)
>>> result = bcrl.train(cfg)          # doctest: +SKIP
"""

from bcrl.agent import Policy, load
from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.train import TrainResult, train

__version__ = "0.1.0"
__all__ = ["ConfigError", "Policy", "TrainConfig", "TrainResult", "load", "train"]
