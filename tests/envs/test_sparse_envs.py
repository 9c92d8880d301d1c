"""Sparse-reward variants pay the dense return at the last step; grid observations flatten."""

import gymnasium as gym
import jax
import numpy as np

import bcrl
from bcrl import envs
from bcrl.algos import make_algorithm
from bcrl.envs.rollout import gymnax_rollout


def rollout(env_id, seed=0):
    spec = envs.resolve(env_id)
    env, params = envs.make_gymnax(spec)
    algo = make_algorithm(bcrl.TrainConfig(env=env_id, hidden=(8,)), spec)
    state = algo.init(jax.random.PRNGKey(seed))
    key = jax.random.PRNGKey(seed + 1)
    return gymnax_rollout(
        env,
        params,
        algo.acting_output,
        algo.dist,
        state.params["policy"],
        key,
        spec.max_steps,
        spec.obs_dim,
    )


def test_gymnax_sparse_cartpole_pays_the_dense_return_at_the_end():
    dense, sparse = rollout("gymnax:CartPole-v1"), rollout("gymnax:SparseCartPole-v1")
    T = int(dense.length)
    assert int(sparse.length) == T > 1
    np.testing.assert_array_equal(sparse.obs, dense.obs)  # same dynamics, same actions
    r = np.asarray(sparse.rewards)
    assert r[T - 1] == float(dense.rewards.sum()) == T and not r[: T - 1].any()


def test_gymnasium_sparse_variants_are_registered_and_pay_at_the_end():
    spec = envs.resolve("bcrl/SparseCartPole-v1")
    assert (spec.max_steps, spec.solve_threshold) == (500, 475.0)
    env, dense = envs.make_gymnasium(spec), gym.make("CartPole-v1")
    env.reset(seed=3), dense.reset(seed=3)
    rewards, total, done = [], 0.0, False
    while not done:
        _, r, term, trunc, _ = env.step(0)
        _, r_dense, *_ = dense.step(0)
        rewards.append(r)
        total += r_dense
        done = term or trunc
    assert rewards[-1] == total == len(rewards) and not any(rewards[:-1])
    assert envs.resolve("bcrl/SparseLunarLander-v3").solve_threshold == 200


def test_deepsea_grid_is_flattened_and_takes_a_size():
    spec = envs.resolve("gymnax:DeepSea-bsuite?size=6")
    assert (spec.obs_dim, spec.n_actions, spec.max_steps) == (36, 2, 6)
    traj = rollout("gymnax:DeepSea-bsuite?size=6")
    assert int(traj.length) == 6
    assert np.asarray(traj.obs)[0].sum() == 1  # one-hot position on the grid


def test_bad_env_options_fail_clearly():
    import pytest

    with pytest.raises(bcrl.ConfigError, match="bad option"):
        envs.resolve("gymnax:DeepSea-bsuite?size")
    with pytest.raises(bcrl.ConfigError, match="DeepSea-bsuite\\?depth=3"):
        envs.resolve("gymnax:DeepSea-bsuite?depth=3")
