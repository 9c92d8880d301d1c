"""Algorithms: pure update functions of (state, trajectory, episode, key) that train on the
episode's steps in the order and granularity given by `bcrl.core.order`."""

from __future__ import annotations

from bcrl.algos.common import Algorithm, TrainState, UpdateInfo


def algorithm_class(algo: str) -> type[Algorithm]:
    """The class that implements `--algo` NAME."""
    from bcrl.algos.a2c import A2C
    from bcrl.algos.dqn import DQN
    from bcrl.algos.ppo import PPO
    from bcrl.algos.reinforce import Reinforce
    from bcrl.algos.sac import SAC

    by_name: dict[str, type[Algorithm]] = {
        "reinforce": Reinforce,
        "reinforce-baseline": Reinforce,
        "a2c": A2C,
        "ppo": PPO,
        "dqn": DQN,
        "dqn-ebu": DQN,
        "sac": SAC,
    }
    return by_name[algo]


def make_algorithm(cfg, spec) -> Algorithm:
    return algorithm_class(cfg.algo)(cfg, spec)


def acting_network(cfg) -> str:
    """Which entry of a state's params acts (and is saved as the agent): the class's
    `acting`, the Q network of the value-based algorithms, the policy network of the others."""
    return algorithm_class(cfg.algo).acting


__all__ = [
    "Algorithm",
    "TrainState",
    "UpdateInfo",
    "acting_network",
    "algorithm_class",
    "make_algorithm",
]
