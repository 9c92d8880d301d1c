"""`--total-steps` is exact: each seed's state stops at the episode that spends its budget
(inside a compiled block too, and while the other seeds of its batch train on), so the saved
state equals that of the `--episodes` run that stops at the same episode."""

import jax
import numpy as np
import pytest

import bcrl
from bcrl.episodes import budget_left


def _equal_states(a, b, seed_a: int, seed_b: int) -> bool:
    return all(
        np.array_equal(np.asarray(x)[seed_a], np.asarray(y)[seed_b])
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


CASES = [
    dict(env="gymnax:CartPole-v1", seeds=(0,)),
    dict(env="gymnax:CartPole-v1", seeds=(0, 1)),
    dict(env="gymnax:CartPole-v1", seeds=(0, 1), kernel="jax"),
    dict(env="CartPole-v1", seeds=(0,)),
    dict(env="CartPole-v1", seeds=(0, 1)),
    dict(env="CartPole-v1", seeds=(0, 1, 2, 3)),  # the fused kernel's two lanes
    dict(env="gymnax:CartPole-v1", seeds=(0, 1), algo="a2c", num_envs=2, kernel="jax"),
    dict(env="gymnax:CartPole-v1", seeds=(0,), algo="dqn-ebu", granularity="chunk:8"),
    dict(
        env="gymnax:Pendulum-v1",
        seeds=(0,),
        algo="sac",
        granularity="chunk:50",
        replay_ratio=1,
        warmup_episodes=1,
    ),  # fmt: skip
]


@pytest.mark.parametrize("case", CASES, ids=lambda c: "-".join(map(str, c.values())))
def test_a_budget_run_stops_each_seed_where_its_episodes_run_would(case):
    cfg = bcrl.TrainConfig(hidden=(16, 16), lr=3e-3, episodes=40, total_steps=400, **case)
    budget = bcrl.train(cfg)
    m = budget.metrics
    kept = m.groupby("seed")["episode"].count().to_dict()
    assert len(set(kept.values())) > 1 or len(cfg.seeds) == 1  # seeds spend it at other episodes
    for i, seed in enumerate(cfg.seeds):
        rows = m[m.seed == seed]
        n = cfg.num_envs  # the budget ends at the end of the round that spends it
        assert rows["env_steps"].iloc[-1] >= 400 > rows["env_steps"].iloc[-n - 1]
        assert kept[seed] % n == 0
        plain = bcrl.train(cfg.replace(total_steps=None, episodes=kept[seed]))
        assert _equal_states(budget.state, plain.state, i, i), (case, seed)
        other = plain.metrics[plain.metrics.seed == seed].drop(columns="wall_time_s")
        np.testing.assert_array_equal(rows.drop(columns="wall_time_s").to_numpy(), other.to_numpy())


def test_budget_left_saturates_and_the_padding_spends_with_the_first_seed():
    left = budget_left(np.array([0, 390, 400, 10**11]), 10**12, 6)
    assert left.dtype == np.int32 and list(left[4:]) == [2**31 - 1] * 2
    assert list(budget_left(np.array([0, 390, 400, 450]), 400, 4)) == [400, 10, 0, -1]
    assert list(budget_left(np.array([390]), 400, 2)) == [10, 10]  # a lone seed and its twin


def test_progress_counts_env_steps_under_a_step_budget():
    seen = []
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=500, total_steps=300,
                           seeds=(0, 1), episodes_per_call=5)  # fmt: skip
    r = bcrl.train(cfg, progress=lambda done, total, ma: seen.append((done, total)))
    assert {t for _, t in seen} == {300}
    assert [d for d, _ in seen] == sorted(d for d, _ in seen) and seen[-1][0] == 300
    assert r.metrics.groupby("seed")["env_steps"].max().min() >= 300


def test_a_compiled_block_stops_once_every_seed_has_spent_its_budget():
    """Episodes past every seed's budget are not played: the block ends early (their rows
    are zeros), where it once played them all and threw them away."""
    from bcrl import training
    from bcrl.episodes import GymnaxEpisodes

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=100, total_steps=60,
                           seeds=(0, 1), episodes_per_call=100)  # fmt: skip
    plan = training.make_plan(cfg)
    init_keys, run_keys = training._seed_keys(np.array(cfg.seeds))
    state = jax.vmap(plan.algo.init)(init_keys)
    episodes = GymnaxEpisodes(cfg, plan.spec, plan.algo, run_keys, plan.columns)
    _, block = episodes.run(state, 0, 100, [0, 0])
    lengths = block["length"]  # (seeds, episodes)
    spent = np.argmax(np.cumsum(lengths, 1) >= 60, 1)  # the episode that spends each budget
    assert (lengths[:, : spent.min() + 1] > 0).all()
    assert (lengths[:, spent.max() + 1 :] == 0).all() and spent.max() < 99


@pytest.mark.parametrize("num_envs", [1, 2])
def test_a_seed_that_has_spent_its_budget_plays_no_steps_while_its_batch_trains_on(num_envs):
    """Its episodes would be thrown away, and a lane that played them made every round of the
    batch last as long as its episodes (a seed that had learned CartPole held the others at
    500 steps a round): it plays episodes of no steps, and its state stays as it was."""
    from bcrl import training
    from bcrl.episodes import GymnaxEpisodes

    algo = "reinforce" if num_envs == 1 else "a2c"
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", algo=algo, num_envs=num_envs, hidden=(8,),
                           episodes=100, total_steps=10_000, seeds=(0, 1))  # fmt: skip
    plan = training.make_plan(cfg)
    init_keys, run_keys = training._seed_keys(np.array(cfg.seeds))
    state = jax.vmap(plan.algo.init)(init_keys)
    before = jax.tree.map(np.array, state)
    episodes = GymnaxEpisodes(cfg, plan.spec, plan.algo, run_keys, plan.columns)
    after, block = episodes.run(state, 0, 4, [10_000, 0])  # seed 0 spent, seed 1 not
    lengths = block["length"]
    assert (lengths[0] == 0).all() and (lengths[1] > 0).all()
    assert _equal_states(after, before, 0, 0) and not _equal_states(after, before, 1, 1)
