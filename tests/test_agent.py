"""Saved agents: save -> load, evaluate, plot."""

import jax
import numpy as np
import pytest
from scipy.stats import mannwhitneyu

import bcrl
from bcrl.algos.reinforce import make_algorithm
from bcrl.cli import main


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("agent")
    args = "train --env CartPole-v1 --granularity episode --lr 3e-3 --episodes 150 --seeds 0,1"
    code = main(
        [*args.split(), "--out", str(root / "run"), "--save", str(root / "agent"), "--no-progress"]
    )
    assert code == 0
    return root


def test_save_then_load_gives_identical_actions(trained):
    cfg = bcrl.TrainConfig(
        env="CartPole-v1", granularity="episode", lr=3e-3, episodes=150, seeds=(0, 1)
    )
    result = bcrl.train(cfg)  # the same run again: deterministic, so the same final params
    obs = np.random.default_rng(0).normal(size=(20, 4)).astype(np.float32)
    algo = make_algorithm(cfg, result.spec)
    logits = jax.vmap(algo.logits, in_axes=(None, 0))
    for i, seed in enumerate((0, 1)):
        policy = bcrl.load(trained / "agent", seed=seed)
        params = jax.tree.map(lambda x, i=i: x[i], result.state.params["policy"])
        want = np.asarray(logits(params, obs))
        got = np.stack([policy.logits(o) for o in obs])
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        assert [policy.act(o, deterministic=True) for o in obs] == list(want.argmax(1))


def test_load_errors(trained, tmp_path):
    with pytest.raises(bcrl.ConfigError, match="not a saved agent"):
        bcrl.load(tmp_path)
    with pytest.raises(bcrl.ConfigError, match="seed 7 was not saved"):
        bcrl.load(trained / "agent", seed=7)


def test_evaluate_matches_the_end_of_training_in_distribution(trained, capsys):
    import pandas as pd

    from bcrl.evaluate import evaluate

    m = pd.read_parquet(trained / "run" / "metrics.parquet")
    last = m[m.seed == 0]["return"].to_numpy()[-40:]
    ev = evaluate(bcrl.load(trained / "agent"), "CartPole-v1", episodes=40, seed=123)
    assert mannwhitneyu(ev.returns, last).pvalue > 0.001, (ev.returns.mean(), last.mean())
    assert main(["evaluate", str(trained / "agent"), "--episodes", "5"]) == 0
    out = capsys.readouterr().out
    assert "mean" in out and "at or above 475" in out


def test_plot_writes_a_png(trained, tmp_path):
    png = tmp_path / "c.png"
    assert main(["plot", str(trained / "run"), "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["plot", str(tmp_path), "--out", str(png)]) == 2
