"""The update itself: hand-computed gradients, order (in)variance, padding."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl.algos.reinforce import Reinforce
from bcrl.config import TrainConfig
from conftest import make_traj, random_episode, tiny_spec, tree_equal, tree_max_diff

KEY = jax.random.PRNGKey(0)


def algo(max_steps=8, **kw):
    cfg = TrainConfig(**{"hidden": (3,), "seeds": (0,), **kw})
    return Reinforce(cfg, tiny_spec(max_steps))


def numpy_params(p):
    layers = p["params"]
    return [
        (np.asarray(layers[k]["kernel"], np.float64), np.asarray(layers[k]["bias"], np.float64))
        for k in ("Dense_0", "Dense_1")
    ]


def forward(p, x):
    (w1, b1), (w2, b2) = p
    pre = x @ w1 + b1
    h = np.maximum(pre, 0.0)
    return pre, h, h @ w2 + b2


def backprop(p, x, dout):
    """Gradients of a loss with d loss / d output = dout, for one input x (ReLU, 1 hidden)."""
    (w1, b1), (w2, b2) = p
    pre, h, _ = forward(p, x)
    dh = (w2 @ dout) * (pre > 0)
    return [(np.outer(x, dh), dh), (np.outer(h, dout), dout)]


def sgd(p, g, lr):
    return [(w - lr * gw, b - lr * gb) for (w, b), (gw, gb) in zip(p, g, strict=True)]


def hand_step(pi, v, x, a, G, lr, baseline):
    """One step of Algorithm 1 (or 3) by hand: the policy loss is -(G - V) log pi(a|s)."""
    z = forward(pi, x)[2]
    probs = np.exp(z - z.max()) / np.exp(z - z.max()).sum()
    value = forward(v, x)[2][0] if baseline else 0.0
    delta = G - value
    dz = -delta * (np.eye(len(z))[a] - probs)  # d/dz of -delta * log softmax(z)[a]
    new_pi = sgd(pi, backprop(pi, x, dz), lr)
    new_v = sgd(v, backprop(v, x, np.array([-delta])), lr) if baseline else v
    return new_pi, new_v


@pytest.mark.parametrize("algo_name", ["reinforce", "reinforce-baseline"])
def test_per_step_updates_equal_hand_computed_sgd_steps_in_backward_order(algo_name):
    baseline = algo_name == "reinforce-baseline"
    lr, gamma = 0.1, 0.9
    A = algo(algo=algo_name, optimizer="sgd", lr=lr, gamma=gamma, order="backward")
    state = A.init(KEY)
    obs, acts, rew = random_episode(3)
    new, info = A.update(state, make_traj(obs, acts, rew, 8), jnp.int32(0), KEY)

    G = np.zeros(3)
    G[2] = rew[2]
    for t in (1, 0):
        G[t] = rew[t] + gamma * G[t + 1]
    pi = numpy_params(state.params["policy"])
    v = numpy_params(state.params["value"]) if baseline else None
    for t in (2, 1, 0):  # backward: the last step first, each with the params the previous left
        pi, v = hand_step(pi, v, obs[t], acts[t], G[t], lr, baseline)

    np.testing.assert_allclose(
        np.concatenate([np.ravel(x) for layer in pi for x in layer]),
        np.concatenate([np.ravel(x) for x in jax.tree.leaves(numpy_params(new.params["policy"]))]),
        rtol=1e-5,
        atol=1e-6,
    )
    if baseline:
        np.testing.assert_allclose(
            np.concatenate([np.ravel(x) for layer in v for x in layer]),
            np.concatenate(
                [np.ravel(x) for x in jax.tree.leaves(numpy_params(new.params["value"]))]
            ),
            rtol=1e-5,
            atol=1e-6,
        )
    assert int(info.updates) == 3


def update(A, order_state, traj, episode=0):
    return A.update(order_state, traj, jnp.int32(episode), KEY)[0]


@pytest.mark.parametrize("algo_name", ["reinforce", "reinforce-baseline"])
def test_episode_granularity_is_order_invariant_and_step_is_not(algo_name):
    traj = make_traj(*random_episode(6), 8)
    results = {}
    for gran in ("episode", "step"):
        for order in ("forward", "backward"):
            A = algo(algo=algo_name, granularity=gran, order=order, lr=1e-2)
            results[gran, order] = update(A, A.init(KEY), traj)
    assert tree_equal(results["episode", "forward"], results["episode", "backward"])
    assert (
        tree_max_diff(results["step", "forward"].params, results["step", "backward"].params) > 1e-4
    )


def test_padding_changes_nothing():
    episode = random_episode(5)
    out = []
    for max_len in (5, 8, 13):
        A = algo(max_steps=max_len, granularity="step", lr=1e-2)
        new = update(A, A.init(KEY), make_traj(*episode, max_len))
        out.append(new)
    for other in out[1:]:
        assert tree_equal(out[0].params, other.params)
        assert tree_equal(out[0].opt_state, other.opt_state)  # no Adam step on padding


@pytest.mark.parametrize("gran", ["chunk:2", "episode"])
def test_padding_changes_nothing_for_chunks(gran):
    episode = random_episode(5)
    outs = []
    for max_len in (6, 11):
        A = algo(max_steps=max_len, granularity=gran, lr=1e-2)
        outs.append(update(A, A.init(KEY), make_traj(*episode, max_len)))
    assert tree_max_diff(outs[0].params, outs[1].params) < 1e-7
    assert tree_max_diff(outs[0].opt_state, outs[1].opt_state) < 1e-7


def test_adam_step_count_equals_number_of_chunks():
    A = algo(granularity="chunk:2")
    new = update(A, A.init(KEY), make_traj(*random_episode(5), 8))
    assert int(new.opt_state["policy"][0].count) == 3  # ceil(5 / 2)
    assert int(new.opt_state["value"][0].count) == 3


def test_discount_policy_gradient_weights_later_steps_less():
    traj = make_traj(*random_episode(4), 8)
    A0 = algo(optimizer="sgd", granularity="episode", lr=1e-2, gamma=0.5)
    A1 = algo(
        optimizer="sgd", granularity="episode", lr=1e-2, gamma=0.5, discount_policy_gradient=True
    )
    s = A0.init(KEY)
    assert (
        tree_max_diff(update(A0, s, traj).params["policy"], update(A1, s, traj).params["policy"])
        > 1e-6
    )
    # the value net is trained towards G_t either way
    assert tree_equal(update(A0, s, traj).params["value"], update(A1, s, traj).params["value"])


def test_divergence_freezes_parameters_and_flags_it():
    A = algo(lr=1e-2)
    s = A.init(KEY)
    obs, acts, rew = random_episode(4)
    rew = rew.copy()
    rew[2] = np.inf
    new, info = A.update(s, make_traj(obs, acts, rew, 8), jnp.int32(0), KEY)
    assert bool(info.diverged) and bool(new.diverged)
    assert tree_equal(new.params, s.params)
    # later finite episodes do not revive it
    again, info = A.update(new, make_traj(*random_episode(4), 8), jnp.int32(1), KEY)
    assert bool(info.diverged) and tree_equal(again.params, s.params)


@pytest.mark.parametrize("algo_name", ["reinforce", "reinforce-baseline"])
def test_a_partial_chunk_trains_only_on_its_valid_steps(algo_name):
    # One real step in a chunk of 4: the three padded slots (which point at step 0) add nothing.
    traj = make_traj(*random_episode(1), 8)
    a_step = algo(algo=algo_name, optimizer="sgd", granularity="step", lr=0.1)
    a_chunk = algo(algo=algo_name, optimizer="sgd", granularity="chunk:4", lr=0.1)
    s = a_step.init(KEY)
    assert tree_max_diff(update(a_step, s, traj).params, update(a_chunk, s, traj).params) < 1e-7
