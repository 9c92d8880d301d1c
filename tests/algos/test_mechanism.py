"""#13's ablation switches against hand computation on a 3-step episode."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from test_reinforce_update import KEY, algo, backprop, forward, numpy_params, sgd

from bcrl.config import ADDED_FIELDS, TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import store
from conftest import make_traj, random_episode, tree_equal, tree_max_diff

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
    cfg = TrainConfig(
        env="gymnax:CartPole-v1", algo="reinforce", order="backward", episodes=3000, kernel="jax"
    )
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
    changed = {}
    for p in exp.panels[1:]:
        for r in p.runs:
            cfg = r.config.replace(diagnostics=False)  # logging only: trains the same
            diff = {k for k, v in cfg.to_dict().items() if v != base[r.label].to_dict()[k]}
            changed[p.id, r.label] = diff
    for panel, field in (("b", "baseline"), ("c", "gradient_at"), ("d", "hidden")):
        # one switch, same rate and budget
        assert changed[panel, "forward"] == changed[panel, "backward"] == {field}
    assert changed["e", "forward"] == changed["e", "backward"] == set()
    # f: backward at forward's rate, nothing else
    assert changed["f", "forward"] == set() and changed["f", "backward"] == {"lr"}


@pytest.mark.parametrize("name", ["mechanism-tuned", "mechanism-lunarlander"])
def test_the_other_mechanism_specs_switch_one_thing_per_panel(name):
    from bcrl.experiments import spec

    exp = spec.load(name)
    assert exp.switches_from == "a"
    base = {r.label: r.config.to_dict() for r in exp.panels[0].runs}
    switched = set()
    for p in exp.panels[1:]:
        for r in p.runs:
            diff = {k for k, v in r.config.to_dict().items() if v != base[r.label][k]}
            assert len(diff) == 1, (p.id, r.label, diff)
            switched |= diff
    assert switched == {"baseline", "gradient_at"}
    # panel a is the tuned figure's panel b, whose stored runs it shares (the rate aside: a
    # tuned spec loads at its grid's first rate; fig3-tuned chose 3e-5 for both orders)
    figure = spec.load("fig2-tuned" if name == "mechanism-tuned" else "fig3-tuned")
    theirs = {r.label: r.config.to_dict() for p in figure.panels if p.id == "b" for r in p.runs}
    for label, cfg in base.items():
        assert {**theirs[label], "lr": None} == {**cfg, "lr": None}


def _diagnosed(**kw):
    from bcrl.metrics import DIAGNOSTIC_COLUMNS

    A = algo(algo="reinforce-baseline", optimizer="sgd", gamma=GAMMA, diagnostics=True, **kw)
    state = A.init(KEY)
    obs, acts, rew = random_episode(3)
    new, info = A.update(state, make_traj(obs, acts, rew, 8), jnp.int32(0), KEY)
    return (
        A,
        state,
        new,
        (obs, acts, rew),
        dict(zip(DIAGNOSTIC_COLUMNS, info.diagnostics, strict=True)),
    )


def test_diagnostics_on_a_known_episode_by_hand():
    A, state, new, (obs, acts, rew), d = _diagnosed(lr=LR, order="backward")
    G = _returns(rew)
    for when, params in (("before", state.params), ("after", new.params)):
        v0 = forward(numpy_params(params["value"]), obs[0])[2][0]
        np.testing.assert_allclose(d[f"value_error_s0_{when}"], abs(G[0] - v0), rtol=1e-5)
    # KL(pi_before || pi_after), averaged over the episode's 3 states
    kls = []
    for t in range(3):
        p, q = (forward(numpy_params(x["policy"]), obs[t])[2] for x in (state.params, new.params))
        lp, lq = p - np.log(np.exp(p).sum()), q - np.log(np.exp(q).sum())
        kls.append(np.sum(np.exp(lp) * (lp - lq)))
    np.testing.assert_allclose(d["policy_kl"], np.mean(kls), rtol=1e-4, atol=1e-9)
    assert d["policy_kl"] > 0
    # 3 steps, one per third (t = 0, 1, 2 of T = 3): each third's loss is its own step's
    assert all(np.isfinite(d[f"policy_loss_third_{k}"]) for k in (1, 2, 3))


def test_kl_is_zero_and_value_error_unchanged_without_a_step():
    # a rate so small that no parameter moves in float32: nothing changes within the episode
    _, _, _, _, d = _diagnosed(lr=1e-38, order="forward")
    assert d["policy_kl"] == pytest.approx(0.0, abs=1e-12)
    assert d["value_error_s0_before"] == d["value_error_s0_after"]


def test_an_episode_wide_step_fills_only_the_first_third():
    _, _, _, _, d = _diagnosed(lr=LR, granularity="episode")
    assert np.isfinite(d["policy_loss_third_1"])
    assert np.isnan(d["policy_loss_third_2"]) and np.isnan(d["policy_grad_norm_third_3"])


@pytest.mark.parametrize("env", ["gymnax:CartPole-v1", "CartPole-v1"])
def test_diagnostics_leave_training_bit_identical_and_are_stored(env, tmp_path):
    import pandas as pd

    from bcrl.metrics import DIAGNOSTIC_COLUMNS
    from bcrl.training import train

    cfg = TrainConfig(env=env, episodes=8, seeds=(0, 1), hidden=(16,), lr=1e-3)
    plain, diag = train(cfg), train(cfg.replace(diagnostics=True))
    cols = [c for c in plain.metrics.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(plain.metrics[cols], diag.metrics[cols])
    assert set(DIAGNOSTIC_COLUMNS) <= set(diag.metrics.columns)
    assert (diag.metrics["value_error_s0_before"] >= 0).all()
    assert "diagnostics" not in store.config_key(cfg)  # old store keys unchanged


def test_diagnostics_are_refused_where_they_do_not_apply():
    with pytest.raises(ConfigError, match="diagnostics apply to reinforce"):
        TrainConfig(algo="a2c", diagnostics=True)


MECH = """
name = "tiny-mechanism"
env = "gymnax:CartPole-v1"
switches_from = "a"
[defaults]
algo = "reinforce-baseline"
hidden = [8]
[[panels]]
id = "a"
episodes = 6
runs = [{ label = "forward", order = "forward" }, { label = "backward", order = "backward" }]
[[panels]]
id = "b"
title = "(b) frozen"
episodes = 6
runs = [{ label = "forward", order = "forward", baseline = "frozen" },
        { label = "backward", order = "backward", baseline = "frozen" }]
[[panels]]
id = "e"
title = "(e) diagnosed"
episodes = 6
runs = [{ label = "forward", order = "forward", diagnostics = true },
        { label = "backward", order = "backward", diagnostics = true }]
"""


def test_mechanism_report_sections_from_the_store(tmp_path):
    from bcrl import stats
    from bcrl.cli import main

    path = tmp_path / "m.toml"
    path.write_text(MECH)
    out = tmp_path / "store"
    assert (
        main(["reproduce", str(path), "--num-seeds", "3", "--out", str(out), "--no-progress"]) == 0
    )
    text = (out / "report.md").read_text()
    assert "## What makes backward better here" in text
    section = text.split("## What makes backward better here")[1]
    rows = [r for r in section.split("\n## ")[0].splitlines() if r.startswith("|")][2:]
    # panels a and b; e only logs diagnostics, it switches nothing; 3 seeds carry no verdict
    assert len(rows) == 2 and "| as trained |" in rows[0]
    assert all(r.endswith("| 3 seeds: too few for a verdict |") for r in rows)
    # panel b's difference re-derived from the stored runs
    from bcrl.experiments import spec as specs

    exp = specs.load(str(path))
    mean = {
        r.label: np.array([store.read_metrics(out, r.config, s)["return"].mean() for s in range(3)])
        for r in exp.panels[1].runs
    }
    d = stats.difference_ci(mean["backward"], mean["forward"])
    assert f"| (b) frozen | {d[0]:.1f} [{d[1]:.1f}, {d[2]:.1f}]" in section
    assert "**Order diagnostics, (e) diagnosed**" in text
    assert (out / "tiny-mechanism-e-diagnostics.png").stat().st_size > 10_000


def test_a_switch_cannot_remove_a_lead_backward_does_not_have():
    from bcrl.analysis.mechanism_report import lead_change

    clear, unclear = (57.0, 31.0, 90.0), (37.0, -2.0, 76.0)
    above, across, below = (17.0, 1.0, 38.0), (5.0, -10.0, 20.0), (-244.0, -260.0, -222.0)
    assert [lead_change(clear, d) for d in (above, across, below)] == [
        "keeps",
        "removes",
        "reverses",
    ]
    # as trained backward is not clearly ahead: say where it stands under the switch instead
    assert [lead_change(unclear, d) for d in (above, across, below)] == [
        "backward ahead",
        "no clear difference",
        "backward behind",
    ]


def test_switches_from_must_name_a_panel(tmp_path):
    from bcrl.experiments import spec as specs

    path = tmp_path / "m.toml"
    path.write_text(MECH.replace('switches_from = "a"', 'switches_from = "z"'))
    with pytest.raises(ConfigError, match="switches_from = 'z' is not a panel id"):
        specs.load(str(path))
