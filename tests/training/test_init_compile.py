"""A fresh state's programs compile at a lower XLA optimization level (`QUICK_COMPILE`) than
the default: it halves their compile time, and is only allowed because it gives the same bits.
A jaxlib that changes that fails here, before any store or checkpoint disagrees."""

import jax
import numpy as np
import pytest

from bcrl import TrainConfig, envs, training
from bcrl.algos import make_algorithm

CASES = [
    dict(env="gymnax:CartPole-v1", algo="ppo", hidden=(64, 64), activation="tanh"),
    dict(env="gymnax:CartPole-v1", algo="reinforce", hidden=(32,), activation="relu"),
    dict(env="gymnax:CartPole-v1", algo="dqn-ebu"),
    dict(env="gymnax:Pendulum-v1", algo="a2c"),
    dict(env="gymnax:Pendulum-v1", algo="sac", hidden=(256, 256)),
]


def _leaves(tree) -> list[np.ndarray]:
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


@pytest.mark.parametrize("case", CASES, ids=lambda c: f"{c['algo']}-{c['env']}")
def test_a_fresh_state_compiled_quickly_has_the_default_compiles_bits(case):
    cfg = TrainConfig(**case)
    algo = make_algorithm(cfg, envs.resolve(cfg.env))
    seeds = np.array([0, 7, 123])
    init_keys, run_keys = training._seed_keys(seeds)
    default_keys = jax.jit(training._seed_keys.__wrapped__).lower(seeds).compile()(seeds)
    assert all(map(np.array_equal, _leaves((init_keys, run_keys)), _leaves(default_keys)))
    quick = training._init_states(algo, init_keys)
    default = jax.jit(jax.vmap(algo.init)).lower(init_keys).compile()(init_keys)
    assert len(_leaves(quick)) == len(_leaves(default))
    assert all(map(np.array_equal, _leaves(quick), _leaves(default)))
