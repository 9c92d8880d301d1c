"""Continuous actions: the diagonal Gaussian policy, its math, its rollouts and its agents."""

import math

import gymnasium as gym
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats as sps

import bcrl
from bcrl import envs
from bcrl.algos import make_algorithm
from bcrl.cli import main
from bcrl.core import policies
from bcrl.core.networks import init_mlp, numpy_forward, policy_network
from bcrl.core.trajectory import Trajectory
from bcrl.envs import EnvSpec
from bcrl.io.agent import load
from conftest import tree_equal, tree_max_diff

KEY = jax.random.PRNGKey(0)
GAUSS = policies.DiagGaussian((-1.0, -2.0), (1.0, 2.0))
TARGET = "bcrl-test/Target-v0"


class Target(gym.Env):
    """Observation [1]; reward -(a - 0.5)^2 for 8 steps. Rejects actions out of its bounds,
    so a test fails if an unclipped Gaussian sample reaches the env."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return np.ones(1, np.float32), {}

    def step(self, action):
        assert self.action_space.contains(np.asarray(action, np.float32)), action
        return np.ones(1, np.float32), -float((action[0] - 0.5) ** 2), False, False, {}


gym.register(TARGET, entry_point=Target, max_episode_steps=8)


def continuous_spec(max_steps=8, obs_dim=2) -> EnvSpec:
    return EnvSpec("test", "gymnax", "test", obs_dim, 0, max_steps, None, 2, GAUSS.low, GAUSS.high)


def test_gaussian_log_prob_and_entropy_match_scipy():
    mean, log_std = np.array([0.3, -1.0]), np.array([0.2, -0.7])
    out = jnp.asarray(np.concatenate([mean, log_std]), jnp.float32)
    a = np.array([1.4, -0.5])
    want = sps.norm(mean, np.exp(log_std)).logpdf(a).sum()
    np.testing.assert_allclose(GAUSS.log_prob(out, jnp.asarray(a, jnp.float32)), want, rtol=1e-5)
    want_h = sps.norm(mean, np.exp(log_std)).entropy().sum()
    np.testing.assert_allclose(GAUSS.entropy(out), want_h, rtol=1e-5)


def test_gaussian_log_prob_gradient_by_hand():
    # d/dmu log N(a; mu, s) = (a - mu) / s^2;  d/dlog s = ((a - mu) / s)^2 - 1
    mean, log_std, a = np.array([0.3, -1.0]), np.array([0.2, -0.7]), np.array([1.4, -0.5])
    out = jnp.asarray(np.concatenate([mean, log_std]), jnp.float32)
    g = jax.grad(GAUSS.log_prob)(out, jnp.asarray(a, jnp.float32))
    s = np.exp(log_std)
    want = np.concatenate([(a - mean) / s**2, ((a - mean) / s) ** 2 - 1])
    np.testing.assert_allclose(g, want, rtol=1e-5)


def test_categorical_keeps_its_log_prob():
    logits = jnp.array([[0.1, 2.0, -1.0], [0.0, 0.0, 0.0]])
    lp = policies.Categorical(3).log_prob(logits, jnp.array([1, 2]))
    np.testing.assert_allclose(lp, [jax.nn.log_softmax(logits[0])[1], -math.log(3)], rtol=1e-6)


def test_policy_network_appends_a_state_independent_log_std_and_numpy_agrees():
    cfg = bcrl.TrainConfig(env="Pendulum-v1", hidden=(8, 8))
    net = policy_network(cfg, GAUSS)
    params = init_mlp(KEY, net, 3)
    params["params"]["log_std"] = jnp.array([0.5, -0.25])
    x = np.random.default_rng(0).normal(size=(4, 3)).astype(np.float32)
    out = np.asarray(jax.vmap(lambda o: net.apply(params, o))(x))
    assert out.shape == (4, 4)
    np.testing.assert_array_equal(out[:, 2:], [[0.5, -0.25]] * 4)
    batched = jax.tree.map(lambda p: np.broadcast_to(np.asarray(p), (4, *p.shape)), params)
    np.testing.assert_allclose(numpy_forward(batched, x, "relu"), out, rtol=1e-5, atol=1e-6)


def continuous_traj(T=6, max_len=8, seed=0):
    rng = np.random.default_rng(seed)
    pad = max_len - T
    return Trajectory(
        obs=jnp.asarray(np.pad(rng.normal(size=(T, 2)), ((0, pad), (0, 0))), jnp.float32),
        actions=jnp.asarray(np.pad(rng.normal(size=(T, 2)), ((0, pad), (0, 0))), jnp.float32),
        rewards=jnp.asarray(np.pad(rng.normal(size=T) + 1.0, (0, pad)), jnp.float32),
        length=jnp.int32(T),
        terminated=jnp.bool_(False),
        last_obs=jnp.asarray([0.3, -0.2], jnp.float32),
    )


@pytest.mark.parametrize("name", ["reinforce-baseline", "a2c", "ppo"])
def test_order_matters_per_step_and_not_for_one_summed_step(name):
    def train(order, granularity, max_len=8):
        cfg = bcrl.TrainConfig(
            env="test", algo=name, hidden=(8,), order=order, granularity=granularity, lr=1e-2
        )
        a = make_algorithm(cfg, continuous_spec(max_len))
        return jax.jit(a.update)(a.init(KEY), continuous_traj(max_len=max_len), 0, KEY)[0]

    fwd, bwd = train("forward", "step"), train("backward", "step")
    assert tree_max_diff(fwd.params, bwd.params) > 1e-6
    # the log-std parameters are trained too
    assert tree_max_diff(fwd.params["policy"]["params"]["log_std"], jnp.zeros(2)) > 1e-6
    assert tree_equal(train("forward", "episode").params, train("backward", "episode").params)
    # padding: the same episode in a longer buffer trains the same (no step on padded rows)
    assert tree_max_diff(bwd.params, train("backward", "step", max_len=11).params) < 1e-6


def test_dqn_rejects_continuous_actions():
    cfg = bcrl.TrainConfig(env="test", algo="dqn-ebu", hidden=(8,))
    with pytest.raises(bcrl.ConfigError, match="needs discrete actions"):
        make_algorithm(cfg, continuous_spec())


def test_env_specs_describe_box_actions():
    spec = envs.resolve("gymnax:Pendulum-v1")
    assert (spec.n_actions, spec.action_dim, spec.action_low, spec.action_high) == (
        0,
        1,
        (-2.0,),
        (2.0,),
    )
    spec = envs.resolve("LunarLanderContinuous-v3")
    assert (spec.action_dim, spec.action_low, spec.solve_threshold) == (2, (-1.0, -1.0), 200)
    assert envs.resolve("CartPole-v1").action_dim == 0


def test_unsupported_action_spaces_are_named():
    with pytest.raises(bcrl.ConfigError, match="MultiDiscrete action space"):
        envs._check_spaces("x", gym.spaces.MultiDiscrete([2, 3]), (4,), False)
    with pytest.raises(bcrl.ConfigError, match="1-D Box"):
        envs._check_spaces("x", gym.spaces.Box(-1, 1, (2, 2)), (4,), False)


def test_gymnax_pendulum_stores_unclipped_samples_and_trains():
    from bcrl.envs.rollout import gymnax_rollout

    spec = envs.resolve("gymnax:Pendulum-v1")
    env, env_params = envs.make_gymnax(spec)
    algo = make_algorithm(bcrl.TrainConfig(env=spec.id, hidden=(8,)), spec)
    params = algo.init(KEY).params["policy"]
    params["params"]["log_std"] = jnp.array([1.5])  # std 4.5 against bounds of +-2
    traj = gymnax_rollout(
        env, env_params, algo.acting_output, algo.dist, params, KEY, spec.max_steps, spec.obs_dim
    )
    a = np.asarray(traj.actions)
    assert a.shape == (200, 1) and a.dtype == np.float32 and int(traj.length) == 200
    assert (np.abs(a) > 2).mean() > 0.3  # stored as sampled: their log-probability is exact
    cfg = bcrl.TrainConfig(
        env=spec.id, algo="reinforce-baseline", hidden=(16,), episodes=2, seeds=(0, 1)
    )
    m = bcrl.train(cfg).metrics
    assert len(m) == 4 and (m["length"] == 200).all() and (m["return"] < 0).all()
    assert m["updates"].eq(200).all()  # one step per env step (per-step granularity)


def test_learns_a_continuous_target_and_only_clipped_actions_reach_the_env():
    cfg = bcrl.TrainConfig(
        env=TARGET,
        algo="reinforce-baseline",
        order="backward",
        gamma=0.0,  # each step is a bandit pull: G_t = r_t
        normalize_returns=False,
        hidden=(16,),
        lr=1e-2,
        episodes=400,
        seeds=(0,),
    )
    result = bcrl.train(cfg)
    r = result.metrics["return"].to_numpy()
    assert len(r) == 400 and r[-50:].mean() > 0.25 * r[:50].mean()  # negative: closer to 0
    out = result.state.params["policy"]
    mean = numpy_forward(jax.tree.map(np.asarray, out), np.ones((1, 1), np.float32), "relu")[0]
    assert abs(mean[0] - 0.5) < 0.15 and mean[1] < -1  # mean near the target, std shrunk


def test_train_save_evaluate_and_render_a_continuous_agent(tmp_path, capsys):
    agent = tmp_path / "agent"
    args = ["--env", "Pendulum-v1", "--algo", "a2c", "--hidden", "16", "--episodes", "1"]
    assert main(["train", *args, "--out", str(tmp_path / "run"), "--save", str(agent)]) == 0
    policy = load(agent)
    a = policy.act(np.zeros(3, np.float32), rng=np.random.default_rng(0))
    assert a.shape == (1,) and a.dtype == np.float32 and -2 <= a[0] <= 2
    mean = policy.act(np.zeros(3, np.float32), deterministic=True)
    assert np.array_equal(mean, policy.act(np.zeros(3, np.float32), deterministic=True))
    capsys.readouterr()
    assert main(["evaluate", str(agent), "--episodes", "2", "--deterministic"]) == 0
    assert "Pendulum-v1" in capsys.readouterr().out
    gif = tmp_path / "a.gif"
    assert main(["render", str(agent), "--out", str(gif)]) == 0
    assert gif.stat().st_size > 0
