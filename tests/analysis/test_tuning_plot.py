"""The tuning figure draws any store's scores: an interval that a rounding puts an ulp past
its point (two seeds with equal scores) is drawn as a zero-length bar, not refused."""

import numpy as np

from bcrl import TrainConfig, stats
from bcrl.analysis import tuning_report
from bcrl.experiments import spec
from bcrl.experiments.tuning import ArmTuning, Tune


def test_equal_scores_whose_interval_rounds_past_the_point_plot(tmp_path):
    tied = np.array([20.583333333333332, 20.583333333333332])
    point, lo, _ = stats.iqm_ci(tied)
    assert lo > point  # the case: the bootstrap's bound an ulp above the IQM
    arm = TrainConfig(env="gymnax:CartPole-v1", episodes=12)
    tune = Tune(lrs=(1e-4, 3e-4), seeds=(100, 101))
    tuned = ArmTuning(
        arm, (1e-4, 3e-4), {1e-4: tied, 3e-4: np.array([19.0, 21.75])}, {}, (), 1e-4, tune
    )
    panel = spec.Panel("a", "(a) one arm", (spec.Run("forward", arm),), (), False, None)
    exp = spec.Experiment("t", "t", arm.env, (panel,), tune=tune)
    png = tmp_path / "tuning.png"
    tuning_report.plot_tuning(exp, {arm: tuned}, png)
    assert png.stat().st_size > 0
