"""examples/backward_reinforce.py, the one-file reading reference, computes what bcrl.train
computes for the same config and seed: the same episodes, and parameters equal to rounding."""

import importlib.util
from pathlib import Path

import jax
import numpy as np

import bcrl

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "backward_reinforce.py"


def _example():
    spec = importlib.util.spec_from_file_location("backward_reinforce", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_example_trains_as_bcrl_train_does():
    ex = _example()
    episodes, seed = 25, 3
    params, returns, lengths = ex.make_train()(seed, episodes)
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=episodes, seeds=(seed,), kernel="jax")
    # the library's defaults are the example's constants
    assert (cfg.algo, cfg.order, cfg.granularity) == ("reinforce-baseline", "backward", "step")
    assert (cfg.lr, cfg.gamma, tuple(cfg.hidden), cfg.optimizer) == (
        ex.LR,
        ex.GAMMA,
        ex.HIDDEN,
        "adam",
    )
    result = bcrl.train(cfg)
    m = result.metrics.sort_values("episode")
    assert lengths == m["length"].tolist()  # the same episodes, action for action
    np.testing.assert_array_equal(returns, m["return"].to_numpy())
    ours = jax.tree.map(lambda x: np.asarray(x)[0], result.state.params)
    for a, b in zip(jax.tree.leaves(ours), jax.tree.leaves(params), strict=True):
        np.testing.assert_allclose(np.asarray(b), a, rtol=0, atol=1e-5)
    init, _, _ = ex.make_train()(seed, 0)  # it trained: Adam steps of about LR each
    moved = max(
        float(np.abs(np.asarray(b) - np.asarray(c)).max())
        for b, c in zip(jax.tree.leaves(params), jax.tree.leaves(init), strict=True)
    )
    assert moved > 10 * ex.LR


def test_the_example_prints_the_true_mean_of_a_budget_that_is_not_a_multiple_of_its_block():
    mod = _example()
    returns = [float(i) for i in range(30)]  # 30 episodes: one partial block
    assert mod.block_means(returns) == ["episodes 0-29: mean return 14.5"]
    assert mod.block_means([1.0] * 50 + [3.0] * 10) == [
        "episodes 0-49: mean return 1.0",
        "episodes 50-59: mean return 3.0",
    ]
