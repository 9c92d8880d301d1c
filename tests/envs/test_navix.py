"""navix gridworlds (#11 item 3) through the gymnax interface: the compiled rollout plays
exactly what navix itself plays for the same reset key and actions."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl import TrainConfig, envs
from bcrl.errors import ConfigError

nx = pytest.importorskip("navix")
ID = "navix:Navix-Empty-5x5-v0"


def test_spec_of_a_navix_id():
    spec = envs.resolve(ID)
    assert (spec.backend, spec.obs_dim, spec.n_actions, spec.max_steps) == ("gymnax", 75, 7, 100)


def test_the_compiled_rollout_replays_in_navix_itself():
    from bcrl.algos import make_algorithm
    from bcrl.envs.rollout import gymnax_rollout

    spec = envs.resolve(ID)
    cfg = TrainConfig(env=ID, hidden=(8,))
    algo = make_algorithm(cfg, spec)
    env, params = envs.make_gymnax(spec)
    state = algo.init(jax.random.PRNGKey(1))
    key = jax.random.PRNGKey(7)
    traj = gymnax_rollout(
        env, params, algo.acting_output, algo.dist, state.params["policy"], key, 100, 75
    )
    n = int(traj.length)
    # replay the actions in navix, from the reset the rollout made with the same key
    raw = nx.make("Navix-Empty-5x5-v0")
    ts = raw.reset(jax.random.split(key)[0])
    rewards = []
    for t in range(n):
        np.testing.assert_array_equal(np.ravel(ts.observation), traj.obs[t])
        ts = raw.step(ts, jnp.int32(traj.actions[t]))
        rewards.append(float(ts.reward))
    np.testing.assert_allclose(rewards, traj.rewards[:n])
    assert bool(ts.is_done()) and bool(traj.terminated) == (int(ts.step_type) == 2)


def test_a_navix_run_trains_and_evaluates():
    from bcrl.training import train

    cfg = TrainConfig(env=ID, episodes=4, seeds=(0, 1), hidden=(8,), eval_every=4, eval_episodes=2)
    r = train(cfg)
    assert len(r.metrics) == 8 and (r.metrics["length"] <= 100).all()
    assert len(r.evaluations) == 2 * 2


def test_an_unknown_navix_id_names_some_known_ones():
    with pytest.raises(ConfigError, match=r"unknown navix env 'Navix-Nope-v0'.*Navix-Empty-5x5-v0"):
        envs.resolve("navix:Navix-Nope-v0")
