"""One curve builder for the reports' figures and `bcrl plot`: moving averages per seed, a
seed that stopped early holding its last value."""

import numpy as np
import pandas as pd

from bcrl.metrics import moving_average, seed_curves
from bcrl.tools.plots import curves_by_episode


def test_a_seed_that_stopped_early_holds_its_last_value():
    full, short = np.arange(10.0), np.array([4.0, 6.0, 8.0, 10.0])
    c = seed_curves([full, short], window=2, length=10)
    assert c.shape == (2, 10)
    np.testing.assert_allclose(c[0], moving_average(full, 2))
    np.testing.assert_allclose(c[1, :4], [np.nan, 5.0, 7.0, 9.0])
    np.testing.assert_allclose(c[1, 4:], 9.0)  # held, not NaN: no survivor-only average


def test_a_seed_shorter_than_the_window_draws_nothing():
    c = seed_curves([np.ones(3)], window=5, length=6)
    assert np.isnan(c).all()


def test_bcrl_plot_and_the_report_figures_agree_on_a_diverged_seed():
    from types import SimpleNamespace

    from bcrl.analysis.figures import episode_curves

    rng = np.random.default_rng(0)
    lengths = {0: 400, 1: 250}  # seed 1 diverged at episode 250 of 400
    metrics = [
        pd.DataFrame({"episode": np.arange(n), "return": rng.normal(size=n)})
        for n in lengths.values()
    ]
    run = SimpleNamespace(config=SimpleNamespace(episodes=400), metrics=metrics)
    x, figure = episode_curves(run, n_points=400)
    table = pd.concat([m.assign(seed=s) for s, m in zip(lengths, metrics, strict=True)])
    plotted = curves_by_episode(table, window=100)
    np.testing.assert_allclose(plotted[:, x - 1], figure)
    assert np.isfinite(plotted[1, 99:]).all()
