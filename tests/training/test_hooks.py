"""The episode loop's hooks on their own (#45 item 7): when the next hook is due, and each
seed's env steps at the end of each episode of a block, under a step budget too (NaN past the
round that spends it)."""

import numpy as np

from bcrl.training import _Hooks


class Every:
    def __init__(self, every):
        self.every = every


def _hooks(total_steps=None, num_envs=1, seeds=(0, 1)):
    return _Hooks(seeds, (), Every(5), None, Every(3), None, "policy", total_steps, num_envs)


def test_the_next_stop_is_the_nearest_hook_or_the_block_limit():
    h = _hooks()  # checkpoints every 5 episodes, snapshots every 3
    assert h.next_stop(0, 10) == 3
    assert h.next_stop(3, 10) == 2  # 5
    assert h.next_stop(4, 10) == 1
    assert h.next_stop(5, 10) == 1  # 6
    assert h.next_stop(6, 2) == 2  # the block's limit first


def test_env_steps_count_each_block_once_and_mark_episodes_past_the_budget():
    h = _hooks(total_steps=60)
    first = {"length": np.array([[10, 20], [30, 40]])}
    steps, trained = h.env_steps(first, [first])
    assert steps.tolist() == [[10, 30], [30, 70]]
    # seed 1 spent its 60 steps in episode 1 (it started at 30 < 60, so it counts)
    assert trained.tolist() == [30, 70]
    second = {"length": np.array([[25, 25], [5, 5]])}
    steps, trained = h.env_steps(second, [first, second])
    assert steps[0].tolist() == [55, 80]  # seed 0: episode 3 starts at 55 < 60, kept
    assert np.isnan(steps[1]).all()  # seed 1 started both past its budget
    assert trained.tolist() == [80, 70]
    again, _ = h.env_steps(second, [first, second])  # asked twice: the same, not recounted
    assert np.array_equal(again, steps, equal_nan=True)


def test_the_metric_columns_are_worked_out_once_per_plan(monkeypatch):
    """The plan holds the metric columns; the loop, its hooks and the episodes backends read
    them from it (they were computed in four places)."""
    from bcrl import TrainConfig, metrics
    from bcrl.training import make_plan, train

    plan = make_plan(TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=2))
    assert plan.columns == metrics.metric_columns(plan.cfg)
    calls = []
    real = metrics.metric_columns
    monkeypatch.setattr(metrics, "metric_columns", lambda cfg: calls.append(cfg) or real(cfg))
    monkeypatch.setattr("bcrl.training.plan.metric_columns", metrics.metric_columns)
    result = train(plan)
    assert calls == [] and list(result.metrics.columns)[:2] == ["seed", "episode"]
