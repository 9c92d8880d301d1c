"""#13's ablation switches against hand computation on a 3-step episode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl import store
from bcrl.config import ADDED_FIELDS, TrainConfig
from bcrl.errors import ConfigError
from conftest import make_traj, random_episode, tree_equal, tree_max_diff
from test_reinforce_update import KEY, algo, backprop, forward, numpy_params, sgd

LR, GAMMA = 0.1, 0.9


def _returns(rew):
    G = np.zeros(3)
    G[2] = rew[2]
    for t in (1, 0):
        G[t] = rew[t] + GAMMA * G[t + 1]
    return G


def _flat(p):
    return np.concatenate([np.ravel(x) for layer in p for x in layer])


def test_frozen_baseline_uses_the_episode_start_value_net_by_hand():
    A = algo(algo="reinforce-baseline", optimizer="sgd", lr=LR, gamma=GAMMA, baseline="frozen")
    state = A.init(KEY)
    obs, acts, rew = random_episode(3)
    new, _ = A.update(state, make_traj(obs, acts, rew, 8), jnp.int32(0), KEY)
    G = _returns(rew)
    pi, v = numpy_params(state.params["policy"]), numpy_params(state.params["value"])
    v0 = v
    for t in (2, 1, 0):
        z = forward(pi, obs[t])[2]
        probs = np.exp(z - z.max()) / np.exp(z - z.max()).sum()
        advantage = G[t] - forward(v0, obs[t])[2][0]  # the episode's start value net
        delta = G[t] - forward(v, obs[t])[2][0]  # the value net's own target: live
        pi = sgd(pi, backprop(pi, obs[t], -advantage * (np.eye(len(z))[acts[t]] - probs)), LR)
        v = sgd(v, backprop(v, obs[t], np.array([-delta])), LR)
    np.testing.assert_allclose(_flat(pi), _flat(numpy_params(new.params["policy"])), rtol=1e-5)
    np.testing.assert_allclose(_flat(v), _flat(numpy_params(new.params["value"])), rtol=1e-5)


@pytest.mark.parametrize("name", ["reinforce", "reinforce-baseline"])
def test_gradient_at_episode_start_makes_sgd_order_free(name):
    obs, acts, rew = random_episode(3)
    traj = make_traj(obs, acts, rew, 8)
    ends = {}
    for order in ("forward", "backward"):
        A = algo(algo=name, optimizer="sgd", lr=LR, gradient_at="episode-start", order=order)
        ends[order], _ = A.update(A.init(KEY), traj, jnp.int32(0), KEY)
    # every step's gradient is the same in either order, and SGD sums them
    assert tree_max_diff(ends["forward"].params, ends["backward"].params) < 1e-6
    # without the switch the orders differ
    live = {}
    for order in ("forward", "backward"):
        A = algo(algo=name, optimizer="sgd", lr=LR, order=order)
        live[order], _ = A.update(A.init(KEY), traj, jnp.int32(0), KEY)
    assert tree_max_diff(live["forward"].params, live["backward"].params) > 1e-4


def test_gradient_at_episode_start_with_adam_differs_only_through_the_optimizer_state():
    from bcrl.algos.common import apply_gradients

    obs, acts, rew = random_episode(3)
    traj = make_traj(obs, acts, rew, 8)
    ends = {}
    for order, steps in (("forward", (0, 1, 2)), ("backward", (2, 1, 0))):
        A = algo(algo="reinforce-baseline", lr=1e-2, gradient_at="episode-start", order=order)
        start = A.init(KEY)
        ends[order], _ = A.update(start, traj, jnp.int32(0), KEY)
        G = A.returns(traj)
        # by hand: the three gradients at the episode's start, given to Adam in this order
        params, opt = start.params, start.opt_state
        for t in steps:
            one = slice(t, t + 1)

            def loss(p, one=one, A=A, G=G):
                ones = jnp.ones(1)
                return A.chunk_loss(
                    p, traj.obs[one], traj.actions[one], G[one], ones, ones.astype(bool)
                )[0]

            grads = jax.grad(loss)(start.params)
            params, opt, _ = apply_gradients(A.optimizers, params, opt, grads)
        assert tree_max_diff(ends[order].params, params) < 1e-6
    assert tree_max_diff(ends["forward"].params, ends["backward"].params) > 0


@pytest.mark.parametrize("switch", [{"baseline": "frozen"}, {"gradient_at": "episode-start"}])
def test_every_switch_is_a_no_op_for_one_summed_step(switch):
    obs, acts, rew = random_episode(5)
    traj = make_traj(obs, acts, rew, 8)
    base = algo(algo="reinforce-baseline", granularity="episode")
    on = algo(algo="reinforce-baseline", granularity="episode", **switch)
    a, _ = base.update(base.init(KEY), traj, jnp.int32(0), KEY)
    b, _ = on.update(on.init(KEY), traj, jnp.int32(0), KEY)
    assert tree_equal(a.params, b.params)


def test_switches_are_checked():
    with pytest.raises(ConfigError, match="unknown baseline 'stale'"):
        TrainConfig(algo="reinforce-baseline", baseline="stale")
    with pytest.raises(ConfigError, match="needs algo reinforce-baseline"):
        TrainConfig(algo="reinforce", baseline="frozen")
    with pytest.raises(ConfigError, match="applies to reinforce"):
        TrainConfig(algo="a2c", gradient_at="episode-start")


def test_store_keys_omit_added_fields_at_their_default():
    """The frozen list: adding an option must never rename a stored run."""
    cfg = TrainConfig(env="gymnax:CartPole-v1", algo="reinforce", order="backward", episodes=3000)
    assert store.config_key(cfg) == "cartpole-reinforce-backward-step-lr0.0001-b335365f42"
    assert {"baseline", "gradient_at"} <= set(ADDED_FIELDS)
    assert store.config_key(cfg.replace(algo="reinforce-baseline", baseline="frozen")) != (
        store.config_key(cfg.replace(algo="reinforce-baseline"))
    )
    # a field with a help text is not thereby an added field (the old, hidden rule)
    assert "lr" not in ADDED_FIELDS and "episodes" not in ADDED_FIELDS


def test_the_mechanism_spec_switches_one_thing_per_panel():
    from bcrl.experiments import spec

    exp = spec.load("mechanism")
    base = {r.label: r.config for r in exp.panels[0].runs}
    for p in exp.panels[1:]:
        for r in p.runs:
            diff = {k for k, v in r.config.to_dict().items() if v != base[r.label].to_dict()[k]}
            assert len(diff) == 1, (p.id, diff)  # one switch, same rate and budget
