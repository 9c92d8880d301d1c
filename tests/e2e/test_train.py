"""Whole training runs: outputs, determinism, batch independence, learning, divergence."""

import numpy as np
import pandas as pd
import pytest

import bcrl
from bcrl.metrics import moving_average, solved_episode

GYMNAX = "gymnax:CartPole-v1"


def run(**kw):
    return bcrl.train(
        bcrl.TrainConfig(
            **{"env": GYMNAX, "episodes": 20, "seeds": (0, 1), "episodes_per_call": 10, **kw}
        )
    )


def seed_rows(result, seed):
    m = result.metrics
    return m[m.seed == seed].drop(columns=["wall_time_s"]).reset_index(drop=True)


def test_metrics_have_one_row_per_seed_and_episode():
    r = run()
    m = r.metrics
    assert {
        "seed",
        "episode",
        "return",
        "length",
        "env_steps",
        "wall_time_s",
        "policy_loss",
        "value_loss",
        "updates",
    } <= set(m.columns)
    assert len(m) == 40 and sorted(m.seed.unique()) == [0, 1]
    for _, g in m.groupby("seed"):
        assert g.episode.tolist() == list(range(20))
        assert g.env_steps.tolist() == np.cumsum(g.length).tolist()
    # CartPole pays 1 per step; per-step granularity makes one update per step
    assert (m["return"] == m["length"]).all() and (m["updates"] == m["length"]).all()
    assert r.status == {0: "done", 1: "done"}


@pytest.mark.parametrize("env", [GYMNAX, "CartPole-v1"])
def test_same_config_twice_gives_identical_metrics(env):
    a, b = run(env=env, episodes=8), run(env=env, episodes=8)
    pd.testing.assert_frame_equal(
        a.metrics.drop(columns="wall_time_s"), b.metrics.drop(columns="wall_time_s")
    )


@pytest.mark.slow
@pytest.mark.parametrize("env", [GYMNAX, "CartPole-v1"])
def test_a_seed_alone_equals_the_same_seed_in_a_batch(env):
    batch = run(env=env, seeds=(0, 1, 2), episodes=12)
    alone = run(env=env, seeds=(1,), episodes=12)
    pd.testing.assert_frame_equal(seed_rows(batch, 1), seed_rows(alone, 1))


def test_episodes_per_call_does_not_change_results():
    a, b = run(episodes=12, episodes_per_call=12), run(episodes=12, episodes_per_call=5)
    pd.testing.assert_frame_equal(
        a.metrics.drop(columns="wall_time_s"), b.metrics.drop(columns="wall_time_s")
    )


def test_orders_differ_in_whole_runs_at_step_granularity():
    a, b = run(order="forward", seeds=(0,)), run(order="backward", seeds=(0,))
    assert not np.allclose(a.metrics.policy_loss, b.metrics.policy_loss)


def test_backward_reinforce_baseline_learns_cartpole():
    r = bcrl.train(
        bcrl.TrainConfig(
            env=GYMNAX,
            algo="reinforce-baseline",
            order="backward",
            lr=1e-4,
            episodes=200,
            seeds=(0,),
            episodes_per_call=50,
            # one seed's trajectory: on the fused kernel's own numerics seed 0 goes elsewhere
            # (to 11 here, while seeds 1 and 2 end higher than on the JAX path)
            kernel="jax",
        )
    )
    ret = r.metrics["return"].to_numpy()
    first, last = ret[:20].mean(), ret[-20:].mean()
    assert last > 3 * first, (first, last)  # e.g. 25 -> 98 on seed 0


def test_a_diverging_learning_rate_ends_the_seed_as_diverged_with_its_curve_so_far():
    r = run(optimizer="sgd", lr=1e9, episodes=10, seeds=(0,))
    assert r.status[0] == "diverged"
    m = r.metrics
    assert 1 <= len(m) < 10 and np.isfinite(m["return"]).all()


def test_solved_needs_a_full_window_of_100_episodes():
    assert solved_episode([500] * 99, 475) is None
    assert solved_episode([500] * 100, 475) == 100
    assert solved_episode([0] * 50 + [500] * 200, 475) == 145  # 95 of 100 at 500 -> 475
    assert solved_episode([500] * 300, None) is None
    ma = moving_average(np.arange(1, 103))
    assert np.isnan(ma[98]) and ma[99] == 50.5 and ma[101] == 52.5


def test_results_save_writes_parquet_and_config(tmp_path):
    r = run(episodes=5)
    r.save(tmp_path / "out")
    m = pd.read_parquet(tmp_path / "out" / "metrics.parquet")
    pd.testing.assert_frame_equal(m, r.metrics)
    import json

    cfg = json.loads((tmp_path / "out" / "config.json").read_text())
    assert cfg["config"]["order"] == "backward" and cfg["env"]["solve_threshold"] == 475.0
    assert cfg["versions"]["jax"] and cfg["status"] == {"0": "done", "1": "done"}
    assert not list((tmp_path / "out").glob(".*tmp"))  # no temp files left behind


@pytest.mark.parametrize("seed_batch", [1, 2])
def test_seed_batches_do_not_change_results(seed_batch):
    whole = run(seeds=(0, 1, 2), episodes=10)
    split = run(seeds=(0, 1, 2), episodes=10, seed_batch=seed_batch)
    pd.testing.assert_frame_equal(
        whole.metrics.drop(columns="wall_time_s"), split.metrics.drop(columns="wall_time_s")
    )
    assert split.status == whole.status


def test_the_default_seed_batch_is_two_for_compiled_rollouts_on_a_cpu():
    """Lockstep batches wait for their longest episode; on a CPU a batch buys little per
    update, so compiled rollouts default to batches of 2 (an explicit --seed-batch wins, host
    rollouts keep every seed in one batch)."""
    from bcrl import envs
    from bcrl.config import TrainConfig
    from bcrl.training import seeds_per_batch

    ten = tuple(range(10))
    gymnax = envs.resolve("gymnax:CartPole-v1")
    assert seeds_per_batch(TrainConfig(seeds=ten), gymnax) == 2
    assert seeds_per_batch(TrainConfig(seeds=(4,)), gymnax) == 1
    assert seeds_per_batch(TrainConfig(seeds=ten, seed_batch=5), gymnax) == 5
    host = envs.resolve("CartPole-v1")
    assert seeds_per_batch(TrainConfig(env="CartPole-v1", seeds=ten), host) == 10
