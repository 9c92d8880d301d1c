"""SAC: the squashed Gaussian's density by hand, the critic's target, the temperature, replay
order (sweeps in curriculum order vs uniform minibatches), padding, and the CLI paths."""

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats

from bcrl.algos import make_algorithm
from bcrl.config import TrainConfig
from bcrl.core.policies import LOG_STD_MAX, LOG_STD_MIN, TanhGaussian
from bcrl.core.trajectory import Trajectory
from bcrl.envs import EnvSpec
from bcrl.errors import ConfigError
from conftest import tiny_spec, tree_equal, tree_max_diff

KEY = jax.random.PRNGKey(0)
DIST = TanhGaussian((-2.0,), (2.0,))


def box_spec(max_steps=8):
    return EnvSpec("test", "gymnax", "test", 2, 0, max_steps, None, 1, (-2.0,), (2.0,))


def sac(max_steps=8, **kw):
    cfg = TrainConfig(**{"algo": "sac", "hidden": (4,), "warmup_episodes": 1, **kw})
    return make_algorithm(cfg, box_spec(max_steps))


def episode(T, max_len=8, terminated=False, seed=0, reward=None):
    rng = np.random.default_rng(seed)
    obs = np.zeros((max_len, 2), np.float32)
    obs[:T] = rng.normal(size=(T, 2))
    actions = np.zeros((max_len, 1), np.float32)
    actions[:T, 0] = rng.uniform(-2, 2, T)
    rewards = np.zeros(max_len, np.float32)
    rewards[:T] = rng.normal(size=T) if reward is None else reward
    return Trajectory(
        jnp.asarray(obs),
        jnp.asarray(actions),
        jnp.asarray(rewards),
        jnp.int32(T),
        jnp.bool_(terminated),
        jnp.asarray(rng.normal(size=2), jnp.float32),
    )


def test_squashed_density_by_hand_and_it_integrates_to_one():
    mean, raw = 0.3, 0.5
    out = jnp.array([mean, raw])
    log_std = LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (math.tanh(raw) + 1)
    u = 0.7
    a = 2.0 * math.tanh(u)  # bounds [-2, 2]: center 0, half-width 2
    by_hand = stats.norm.logpdf(u, mean, math.exp(log_std)) - math.log(
        2.0 * (1 - math.tanh(u) ** 2) + 1e-6
    )
    assert float(DIST.log_prob(out, jnp.array([a]))) == pytest.approx(by_hand, abs=1e-5)
    grid = np.linspace(-2 + 1e-4, 2 - 1e-4, 200_001, dtype=np.float32)
    density = np.exp(np.asarray(jax.vmap(lambda x: DIST.log_prob(out, x[None]))(grid)))
    assert np.trapezoid(density, grid) == pytest.approx(1.0, abs=2e-3)


def test_samples_lie_in_the_bounds_with_the_log_prob_of_what_they_are():
    out = jnp.array([[1.5, 2.0], [-0.4, -1.0], [0.0, 0.0]])
    keys = jax.random.split(KEY, 500)
    a, logp = jax.vmap(lambda k: DIST.sample_with_log_prob(k, out))(keys)
    assert a.shape == (500, 3, 1) and bool((jnp.abs(a) <= 2).all())
    again = jax.vmap(lambda x: DIST.log_prob(out, x))(a)
    # where tanh saturates in float32 (|a| within 1e-3 of a bound) atanh cannot recover u
    inside = np.abs(np.asarray(a[..., 0])) < 2 * 0.999
    assert inside.mean() > 0.8
    np.testing.assert_allclose(np.asarray(logp)[inside], np.asarray(again)[inside], atol=2e-3)
    np.testing.assert_allclose(DIST.mode(out)[:, 0], 2 * np.tanh([1.5, -0.4, 0.0]), 1e-6)
    np.testing.assert_allclose(DIST.np_mode(np.asarray(out)), DIST.mode(out), 1e-6)
    rngs = [np.random.default_rng(i) for i in range(3)]
    assert (np.abs(DIST.np_sample(rngs, np.asarray(out))) <= 2).all()


def test_the_critic_learns_a_terminal_reward_without_bootstrapping():
    # a one-step episode that ends in a terminal state: y = r, whatever Q~ and alpha say
    s = sac(lr=1e-2, granularity="step", replay_ratio=1)
    ep = episode(1, terminated=True, reward=3.0)
    state, update = s.init(KEY), jax.jit(s.update)
    for i in range(300):
        state, _ = update(state, ep, jnp.int32(i), jax.random.fold_in(KEY, i))
    q = s.q_values(state.params["q"], ep.obs[:1], ep.actions[:1])
    np.testing.assert_allclose(q[:, 0], [3.0, 3.0], atol=0.05)


def test_a_time_limit_bootstraps_from_the_targets():
    s = sac(gamma=0.9)
    ep = episode(2, terminated=False)
    from bcrl.algos import replay

    tr = replay.episode_transitions(ep)
    assert tr.alive[:2].tolist() == [True, True]
    np.testing.assert_array_equal(tr.next_obs[1], ep.last_obs)
    assert not bool(replay.episode_transitions(ep._replace(terminated=jnp.bool_(True))).alive[1])
    assert s.target_entropy == -1.0


def test_the_temperature_falls_while_the_policy_is_more_random_than_its_target():
    s = sac(lr=1e-2)
    state, _ = s.update(s.init(KEY), episode(6), jnp.int32(0), KEY)
    assert float(state.params["alpha"]["log_alpha"]) < 0.0
    # the targets moved by tau toward the trained Q networks, and no further
    init = s.init(KEY)
    assert (
        0
        < tree_max_diff(state.target, init.target)
        < tree_max_diff(state.params["q"], init.params["q"])
    )


def run(order, granularity, T=6, replay_ratio=2, **kw):
    s = sac(order=order, granularity=granularity, replay_ratio=replay_ratio, lr=1e-2, **kw)
    return s.update(s.init(KEY), episode(T), jnp.int32(0), KEY)


def test_sweep_order_matters_per_chunk_and_not_for_one_summed_step():
    fwd, info = run("forward", "chunk:2")
    bwd, _ = run("backward", "chunk:2")
    assert tree_max_diff(fwd.params, bwd.params) > 1e-6
    assert int(info.updates) == 2 * 3  # replay_ratio sweeps x ceil(6 / 2) chunks
    one_f, _ = run("forward", "episode")
    one_b, _ = run("backward", "episode")
    assert tree_equal(one_f.params, one_b.params)


def test_random_order_is_uniform_replay_of_as_many_transitions():
    _, info = run("random", "chunk:4", T=5, replay_ratio=2)
    assert int(info.updates) == math.ceil(2 * 5 / 4)
    _, sweeps = run("backward", "chunk:4", T=5, replay_ratio=2)
    assert int(sweeps.updates) == 2 * math.ceil(5 / 4)


@pytest.mark.parametrize("order", ["backward", "random"])
def test_padded_steps_never_reach_an_update(order):
    s = sac(order=order, granularity="chunk:4", lr=1e-2)
    ep = episode(5)
    junk = ep._replace(
        obs=ep.obs.at[5:].set(99.0),
        actions=ep.actions.at[5:].set(1.9),
        rewards=ep.rewards.at[5:].set(-50.0),
    )
    a, _ = s.update(s.init(KEY), ep, jnp.int32(0), KEY)
    b, _ = s.update(s.init(KEY), junk, jnp.int32(0), KEY)
    assert tree_equal(a.params, b.params)


def test_nothing_trains_before_the_warmup():
    s = sac(warmup_episodes=2)
    state, info = s.update(s.init(KEY), episode(4), jnp.int32(0), KEY)
    assert int(info.updates) == 0 and tree_equal(state.params, s.init(KEY).params)


def test_sac_refuses_discrete_actions():
    cfg = TrainConfig(algo="sac", hidden=(4,))
    with pytest.raises(ConfigError, match="`algo` sac needs continuous"):
        make_algorithm(cfg, tiny_spec())


def test_cli_refuses_sac_on_a_discrete_env_before_writing(tmp_path, capsys):
    from bcrl.cli import main

    out = tmp_path / "run"
    assert main(["train", "--env", "gymnax:CartPole-v1", "--algo", "sac", "--out", str(out)]) == 2
    assert "--algo sac needs continuous" in capsys.readouterr().err and not out.exists()


def test_sac_trains_saves_and_evaluates_on_gymnasium(tmp_path, capsys):
    from bcrl.cli import main
    from bcrl.io.agent import load

    agent = tmp_path / "agent"
    args = "--env Pendulum-v1 --algo sac --hidden 8 --episodes 3 --granularity chunk:50"
    extra = ["--warmup-episodes", "2", "--replay-ratio", "2", "--eval-every", "3"]
    out = tmp_path / "run"
    assert main(["train", *args.split(), *extra, "--out", str(out), "--save", str(agent)]) == 0
    import pandas as pd

    m = pd.read_parquet(out / "metrics.parquet")
    assert m["updates"].tolist() == [0, 8, 8]  # after warmup: 2 sweeps x ceil(200 / 50)
    assert len(pd.read_parquet(out / "eval.parquet")) == 2  # sampled and deterministic
    policy = load(agent)
    a = policy.act(np.zeros(3, np.float32), rng=np.random.default_rng(0))
    assert a.shape == (1,) and -2 <= a[0] <= 2
    capsys.readouterr()
    assert main(["evaluate", str(agent), "--episodes", "1", "--deterministic"]) == 0


@pytest.mark.slow
def test_uniform_sac_learns_pendulum():
    import bcrl

    cfg = TrainConfig(
        env="gymnax:Pendulum-v1",
        algo="sac",
        order="random",
        granularity="chunk:64",
        replay_ratio=32,
        lr=1e-3,
        hidden=(64, 64),
        episodes=40,
        warmup_episodes=3,
    )
    r = bcrl.train(cfg).metrics["return"].to_numpy()
    # Pendulum's returns lie in about [-1600, 0]: a random policy scores near -1200
    assert r[-5:].mean() > r[:5].mean() + 500, (r[:5], r[-5:])
