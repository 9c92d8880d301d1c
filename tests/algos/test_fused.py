"""--kernel fused: the C++ sweep ends where the JAX path does (float32 rounding), for every
supported combination in every order, padding included; unsupported configs are refused
before training; whole runs follow the same episodes."""

import shutil

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd
import pytest

from bcrl import envs
from bcrl.algos import fused, make_algorithm
from bcrl.config import TrainConfig
from bcrl.core.trajectory import Trajectory
from bcrl.errors import ConfigError

pytestmark = pytest.mark.skipif(
    shutil.which("g++") is None and shutil.which("c++") is None, reason="no C++ compiler"
)
SPEC = envs.resolve("gymnax:CartPole-v1")
KEY = jax.random.PRNGKey(3)


def episode(T, max_len=500, terminated=True):
    rng = np.random.default_rng(T)
    obs = np.zeros((max_len, 4), np.float32)
    obs[:T] = rng.normal(size=(T, 4))
    obs[T:] = 50.0  # padding that must never reach an update
    actions = np.zeros(max_len, np.int32)
    actions[:T] = rng.integers(0, 2, T)
    return Trajectory(
        jnp.asarray(obs),
        jnp.asarray(actions),
        jnp.asarray(
            np.where(np.arange(max_len) < T, rng.normal(size=max_len) + 1, 0.0), jnp.float32
        ),
        jnp.int32(T),
        jnp.bool_(terminated),
        jnp.asarray(rng.normal(size=4), jnp.float32),  # s_T: a time limit bootstraps from it
    )


def both(cfg, traj, spec=SPEC):
    out = []
    for kernel in ("jax", "fused"):
        algo = make_algorithm(cfg.replace(kernel=kernel), spec)
        state = algo.init(jax.random.PRNGKey(0))
        out.append(jax.jit(algo.update)(state, traj, jnp.int32(0), KEY))
    return out


def max_diff(a, b):
    return max(
        float(np.max(np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


@pytest.mark.parametrize(
    "algo, order, extra",
    [
        ("reinforce-baseline", "backward", {}),
        ("reinforce-baseline", "forward", {}),
        ("reinforce-baseline", "random", {}),
        ("reinforce-baseline", "backward", {"normalize_returns": True, "value_lr": 3e-4}),
        ("reinforce", "backward", {"discount_policy_gradient": True}),
        ("reinforce", "forward", {}),
        ("reinforce-baseline", "backward", {"activation": "tanh"}),
        ("reinforce-baseline", "forward", {"optimizer": "sgd", "lr": 1e-3}),
        ("reinforce", "backward", {"optimizer": "sgd", "activation": "tanh", "lr": 1e-3}),
        ("reinforce-baseline", "backward", {"hidden": (64,)}),
        ("reinforce-baseline", "random", {"hidden": (32, 48, 16)}),
        ("reinforce", "forward", {"hidden": (24, 40, 8), "activation": "tanh"}),
        ("reinforce-baseline", "backward", {"baseline": "frozen"}),
        ("reinforce-baseline", "forward", {"baseline": "frozen", "hidden": (64,)}),
        ("reinforce-baseline", "backward", {"gradient_at": "episode-start"}),
        ("reinforce", "forward", {"gradient_at": "episode-start"}),
        ("reinforce-baseline", "backward", {"max_grad_norm": 0.5}),
        ("reinforce-baseline", "forward", {"max_grad_norm": 0.5, "optimizer": "sgd", "lr": 1e-2}),
        ("reinforce-baseline", "backward", {"granularity": "chunk:4"}),
        ("reinforce-baseline", "random", {"granularity": "chunk:16", "hidden": (64,)}),
        ("reinforce", "forward", {"granularity": "chunk:7", "optimizer": "sgd", "lr": 1e-3}),
        ("reinforce-baseline", "backward", {"granularity": "chunk:8", "baseline": "frozen"}),
        ("reinforce-baseline", "forward", {"granularity": "chunk:500"}),
    ],
)
@pytest.mark.parametrize("T", [200, 37])
def test_fused_sweep_ends_where_the_jax_path_does(algo, order, extra, T):
    cfg = TrainConfig(env="gymnax:CartPole-v1", algo=algo, order=order, **extra)
    (ref, ref_info), (got, got_info) = both(cfg, episode(T))
    init = make_algorithm(cfg, SPEC).init(jax.random.PRNGKey(0)).params
    # it trained: Adam steps are about lr long (clipped SGD ones at most lr * max_grad_norm)
    k = int(cfg.granularity.removeprefix("chunk:")) if cfg.granularity != "step" else 1
    steps = -(-T // k)
    clipped_sgd = cfg.optimizer == "sgd" and cfg.max_grad_norm is not None
    assert max_diff(ref.params, init) > min(steps, 20) * 0.5 * cfg.lr * (0.01 if clipped_sgd else 1)
    # measured at most 7e-7 here (parameters of order 1); see the next test for the rare steps
    # where rounding decides a ReLU or an Adam sign
    assert max_diff(ref.params, got.params) < 5e-6
    # Adam's moments, relative to each leaf's largest entry (second moments reach 1e4 here)
    for a, b in zip(jax.tree.leaves(ref.opt_state), jax.tree.leaves(got.opt_state), strict=True):
        a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
        assert np.max(np.abs(a - b)) <= 1e-4 * max(np.max(np.abs(a)), 1e-6)
    assert int(got_info.updates) == int(ref_info.updates) == steps
    for a, b in zip(ref_info.columns(), got_info.columns(), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize(
    "order, extra",
    [
        ("backward", {"n_steps": 1}),
        ("forward", {"n_steps": 1}),
        ("random", {"n_steps": 1, "entropy_coef": 0.01}),
        ("backward", {"n_steps": 5, "entropy_coef": 0.05}),
        ("forward", {"n_steps": 0}),
        ("backward", {"n_steps": 1, "granularity": "chunk:4"}),
        ("backward", {"n_steps": 1, "optimizer": "sgd", "activation": "tanh", "lr": 1e-3}),
        ("forward", {"n_steps": 3, "max_grad_norm": 0.5, "hidden": (32, 48, 16)}),
    ],
)
@pytest.mark.parametrize("T, terminated", [(200, True), (37, False)])
def test_a2c_sweeps_on_the_kernel_as_on_the_jax_path(order, extra, T, terminated):
    """A2C's targets bootstrap from the value net as it is at each step (after the steps the
    order put before), from s_T too where a time limit cut the episode."""
    cfg = TrainConfig(env="gymnax:CartPole-v1", algo="a2c", order=order, **extra)
    (ref, ref_info), (got, got_info) = both(cfg, episode(T, terminated=terminated))
    init = make_algorithm(cfg, SPEC).init(jax.random.PRNGKey(0)).params
    k = int(cfg.granularity.removeprefix("chunk:")) if cfg.granularity != "step" else 1
    moved = min(-(-T // k), 20) * 0.5 * cfg.lr  # Adam steps are about lr long
    assert max_diff(ref.params, init) > moved * (0.1 if cfg.optimizer == "sgd" else 1)
    assert max_diff(ref.params, got.params) < 5e-6
    assert int(got_info.updates) == int(ref_info.updates)
    for a, b in zip(ref_info.columns(), got_info.columns(), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-6)


def continuous_episode(T, spec, max_len=200):
    rng = np.random.default_rng(T + 1)
    dim, obs_dim = spec.action_dim, spec.obs_dim
    obs = np.full((max_len, obs_dim), 50.0, np.float32)  # padding that must never count
    obs[:T] = rng.normal(size=(T, obs_dim))
    actions = np.full((max_len, dim), 9.0, np.float32)
    actions[:T] = rng.normal(scale=1.5, size=(T, dim))  # some far from the mean: |z| > 1
    rewards = np.where(np.arange(max_len) < T, rng.normal(size=max_len), 0.0)
    return Trajectory(
        jnp.asarray(obs),
        jnp.asarray(actions),
        jnp.asarray(rewards, jnp.float32),
        jnp.int32(T),
        jnp.bool_(False),
        jnp.zeros(obs_dim, jnp.float32),
    )


@pytest.mark.parametrize(
    "env, algo, order, extra",
    [
        ("gymnax:Pendulum-v1", "reinforce-baseline", "backward", {}),
        ("gymnax:Pendulum-v1", "reinforce", "forward", {"activation": "tanh"}),
        ("LunarLanderContinuous-v3", "reinforce-baseline", "random", {"normalize_returns": True}),
        ("LunarLanderContinuous-v3", "reinforce-baseline", "backward", {"granularity": "chunk:5"}),
        ("LunarLanderContinuous-v3", "reinforce", "backward", {"optimizer": "sgd", "lr": 1e-5}),
        ("gymnax:Pendulum-v1", "reinforce-baseline", "forward", {"max_grad_norm": 0.5}),
        ("gymnax:Pendulum-v1", "reinforce-baseline", "backward", {"gradient_at": "episode-start"}),
        ("gymnax:Pendulum-v1", "reinforce-baseline", "backward", {"baseline": "frozen"}),
        ("gymnax:Pendulum-v1", "a2c", "backward", {"n_steps": 1, "entropy_coef": 0.01}),
        ("LunarLanderContinuous-v3", "a2c", "forward", {"n_steps": 5}),
    ],
)
@pytest.mark.parametrize("T", [200, 37])
def test_the_gaussian_policy_sweeps_as_on_the_jax_path(env, algo, order, extra, T):
    spec = envs.resolve(env)
    cfg = TrainConfig(env=env, algo=algo, order=order, hidden=(32, 16), **extra)
    traj = continuous_episode(T, spec, spec.max_steps)
    (ref, ref_info), (got, got_info) = both(cfg, traj, spec)
    init = make_algorithm(cfg, spec).init(jax.random.PRNGKey(0)).params
    assert not np.any(np.asarray(ref.diverged))
    # the log standard deviations trained too (they are free parameters, not network outputs)
    moved = np.abs(np.asarray(ref.params["policy"]["params"]["log_std"]) - 0.0).max()
    assert moved > 0.5 * cfg.lr
    assert max_diff(ref.params, init) > 5 * cfg.lr
    assert max_diff(ref.params, got.params) < 5e-6
    assert int(got_info.updates) == int(ref_info.updates)
    for a, b in zip(ref_info.columns(), got_info.columns(), strict=True):
        np.testing.assert_allclose(np.asarray(b), np.asarray(a), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("lr, share", [(1e-4, 0.01), (1e-3, 0.05)])
def test_over_long_sweeps_only_rounding_separates_the_paths(lr, share):
    # Now and then a pre-activation lies within rounding of 0 (a ReLU switches in one path and
    # not the other) or Adam's m has cancelled to near 0 (its step, about +-lr, flips sign):
    # then the affected units' weights part by up to a few lr. A wrong gradient would instead
    # move every parameter by up to lr at every one of the 500 steps.
    cfg = TrainConfig(env="gymnax:CartPole-v1", order="backward", lr=lr)
    close = 0
    for T in (500, 480, 450, 420):
        (ref, _), (got, _) = both(cfg, episode(T))
        diffs = np.concatenate(
            [
                np.abs(np.asarray(a) - np.asarray(b)).ravel()
                for a, b in zip(
                    jax.tree.leaves(ref.params), jax.tree.leaves(got.params), strict=True
                )
            ]
        )
        assert diffs.max() < 5 * lr and np.mean(diffs > 1e-5) < share, (T, diffs.max())
        close += diffs.max() < 5e-6
    assert lr > 1e-4 or close >= 2


@pytest.mark.parametrize(
    "kw, message",
    [
        (dict(hidden=(8, 8, 8, 8)), "hidden \\[8, 8, 8, 8\\] \\(it takes 1-3 hidden layers\\)"),
        (dict(granularity="episode"), "granularity 'episode'"),
        (dict(diagnostics=True), "diagnostics"),
        (dict(algo="a2c", num_envs=2), "a2c with num-envs 2"),
    ],
)
def test_fused_refuses_what_it_does_not_support(kw, message):
    cfg = TrainConfig(env="gymnax:CartPole-v1", kernel="fused", **kw)
    with pytest.raises(ConfigError, match=f"`kernel` fused does not support {message}"):
        make_algorithm(cfg, SPEC)


def test_kernel_values_are_checked():
    with pytest.raises(ConfigError, match="unknown kernel 'cuda'; allowed: auto, jax, fused"):
        TrainConfig(kernel="cuda")
    with pytest.raises(ConfigError, match="applies to reinforce, reinforce-baseline and a2c only"):
        TrainConfig(algo="ppo", kernel="fused")


def test_whole_fused_runs_follow_the_same_episodes_with_their_own_store_key():
    import bcrl
    from bcrl.io import store

    cfg = TrainConfig(env="gymnax:CartPole-v1", episodes=6, seeds=(0, 1), lr=1e-3, kernel="jax")
    ref = bcrl.train(cfg).metrics
    got = bcrl.train(cfg.replace(kernel="fused")).metrics
    # the same actions while the parameters agree to rounding: identical episodes at first
    np.testing.assert_array_equal(got["length"].to_numpy()[:3], ref["length"].to_numpy()[:3])
    np.testing.assert_allclose(got["value_loss"][:3], ref["value_loss"][:3], rtol=1e-3)
    one = bcrl.train(cfg.replace(kernel="fused", seeds=(1,))).metrics
    np.testing.assert_array_equal(one["return"], got[got.seed == 1]["return"])  # batching
    assert store.config_key(cfg.replace(kernel="fused")) != store.config_key(cfg)
    assert "kernel" not in store.config_key(cfg)


def test_a_batchs_seeds_over_any_number_of_threads_give_the_same_bits(monkeypatch):
    """The kernel takes a vmapped batch's seeds in one call and splits them over threads:
    each seed's arithmetic is its own, so one thread, three, and each seed alone agree bit
    for bit (--baseline frozen and chunks too)."""
    import bcrl

    cfg = TrainConfig(
        env="gymnax:CartPole-v1", algo="reinforce-baseline", episodes=5, seeds=(0, 1, 2, 3),
        lr=1e-3, kernel="fused", baseline="frozen", granularity="chunk:3", hidden=(16, 16),
    )  # fmt: skip
    runs = {}
    for n in ("1", "3"):
        monkeypatch.setenv("BCRL_FUSED_THREADS", n)
        runs[n] = bcrl.train(cfg).metrics.drop(columns="wall_time_s")
    pd.testing.assert_frame_equal(runs["1"], runs["3"])
    alone = bcrl.train(cfg.replace(seeds=(2,))).metrics.drop(columns="wall_time_s")
    pd.testing.assert_frame_equal(
        runs["3"][runs["3"].seed == 2].reset_index(drop=True), alone.reset_index(drop=True)
    )
    monkeypatch.setenv("BCRL_FUSED_THREADS", "0")
    with pytest.raises(ConfigError, match="BCRL_FUSED_THREADS must be a positive integer"):
        fused.threads()


def test_whole_gaussian_runs_follow_the_jax_path_and_auto_takes_the_kernel():
    import bcrl

    cfg = TrainConfig(
        env="gymnax:Pendulum-v1", episodes=4, seeds=(0, 1), hidden=(32, 32), kernel="jax"
    )
    ref = bcrl.train(cfg)
    got = bcrl.train(cfg.replace(kernel="auto"))
    assert got.kernel == "fused" and ref.kernel == "jax"
    # fixed-length episodes whose sampled actions move with the parameters' last bits only
    np.testing.assert_allclose(got.metrics["return"], ref.metrics["return"], rtol=1e-4)
    np.testing.assert_allclose(got.metrics["value_loss"], ref.metrics["value_loss"], rtol=1e-3)


def test_the_cli_trains_with_the_fused_kernel(tmp_path):
    from bcrl.cli import main

    args = "train --env gymnax:CartPole-v1 --kernel fused --episodes 3 --hidden 16,16"
    assert main([*args.split(), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert main([*args.split(), "--granularity", "episode", "--out", str(tmp_path / "bad")]) == 2
    assert not (tmp_path / "bad").exists()


def test_the_library_is_rebuilt_when_its_compiler_flags_change(monkeypatch):
    """The cached library was named by the source and JAX version only: a change of FLAGS
    kept loading the library built with the old ones."""
    before = fused._library_path()
    monkeypatch.setattr(fused, "FLAGS", (*fused.FLAGS, "-funroll-loops"))
    assert fused._library_path() != before


def test_auto_is_the_default_and_takes_the_fused_kernel_where_it_applies(tmp_path, capsys):
    from bcrl.cli import main

    assert TrainConfig().kernel == "auto"
    algo = make_algorithm(TrainConfig(env="gymnax:CartPole-v1"), SPEC)
    assert (algo.kernel, algo.kernel_why) == ("fused", None)
    algo = make_algorithm(TrainConfig(env="gymnax:CartPole-v1", hidden=(8, 8, 8, 8)), SPEC)
    assert algo.kernel == "jax"
    assert algo.kernel_why == (
        "the fused kernel does not cover hidden [8, 8, 8, 8] (it takes 1-3 hidden layers)"
    )
    assert make_algorithm(TrainConfig(env="gymnax:CartPole-v1", kernel="jax"), SPEC).kernel == "jax"
    a2c = make_algorithm(TrainConfig(env="gymnax:CartPole-v1", algo="a2c", n_steps=1), SPEC)
    assert (a2c.kernel, a2c.kernel_why) == ("fused", None)
    a2c = make_algorithm(TrainConfig(env="gymnax:CartPole-v1", algo="a2c", num_envs=4), SPEC)
    assert a2c.kernel_why == "the fused kernel does not cover a2c with num-envs 4"
    # bcrl train says which, on its summary line (a refusal stays one line: nothing before it)
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert ", kernel fused" in capsys.readouterr().out
    assert main([*args, "--granularity", "episode", "--out", str(tmp_path / "b")]) == 0
    assert ", kernel jax (the fused kernel does not cover granularity 'episode'" in (
        capsys.readouterr().out
    )


def test_auto_without_a_compiler_is_the_jax_path_and_says_why(monkeypatch):
    def no_compiler():
        raise ConfigError("`kernel` fused needs a C++ compiler (g++ or $CXX); none found")

    monkeypatch.setattr(fused, "ensure_built", no_compiler)
    algo = make_algorithm(TrainConfig(env="gymnax:CartPole-v1"), SPEC)
    assert algo.kernel == "jax"
    assert algo.kernel_why == "the fused kernel needs a C++ compiler (g++ or $CXX); none found"
    with pytest.raises(ConfigError, match="needs a C\\+\\+ compiler"):
        make_algorithm(TrainConfig(env="gymnax:CartPole-v1", kernel="fused"), SPEC)


def test_stored_runs_keep_their_keys_under_the_new_default():
    from bcrl.io import store

    jax_path = TrainConfig(env="gymnax:CartPole-v1", kernel="jax")
    record = {k: v for k, v in jax_path.to_dict().items() if k != "kernel"}  # before kernels
    assert store.config_key(TrainConfig.from_dict(record)) == store.config_key(jax_path)
    auto = TrainConfig(env="gymnax:CartPole-v1")
    assert store.config_key(auto) != store.config_key(jax_path)  # numerics differ: own key
    # an algorithm with the JAX path only: the kernel cannot change its runs, nor its key
    ppo = TrainConfig(env="gymnax:CartPole-v1", algo="ppo")
    assert store.config_key(ppo) == store.config_key(ppo.replace(kernel="jax"))
    # A2C, on the kernel since it covers it: its stored (JAX-path) runs keep their key
    a2c = TrainConfig(env="gymnax:CartPole-v1", algo="a2c", kernel="jax")
    record = {k: v for k, v in a2c.to_dict().items() if k != "kernel"}
    assert store.config_key(TrainConfig.from_dict(record)) == store.config_key(a2c)
    assert store.config_key(a2c.replace(kernel="auto")) != store.config_key(a2c)


def test_every_committed_spec_pins_the_jax_path():
    from bcrl.experiments import spec

    for name in spec.FIGURES + spec.TUNED + spec.MECHANISM + spec.BEYOND:
        exp = spec.load(name)
        assert {c.kernel for c in exp.arms()} == {"jax"}, name


# stored JAX-path runs of the configurations the fused kernel now covers (mechanism switches,
# other depths): their first episodes, trained again on the kernel, are the stored ones
REPLAYED = [
    ("mechanism", "cartpole-reinforce-baseline-backward-step-lr0.0001-2cae0075b5"),  # 1x128
    ("mechanism", "cartpole-reinforce-baseline-backward-step-lr0.0001-31b2581a7a"),  # at start
    ("mechanism", "cartpole-reinforce-baseline-backward-step-lr0.0001-9679ae1592"),  # frozen
    ("reproduction", "cartpole-reinforce-baseline-backward-step-lr0.0001-ac43ce7518"),  # 3x256
    ("beyond", "cartpole-a2c-backward-step-lr0.0001-ae577b5008"),  # A2C, n_steps 1
    ("beyond", "cartpole-a2c-forward-step-lr0.0001-8c25d38efe"),  # A2C, n_steps 5
]


@pytest.mark.parametrize("store, folder", REPLAYED, ids=lambda x: x[-10:])
def test_the_kernel_replays_the_first_episodes_of_stored_jax_runs(store, folder):
    import json
    from pathlib import Path

    import pandas as pd

    import bcrl

    run = Path(__file__).resolve().parents[2] / "docs" / store / "runs" / folder / "seed_0"
    cfg = TrainConfig.from_dict(json.loads((run / "run.json").read_text())["config"])
    assert cfg.kernel == "jax"
    stored = pd.read_parquet(run / "metrics.parquet").iloc[:3]
    fresh = bcrl.train(cfg.replace(kernel="fused", seeds=(0,), episodes=3, eval_every=0))
    got = fresh.metrics
    np.testing.assert_array_equal(got["length"].to_numpy(), stored["length"].to_numpy())
    columns = [c for c in ("policy_loss", "value_loss", "policy_grad_norm") if c in stored]
    assert "value_loss" in columns  # the older stores kept no gradient norms
    for column in columns:
        np.testing.assert_allclose(got[column], stored[column], rtol=1e-3, err_msg=column)


def _lanes_run(monkeypatch, cfg, block):
    """A fused Gymnasium run with lane blocks of `block` episodes: its metrics, its final
    parameters, and the episodes its metric sink saw."""
    import bcrl
    from bcrl import episodes

    monkeypatch.setattr(episodes, "PIPELINE_EPISODES", block)
    seen = []
    r = bcrl.train(
        cfg, log=lambda seeds, first, cols: seen.extend(first + np.arange(len(cols["return"][0])))
    )
    return r.metrics.drop(columns="wall_time_s"), r.state.params, seen


@pytest.mark.parametrize(
    "case",
    [
        {"episodes": 7},
        {"episodes": 7, "algo": "a2c", "n_steps": 5},
        {"episodes": 30, "total_steps": 500},  # the budget runs out inside a block
        {"episodes": 30, "optimizer": "sgd", "lr": 1e9},  # every seed diverges inside a block
    ],
    ids=["plain", "a2c", "step-budget", "all-diverged"],
)
def test_gymnasium_lane_blocks_stop_and_compute_as_one_episode_at_a_time(monkeypatch, case):
    cfg = TrainConfig(
        env="LunarLander-v3", seeds=(0, 1, 2, 3), hidden=(16, 16), kernel="fused", **case
    )
    metrics, params, seen = _lanes_run(monkeypatch, cfg, 10)
    one_metrics, one_params, one_seen = _lanes_run(monkeypatch, cfg, 1)
    assert seen == one_seen  # the same episodes trained: the stop falls on the same one
    if cfg.episodes == 30:
        assert len(one_seen) < cfg.episodes  # the stop happened, and inside a 10-block
        assert len(one_seen) % 10 != 0
    pd.testing.assert_frame_equal(metrics, one_metrics)
    for a, b in zip(jax.tree.leaves(params), jax.tree.leaves(one_params), strict=True):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))


def test_gymnasium_seeds_in_two_halves_give_the_numbers_of_one_batch(monkeypatch):
    import bcrl
    from bcrl import episodes

    made = []
    real = episodes.GymnasiumRollout

    def counted(make_env, seeds, *a):
        made.append(list(seeds))
        return real(make_env, seeds, *a)

    monkeypatch.setattr(episodes, "GymnasiumRollout", counted)
    cfg = TrainConfig(
        env="LunarLander-v3", episodes=3, seeds=(0, 1, 2, 3, 4), hidden=(16, 16), kernel="fused"
    )
    split = bcrl.train(cfg).metrics  # 5 seeds: halves of 2 and 3, the first half's update
    assert made == [[0, 1], [2, 3, 4]]
    alone = bcrl.train(cfg.replace(seed_batch=1)).metrics  # overlapping the second's episodes
    cols = [c for c in split.columns if c != "wall_time_s"]
    pd.testing.assert_frame_equal(split[cols], alone[cols])
