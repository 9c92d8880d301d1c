"""Algorithms: pure update functions of (state, trajectory, episode, key) that train on the
episode's steps in the order and granularity given by `bcrl.core.order`."""

from __future__ import annotations

import importlib

from bcrl.algos.common import Algorithm, TrainState, UpdateInfo
from bcrl.registry import ALGORITHMS


def algorithm_class(algo: str) -> type[Algorithm]:
    """The class that implements `--algo` NAME (`bcrl.registry` says which)."""
    module, _, name = ALGORITHMS[algo].cls.partition(":")
    return getattr(importlib.import_module(module), name)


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
