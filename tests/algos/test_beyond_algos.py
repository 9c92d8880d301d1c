"""A2C, PPO and DQN(-EBU): targets and losses by hand, minibatch order, order (in)variance."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl.algos import make_algorithm
from bcrl.algos.dqn import ebu_targets, next_states
from bcrl.config import TrainConfig
from bcrl.core import order as curriculum
from bcrl.core.returns import gae, n_step_targets
from bcrl.errors import ConfigError
from conftest import make_traj, random_episode, tiny_spec, tree_equal, tree_max_diff

KEY = jax.random.PRNGKey(0)


def algo(name, max_steps=8, **kw):
    cfg = TrainConfig(**{"algo": name, "hidden": (3,), "seeds": (0,), **kw})
    return make_algorithm(cfg, tiny_spec(max_steps))


@pytest.mark.parametrize(
    "n, terminated, want_r, want_boot, want_coef",
    [
        (2, True, [2.0, 3.5, 3.0], [2, 3, 3], [0.25, 0.0, 0.0]),
        (2, False, [2.0, 3.5, 3.0], [2, 3, 3], [0.25, 0.25, 0.5]),
        (0, True, [2.75, 3.5, 3.0], [3, 3, 3], [0.0, 0.0, 0.0]),
        (0, False, [2.75, 3.5, 3.0], [3, 3, 3], [0.125, 0.25, 0.5]),
    ],
)
def test_n_step_targets_by_hand(n, terminated, want_r, want_boot, want_coef):
    rewards = jnp.array([1.0, 2.0, 3.0, 0.0, 0.0])
    valid = jnp.arange(5) < 3
    r, boot, coef = n_step_targets(rewards, valid, jnp.bool_(terminated), 0.5, n)
    np.testing.assert_allclose(r, want_r + [0, 0])
    np.testing.assert_array_equal(boot, want_boot + [0, 0])
    np.testing.assert_allclose(coef, want_coef + [0, 0])


def test_gae_by_hand():
    # delta_1 = 1 + .9 * .4 - .2 = 1.16; delta_0 = 1 + .9 * .2 - .5 = .68
    # A_1 = 1.16; A_0 = .68 + .9 * .8 * 1.16 = 1.5152
    adv = gae(
        jnp.array([1.0, 1.0, 0.0, 0.0]),
        jnp.array([0.5, 0.2, 7.0, 7.0]),  # values at padded steps must not leak in
        jnp.float32(0.4),
        jnp.arange(4) < 2,
        0.9,
        0.8,
    )
    np.testing.assert_allclose(adv, [1.5152, 1.16, 0.0, 0.0], rtol=1e-6)
    # lambda = 1, last value 0: Monte Carlo returns minus V
    mc = gae(jnp.array([1.0, 1.0]), jnp.array([0.5, 0.2]), 0.0, jnp.ones(2, bool), 0.9, 1.0)
    np.testing.assert_allclose(mc, [1.9 - 0.5, 1.0 - 0.2], rtol=1e-6)


def test_ppo_clipped_loss_on_a_hand_made_batch():
    ppo = algo("ppo", clip_eps=0.2)
    params = ppo.init(KEY).params
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(3, 2)), jnp.float32)
    actions = jnp.array([0, 1, 0])
    logp = jax.nn.log_softmax(ppo.acting_output(params["policy"], obs))
    logp_a = logp[jnp.arange(3), actions]
    ratio = jnp.array([0.5, 1.0, 1.5])
    adv = jnp.array([1.0, -1.0, 2.0])
    returns = jnp.array([1.0, 2.0, 3.0])
    valid = jnp.array([True, True, True])
    _, (pl, vl) = ppo.chunk_loss(params, obs, actions, logp_a - jnp.log(ratio), adv, returns, valid)
    # min(.5 * 1, .8 * 1) + min(-1, -1) + min(1.5 * 2, 1.2 * 2) = .5 - 1 + 2.4
    np.testing.assert_allclose(pl, -1.9, rtol=1e-5)
    v = np.asarray(ppo.v(params["value"], obs))
    np.testing.assert_allclose(vl, 0.5 * np.sum((np.asarray(returns) - v) ** 2), rtol=1e-5)
    # a padded row changes nothing
    _, (pl2, _) = ppo.chunk_loss(
        params, obs, actions, logp_a - jnp.log(ratio), adv, returns, jnp.array([1, 1, 0], bool)
    )
    np.testing.assert_allclose(pl2, -(0.5 - 1.0), rtol=1e-5)


def chunks(order, length=5, max_len=6, k=2, key=KEY):
    s = curriculum.schedule(
        curriculum.Order.parse(order), curriculum.Granularity(k), length, max_len, 0, key
    )
    idx, valid = np.asarray(s.indices), np.asarray(s.valid)
    return [list(idx[c][valid[c]]) for c in range(int(s.n_chunks))]


def test_minibatch_order_for_each_order_option():
    assert chunks("forward") == [[0, 1], [2, 3], [4]]
    assert chunks("backward") == [[4, 3], [2, 1], [0]]
    a, b = chunks("random"), chunks("random", key=jax.random.PRNGKey(1))
    assert sorted(sum(a, [])) == sorted(sum(b, [])) == [0, 1, 2, 3, 4] and a != b


@pytest.mark.parametrize("name", ["a2c", "ppo", "dqn-ebu"])
def test_order_matters_per_step_and_not_for_one_summed_step(name):
    obs, act, rew = random_episode(6)
    traj = make_traj(obs, act, rew, max_len=8, terminated=False, last_obs=[0.3, -0.2])
    extra = {"warmup_episodes": 1} if name == "dqn-ebu" else {}

    def train(order, granularity):
        a = algo(name, order=order, granularity=granularity, lr=1e-2, **extra)
        state, info = a.update(a.init(KEY), traj, jnp.int32(0), KEY)
        return state.params, info

    fwd, info = train("forward", "chunk:2")
    bwd, _ = train("backward", "chunk:2")
    assert tree_max_diff(fwd, bwd) > 1e-6
    # 3 chunks per pass: PPO makes 4 passes (epochs), DQN-EBU 8 (replay ratio)
    assert int(info.updates) == {"ppo": 4 * 3, "dqn-ebu": 8 * 3}.get(name, 3)
    one_f, _ = train("forward", "episode")
    one_b, _ = train("backward", "episode")
    assert tree_equal(one_f, one_b)


def test_ebu_targets_on_a_hand_made_three_step_episode():
    # Q~(s_1) = [1, 2], Q~(s_2) = [3, 0], Q~(s_3) = [5, 5]; a = 0, 1, 0; r = 1, 1, 10
    traj = make_traj(np.zeros((3, 2)), [0, 1, 0], [1.0, 1.0, 10.0], max_len=4)
    q_next = jnp.array([[1.0, 2.0], [3.0, 0.0], [5.0, 5.0], [9.0, 9.0]])
    # terminal: y_2 = 10; Q~(s_2, a_2=0) <- .5*10 + .5*3 = 6.5, y_1 = 1 + .9*6.5 = 6.85;
    # Q~(s_1, a_1=1) <- .5*6.85 + .5*2 = 4.425, y_0 = 1 + .9*4.425 = 4.9825
    np.testing.assert_allclose(ebu_targets(q_next, traj, 0.9, 0.5), [4.9825, 6.85, 10, 0], 1e-6)
    # beta 0: the one-step targets of plain DQN
    np.testing.assert_allclose(ebu_targets(q_next, traj, 0.9, 0.0), [2.8, 3.7, 10, 0], 1e-6)
    # beta 1: the Monte Carlo-like backward chain, max with the other action's value
    np.testing.assert_allclose(ebu_targets(q_next, traj, 0.9, 1.0), [10, 10, 10, 0], 1e-6)
    # cut by a time limit: the last step bootstraps from Q~(s_3)
    cut = traj._replace(terminated=jnp.bool_(False))
    assert float(ebu_targets(q_next, cut, 0.9, 0.0)[2]) == pytest.approx(10 + 0.9 * 5)


def test_next_states_end_with_the_observation_after_the_last_step():
    traj = make_traj([[1, 1], [2, 2], [3, 3]], [0, 0, 0], [0, 0, 0], 5, last_obs=[4, 4])
    np.testing.assert_array_equal(next_states(traj)[:3], [[2, 2], [3, 3], [4, 4]])


def test_dqn_waits_for_its_warmup_and_fills_its_memory_as_a_ring():
    dqn = algo(
        "dqn-ebu", warmup_episodes=2, buffer_episodes=2, granularity="chunk:2", replay_ratio=2
    )
    state = dqn.init(KEY)
    updates = []
    for i in range(3):  # episodes of 3, 4, 5 steps
        obs, act, rew = random_episode(3 + i, seed=i)
        state, info = dqn.update(state, make_traj(obs, act, rew, 8), jnp.int32(i), KEY)
        updates.append(int(info.updates))
    # two sweeps (replay_ratio) of ceil(T / 2) chunks over sampled episodes, after warmup
    assert updates[0] == 0 and updates[1] == 4 and 4 <= updates[2] <= 6
    assert int(state.stored) == 3
    np.testing.assert_array_equal(state.memory.length, [5, 4])  # episode 2 overwrote slot 0


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(algo="dqn"), "order 'backward' has no meaning"),
        (dict(algo="dqn", order="forward", granularity="episode"), "needs a minibatch size"),
        (dict(algo="ppo", normalize_returns=True), "apply to reinforce"),
        (dict(algo="ppo", clip_eps=0.0), "clip_eps must be in"),
        (dict(algo="a2c", n_steps=-1), "n_steps must be an integer in \\[0, 1,000,000\\]"),
        (dict(algo="dqn-ebu", ebu_beta=1.5), "ebu_beta must be in"),
    ],
)
def test_bad_options_fail_with_a_clear_message(kw, match):
    with pytest.raises(ConfigError, match=match):
        TrainConfig(**kw)


def test_options_added_later_do_not_rename_stored_runs():
    from bcrl.io import store

    cfg = TrainConfig(
        env="gymnax:CartPole-v1", algo="reinforce", episodes=3000, lr=1e-4, kernel="jax"
    )
    # the key the first reproduction runs were stored under (on the JAX path, then the default)
    assert store.config_key(cfg) == "cartpole-reinforce-backward-step-lr0.0001-b335365f42"
    assert store.config_key(cfg.replace(n_steps=3)) != store.config_key(cfg)


LEARNING = {
    "a2c": dict(granularity="step", lr=1e-4),
    "ppo": dict(granularity="chunk:16", lr=1e-3),
    "dqn-ebu": dict(granularity="chunk:32", lr=1e-3),
}


@pytest.mark.parametrize("name", sorted(LEARNING))
def test_learns_cartpole_clearly_beyond_its_start(name):
    import bcrl

    cfg = TrainConfig(
        env="gymnax:CartPole-v1", algo=name, episodes=200, seeds=(0, 1), **LEARNING[name]
    )
    returns = bcrl.train(cfg).metrics.groupby("seed")["return"]
    first = returns.apply(lambda r: r.iloc[:20].mean()).mean()
    last = returns.apply(lambda r: r.iloc[-20:].mean()).mean()
    assert last > 2 * first, (first, last)


@pytest.mark.parametrize("env", ["LunarLander-v3", "CartPole-v1"])
@pytest.mark.parametrize("name", ["a2c", "ppo", "dqn-ebu"])
def test_trains_on_gymnasium_envs_in_both_orders_from_the_cli(tmp_path, capsys, name, env):
    import pandas as pd

    from bcrl.cli import main

    for order in ("forward", "backward"):
        out = tmp_path / order
        args = f"train --env {env} --algo {name} --order {order} --granularity chunk:8"
        extra = ["--episodes", "3", "--hidden", "16", "--warmup-episodes", "1"]
        assert main([*args.split(), *extra, "--out", str(out), "--no-progress"]) == 0
        m = pd.read_parquet(out / "metrics.parquet")
        assert len(m) == 3 and (m["updates"].iloc[1:] > 0).all()
