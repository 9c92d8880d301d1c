"""The effect-by-rate section: backward - other at every common rate, both scores, what each
arm learned, and a headline that counts only the rates where both learned."""

import numpy as np
import pandas as pd

from bcrl.analysis import effect_by_rate as ebr
from bcrl.analysis.data import PanelRun
from bcrl.config import TrainConfig


def _run(order, lr, start, end, seeds=10, n=300, algo="reinforce-baseline"):
    """Returns moving linearly from `start` to `end` over n episodes (down: a collapse, which
    did not learn), a little noise per seed."""
    rng = np.random.default_rng(int(lr * 1e6) + len(order))
    ms = [
        pd.DataFrame({"return": np.linspace(start, end, n) + rng.normal(0, 1, n)})
        for _ in range(seeds)
    ]
    cfg = TrainConfig(order=order, lr=lr, algo=algo, episodes=n)
    return PanelRun(f"{order} {lr:g}", cfg, ms, None)


def test_the_curve_pairs_orders_at_common_rates_and_the_headline_counts_where_both_learned():
    grid = {
        "backward": {1e-4: _run("backward", 1e-4, 20, 200), 1e-3: _run("backward", 1e-3, 20, 300),
                     1e-2: _run("backward", 1e-2, 20, 10)},
        "forward": {1e-4: _run("forward", 1e-4, 20, 100), 1e-3: _run("forward", 1e-3, 20, 10),
                    1e-2: _run("forward", 1e-2, 20, 10), 1e-1: _run("forward", 1e-1, 20, 10)},
    }  # fmt: skip
    (c,) = ebr.curves(grid, "panel", "evaluation seeds 0-9")
    assert [p.lr for p in c.points] == [1e-4, 1e-3, 1e-2]  # 1e-1: forward only
    learned = [p.learned for p in c.points]
    assert learned == [(True, True), (True, False), (False, False)]
    assert c.points[0].mean[1] > 0 and c.points[0].final[1] > 0  # 200 vs 100 at the end
    text = ebr.headline(c)
    assert "where both learned, clearly ahead at 1 of 1 rates (0.0001)" in text
    assert "Final-100 return, where both learned: clearly ahead at 1 of 1 (0.0001)" in text
    assert "disagree" not in text
    assert "at 0.001 only backward learned: backward clearly ahead" in text
    assert "at 0.01 neither learned" in text
    lines = "\n".join(ebr.lines([c], None))
    assert "| 0.001 | 10 |" in lines and "backward only |" in lines


def test_a_behind_rate_is_named_and_no_pair_no_curve():
    grid = {
        "backward": {1e-4: _run("backward", 1e-4, 20, 100), 1e-3: _run("backward", 1e-3, 20, 200)},
        "forward": {1e-4: _run("forward", 1e-4, 20, 200), 1e-3: _run("forward", 1e-3, 20, 200)},
    }
    (c,) = ebr.curves(grid, "p", "s")
    assert "clearly behind at 1 (0.0001)" in ebr.headline(c)
    assert ebr.curves({"backward": grid["backward"]}, "p", "s") == []
    assert ebr.curves({**grid, "forward": {1e-4: grid["forward"][1e-4]}}, "p", "s") == []


def test_only_panels_of_one_arm_at_orders_x_rates_are_grids():
    runs = {r.label: r for r in (_run(o, lr, 0, 1) for o in ("forward", "backward")
                                 for lr in (1e-4, 1e-3))}  # fmt: skip
    grid = ebr.panel_grid(runs)
    assert set(grid) == {"forward", "backward"} and set(grid["forward"]) == {1e-4, 1e-3}
    mixed = {**runs, "other algo": _run("forward", 1e-4, 0, 1, algo="reinforce")}
    assert ebr.panel_grid(mixed) is None  # two arms: not one arm's grid
    one_rate = {k: v for k, v in runs.items() if v.config.lr == 1e-4}
    assert ebr.panel_grid(one_rate) is None
    # a tuned panel: each order at its own rate is not a grid (its pairs are compared as usual)
    tuned = {"forward": _run("forward", 3e-5, 0, 1), "backward": _run("backward", 1e-4, 0, 1)}
    assert ebr.panel_grid(tuned) is None


def test_the_figure_is_written(tmp_path):
    grid = {o: {lr: _run(o, lr, 0, 50) for lr in (1e-4, 1e-3)} for o in ("backward", "random")}
    cs = ebr.curves(grid, "p", "s")
    ebr.plot(cs, tmp_path / "e.png")
    assert (tmp_path / "e.png").stat().st_size > 1000


def test_a_rate_with_fewer_than_five_seeds_is_left_out_of_the_headline():
    grid = {
        "backward": {
            1e-4: _run("backward", 1e-4, 20, 200),
            1e-3: _run("backward", 1e-3, 20, 300, seeds=2),
        },
        "forward": {1e-4: _run("forward", 1e-4, 20, 100), 1e-3: _run("forward", 1e-3, 20, 100)},
    }
    (c,) = ebr.curves(grid, "p", "s")
    text = ebr.headline(c)
    assert "clearly ahead at 1 of 1 rates (0.0001)" in text
    assert "left out for fewer than 5 seeds: 0.001 (2)" in text


def test_the_headline_says_where_the_two_scores_disagree():
    """Backward flat at 0, then at 150 for its last 100 episodes: the same area under the curve
    as forward's rise from 0 to 100, a higher end."""
    rng = np.random.default_rng(11)
    late = {"backward": {}, "forward": {}}
    for lr in (1e-4, 1e-3):
        b = _run("backward", lr, 0, 100)
        late_rise = np.r_[np.zeros(200), np.full(100, 150.0)]
        b.metrics = [pd.DataFrame({"return": late_rise + rng.normal(0, 5, 300)}) for _ in range(10)]
        late["backward"][lr] = b
        late["forward"][lr] = _run("forward", lr, 0, 100)
    (c,) = ebr.curves(late, "p", "s")
    text = ebr.headline(c)
    assert "mean return: where both learned, clearly ahead at 0 of 2" in text
    assert "Final-100 return, where both learned: clearly ahead at 2 of 2" in text
    assert "(the two scores disagree)" in text


def test_uniform_dqn_beside_dqn_ebu_is_a_line_of_the_grid_not_another_arm():
    """A grid panel of DQN-EBU's orders and uniform DQN at every rate (study-dqn-grid) is one
    arm's grid with a 'dqn' line: it was two arms, so no curve, and its 75 cross-rate pairs
    went into the report's family."""
    runs = {}
    for lr in (1e-4, 1e-3):
        for order in ("forward", "backward", "random"):
            runs[f"{order} {lr:g}"] = _run(order, lr, 20, 150, algo="dqn-ebu")
        runs[f"uniform {lr:g}"] = _run("forward", lr, 20, 80, algo="dqn")
    grid = ebr.panel_grid(runs)
    assert grid is not None and set(grid) == {"forward", "backward", "random", "dqn"}
    curves = ebr.curves(grid, "panel", "evaluation seeds 0-9")
    assert [c.other for c in curves] == ["forward", "random", "dqn"]
    assert all(p.mean[1] > 0 for p in curves[-1].points)  # backward clearly above uniform
