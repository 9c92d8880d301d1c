"""num_envs: N envs per seed, each playing a whole episode with the same policy (a round).

A2C and PPO train on the round's N episodes at once, stepped through side by side (backward:
aligned at their ends); the other algorithms train on each episode in the order they finished.
One env per seed is what it always was (tests/e2e/test_pinned.py pins it)."""

import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import bcrl
from bcrl.algos import make_algorithm
from bcrl.config import TrainConfig
from bcrl.core import order as curriculum
from bcrl.core.trajectory import Trajectory
from bcrl.errors import ConfigError
from bcrl.io.checkpoint import Checkpointer
from conftest import make_traj, random_episode, tiny_spec, tree_max_diff

KEY = jax.random.PRNGKey(3)


def side_by_side(*trajs: Trajectory) -> Trajectory:
    return Trajectory(*(jnp.stack(x) for x in zip(*trajs, strict=True)))


def episode(T, seed, max_len=6):
    return make_traj(*random_episode(T, seed=seed), max_len, terminated=T < max_len)


def chunks(order, lengths, granularity="step", max_len=6):
    sched = curriculum.schedule(
        curriculum.Order.parse(order),
        curriculum.Granularity.parse(granularity),
        jnp.asarray(lengths, jnp.int32),
        max_len,
        jnp.int32(0),
        KEY,
    )
    n = int(sched.n_chunks)
    idx, valid = np.asarray(sched.indices)[:n], np.asarray(sched.valid)[:n]
    return [[int(i) for i in row[ok]] for row, ok in zip(idx, valid, strict=True)]


def test_backward_aligns_the_episodes_at_their_ends_and_forward_at_their_starts():
    # episode 0 has 5 steps (positions 0-4), episode 1 has 3 (positions 6-8)
    assert chunks("backward", [5, 3]) == [[4, 8], [3, 7], [2, 6], [1], [0]]
    assert chunks("forward", [5, 3]) == [[0, 6], [1, 7], [2, 8], [3], [4]]
    assert chunks("backward", [5, 3], "chunk:2") == [[4, 3, 8, 7], [2, 1, 6], [0]]
    assert chunks("forward", [5, 3], "episode") == [[0, 1, 2, 3, 4, 6, 7, 8]]


def test_random_order_permutes_each_episode_on_its_own():
    rows = chunks("random", [5, 3, 4])
    assert len(rows) == 5
    every = sorted(i for r in rows for i in r)
    assert every == [0, 1, 2, 3, 4, 6, 7, 8, 12, 13, 14, 15]
    for row in rows:  # one step of each episode still playing, per optimizer step
        assert len({i // 6 for i in row}) == len(row)
    assert [len(r) for r in rows] == [3, 3, 3, 2, 1]
    assert rows[0] != [0, 6, 12] and rows[0] != [4, 8, 15]  # neither forward nor backward


@pytest.mark.parametrize("name", ["a2c", "ppo"])
@pytest.mark.parametrize("order", ["forward", "backward"])
def test_two_identical_envs_are_one_env_at_twice_the_rate_under_sgd(name, order):
    """Summed over two copies of an episode, each optimizer step's gradient doubles."""
    kw = dict(algo=name, hidden=(3,), optimizer="sgd", order=order, granularity="chunk:2")
    one = make_algorithm(TrainConfig(lr=2e-2, **kw), tiny_spec(6))
    two = make_algorithm(TrainConfig(lr=1e-2, num_envs=2, episodes=500, **kw), tiny_spec(6))
    state = one.init(KEY)
    traj = episode(5, seed=1)
    want, _ = one.update(state, traj, jnp.int32(0), KEY)
    got, info = two.update(state, side_by_side(traj, traj), jnp.int32(0), KEY)
    assert int(info.updates) == (3 if name == "a2c" else 3 * 4)  # chunks x epochs
    assert tree_max_diff(want.params, got.params) < 1e-6
    assert tree_max_diff(want.params, state.params) > 1e-4


@pytest.mark.parametrize("name", ["a2c", "ppo"])
def test_one_update_per_round_reported_on_its_last_row(name):
    algo = make_algorithm(TrainConfig(algo=name, hidden=(3,), num_envs=3, episodes=9), tiny_spec(6))
    state = algo.init(KEY)
    trajs = side_by_side(episode(5, 1), episode(3, 2), episode(6, 3))
    keys = jax.random.split(KEY, 3)
    new, rows = algo.update_round(state, trajs, jnp.arange(3), keys)
    want, info = algo.update(state, trajs, jnp.int32(0), keys[0])
    assert tree_max_diff(want.params, new.params) == 0.0
    ret, length, policy_loss, _, updates, *_ = map(np.asarray, rows)
    np.testing.assert_array_equal(length, [5, 3, 6])
    np.testing.assert_allclose(ret, np.asarray(trajs.rewards).sum(1))
    np.testing.assert_array_equal(updates, [0, 0, int(info.updates)])
    assert np.isnan(policy_loss[:2]).all() and np.isfinite(policy_loss[2])


@pytest.mark.parametrize("name", ["reinforce-baseline", "dqn-ebu"])
def test_other_algorithms_train_each_episode_in_the_order_they_finished(name):
    kw = dict(granularity="chunk:2") if name == "dqn-ebu" else {}
    one = make_algorithm(TrainConfig(algo=name, hidden=(3,), kernel="jax", **kw), tiny_spec(6))
    three = make_algorithm(
        TrainConfig(algo=name, hidden=(3,), kernel="jax", num_envs=3, episodes=9, **kw),
        tiny_spec(6),
    )
    state = one.init(KEY)
    eps = [episode(5, 1), episode(3, 2), episode(5, 3)]
    keys = jax.random.split(KEY, 3)
    new, rows = three.update_round(state, side_by_side(*eps), 10 + jnp.arange(3), keys)
    want = state
    for j, e in enumerate([1, 0, 2]):  # shortest first, ties by env
        want, _ = one.update(want, eps[e], jnp.int32(10 + j), keys[j])
    assert tree_max_diff(want.params, new.params) < 1e-6
    np.testing.assert_array_equal(np.asarray(rows[1]), [3, 5, 5])


@pytest.mark.parametrize("env", ["gymnax:CartPole-v1", "CartPole-v1"])
def test_ppo_with_four_envs_trains_a_row_per_episode(env):
    cfg = TrainConfig(
        env=env, algo="ppo", num_envs=4, episodes=24, seeds=(0, 1), hidden=(8,),
        granularity="chunk:8", lr=1e-3, episodes_per_call=10,
    )  # fmt: skip
    m = bcrl.train(cfg).metrics
    assert list(m.groupby("seed").size()) == [24, 24]
    np.testing.assert_array_equal(m["return"], m["length"])  # CartPole: +1 a step
    last = m["episode"] % 4 == 3
    assert (m.loc[~last, "updates"] == 0).all() and (m.loc[last, "updates"] > 0).all()
    # the envs of one seed play different episodes
    assert m[m.seed == 0].groupby(m["episode"] // 4)["length"].nunique().max() > 1
    # a seed's numbers do not depend on the batch it trains in
    alone = bcrl.train(cfg.replace(seeds=(1,))).metrics
    np.testing.assert_array_equal(m[m.seed == 1]["return"].to_numpy(), alone["return"].to_numpy())


@pytest.mark.parametrize("env", ["gymnax:CartPole-v1", "CartPole-v1"])
def test_training_on_from_a_checkpoint_equals_one_run(tmp_path, env):
    cfg = TrainConfig(
        env=env, algo="a2c", num_envs=2, episodes=12, seeds=(0, 1), hidden=(8,), lr=1e-3,
        episodes_per_call=4,
    )  # fmt: skip
    bcrl.train(cfg, checkpoint=Checkpointer(tmp_path, 4, keep=True))
    on = bcrl.train(
        cfg.replace(episodes=20), checkpoint=Checkpointer(tmp_path, 4, keep=True), resume=True
    )
    whole = bcrl.train(cfg.replace(episodes=20))
    cols = ["seed", "episode", "return", "length", "policy_loss", "updates"]
    np.testing.assert_array_equal(on.metrics[cols], whole.metrics[cols])


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(num_envs=0), "num-envs must be an integer in"),
        (dict(num_envs=5000), "num-envs must be an integer in"),
        (dict(num_envs=4, episodes=10), "episodes 10 is not a multiple of num-envs 4"),
        (dict(num_envs=4, episodes=8, eval_every=6), "eval-every 6 is not a multiple"),
    ],
)
def test_bad_env_counts_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kw)


def test_the_cli_refuses_a_checkpoint_between_rounds_before_making_a_folder(tmp_path):
    out = tmp_path / "run"
    r = subprocess.run(
        [sys.executable, "-m", "bcrl", "train", "--env", "gymnax:CartPole-v1", "--algo", "ppo",
         "--num-envs", "4", "--episodes", "8", "--checkpoint-every", "6", "--out", str(out)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [
        "bcrl: error: checkpoint-every 6 is not a multiple of num-envs 4: each round plays 4 "
        "episodes"
    ]
    assert not out.exists()


def test_one_env_keeps_the_stored_runs_names():
    assert "num_envs" not in TrainConfig().key_fields()
    assert TrainConfig(num_envs=2, episodes=10).key_fields()["num_envs"] == 2


def test_a_sweep_over_env_counts_checkpoints_at_rounds_ends(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'name = "n"\nseeds = [0]\n[base]\nenv = "gymnax:CartPole-v1"\nalgo = "ppo"\n'
        'episodes = 24\nhidden = [8]\ngranularity = "chunk:8"\n[grid]\nnum_envs = [1, 3]\n'
    )
    r = subprocess.run(
        [sys.executable, "-m", "bcrl", "sweep", str(spec), "--out", str(tmp_path / "st"),
         "--no-progress"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout + r.stderr
    assert len(list((tmp_path / "st" / "runs").glob("*/seed_0/run.json"))) == 2
