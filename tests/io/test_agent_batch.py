"""Inference like SB3 (#47 item 1): `act` and `predict` take one observation or a batch, and a
(200, obs) batch gives what 200 single calls give, for every algorithm and action kind."""

import numpy as np
import pytest

import bcrl
from bcrl.io import agent

CASES = [
    ("gymnax:CartPole-v1", "reinforce-baseline"),
    ("gymnax:CartPole-v1", "a2c"),
    ("gymnax:CartPole-v1", "ppo"),
    ("gymnax:CartPole-v1", "dqn"),
    ("gymnax:Pendulum-v1", "reinforce-baseline"),  # a diagonal Gaussian
    ("gymnax:Pendulum-v1", "sac"),  # a tanh-squashed Gaussian
]


@pytest.fixture(scope="module", params=CASES, ids=lambda c: f"{c[1]}-{c[0].split(':')[1]}")
def policy(request, tmp_path_factory):
    env, algo = request.param
    order = "forward" if algo in ("dqn", "sac") else "backward"
    cfg = bcrl.TrainConfig(env=env, algo=algo, order=order, episodes=2, hidden=(16, 16))
    out = tmp_path_factory.mktemp("agent")
    bcrl.train(cfg).save_agent(out)
    return agent.load(out)


def test_a_batch_acts_as_its_rows_one_by_one(policy):
    obs = np.random.default_rng(0).normal(size=(200, policy.env.obs_dim)).astype(np.float32)
    out = policy.output(obs)
    np.testing.assert_array_equal(out, np.stack([policy.output(o) for o in obs]))
    greedy = policy.act(obs, deterministic=True)
    np.testing.assert_array_equal(
        greedy, np.stack([policy.act(o, deterministic=True) for o in obs])
    )
    g1, g2 = np.random.default_rng(5), np.random.default_rng(5)
    sampled = policy.act(obs, rng=g1)
    np.testing.assert_array_equal(sampled, np.stack([policy.act(o, rng=g2) for o in obs]))
    assert len(sampled) == 200
    action, state = policy.predict(obs, deterministic=True)
    np.testing.assert_array_equal(action, greedy)
    assert state is None
    one, _ = policy.predict(obs[0], deterministic=True)
    np.testing.assert_array_equal(one, greedy[0])


def test_a_wrong_shape_is_one_line_naming_the_expected_one(policy):
    d = policy.env.obs_dim
    with pytest.raises(
        ValueError, match=rf"obs has shape \(3, {d + 1}\); .* takes \({d},\) or \(batch, {d}\)"
    ):
        policy.act(np.zeros((3, d + 1)))


def test_evaluate_says_at_the_command_that_it_samples(tmp_path, capsys):
    from bcrl.cli import main

    args = ["train", "--env", "CartPole-v1", "--episodes", "2", "--hidden", "8", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "r"), "--save", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "a"), "--episodes", "2"]) == 0
    assert (
        "2 episodes (sampled actions; --deterministic for greedy): mean" in capsys.readouterr().out
    )
    assert main(["evaluate", str(tmp_path / "a"), "--episodes", "2", "--deterministic"]) == 0
    assert "2 episodes (deterministic): mean" in capsys.readouterr().out
