"""The report's env-steps panel (#47 item 9): one seed of short episodes does not cut its
arm's curve short (the compare figure's dotted reference stopped at ~125k steps while the
other arms ran to 250-300k)."""

import numpy as np
import pandas as pd

from bcrl.analysis.data import PanelRun
from bcrl.analysis.figures import step_curves
from bcrl.config import TrainConfig


def _seed(length: int, episodes: int = 200, ret: float = 1.0) -> pd.DataFrame:
    lengths = np.full(episodes, length)
    return pd.DataFrame({"return": np.full(episodes, ret), "length": lengths,
                         "env_steps": np.cumsum(lengths)})  # fmt: skip


def test_the_grid_runs_to_the_median_total_and_a_short_seed_holds_its_last_value():
    metrics = [_seed(10, ret=5.0), _seed(100), _seed(120), _seed(140), _seed(160)]
    cfg = TrainConfig(episodes=200)
    run = PanelRun("arm", cfg, metrics, None)
    x, curves = step_curves(run)
    assert x[-1] == np.median([2000, 20000, 24000, 28000, 32000])  # not the short seed's 2000
    assert np.isfinite(curves).all()
    np.testing.assert_allclose(curves[0, x > 2000], 5.0)  # the short seed: its last value
