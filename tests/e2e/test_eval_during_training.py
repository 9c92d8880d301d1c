"""Evaluation during training (#11): fixed evaluation episodes with the sampled and the
deterministic policy, stored beside the metrics, never changing what is trained."""

import numpy as np
import pandas as pd
import pytest

from bcrl import TrainConfig
from bcrl.cli import main
from bcrl.core.networks import numpy_forward
from bcrl.io import store
from bcrl.periodic_eval import EVAL_ENV_SEED, EVAL_STREAM
from bcrl.training import train


def _cfg(env, **kw):
    d = dict(env=env, algo="reinforce-baseline", episodes=12, seeds=(0, 1), lr=1e-3, hidden=(16,))
    return TrainConfig(**{**d, **kw})


@pytest.mark.parametrize("env", ["gymnax:CartPole-v1", "CartPole-v1"])
def test_training_is_bit_identical_with_evaluation_on(env):
    plain = train(_cfg(env, episodes_per_call=12))
    evaluated = train(_cfg(env, episodes_per_call=12, eval_every=4, eval_episodes=3))
    assert plain.evaluations is None
    pd.testing.assert_frame_equal(
        plain.metrics.drop(columns="wall_time_s"), evaluated.metrics.drop(columns="wall_time_s")
    )
    ev = evaluated.evaluations
    # every 4 episodes, each seed, both modes
    assert sorted(set(ev.episode)) == [4, 8, 12] and len(ev) == 3 * 2 * 2
    assert set(ev["mode"]) == {"sampled", "deterministic"}
    assert (ev["min"] <= ev["mean"]).all() and (ev["mean"] <= ev["max"]).all()


def _seed_params(state, j):
    import jax

    return jax.tree.map(lambda x: np.asarray(x[j : j + 1]), state.params["policy"])


def test_gymnasium_evaluation_matches_a_hand_run_of_the_final_policy():
    import gymnasium as gym

    from bcrl.core.policies import Categorical

    m = 3
    r = train(_cfg("CartPole-v1", eval_every=12, eval_episodes=m))
    for j, seed in enumerate((0, 1)):
        params = _seed_params(r.state, j)
        for mode in ("sampled", "deterministic"):
            returns = []
            for k in range(m):  # evaluation episode k: env seed and action stream EVAL_ENV_SEED-k
                env = gym.make("CartPole-v1")
                rng = np.random.default_rng(EVAL_ENV_SEED - k)
                obs, _ = env.reset(seed=EVAL_ENV_SEED - k)
                total, done = 0.0, False
                while not done:
                    z = numpy_forward(params, np.asarray(obs, np.float32)[None], "relu")
                    a = (
                        z.argmax(1)[0]
                        if mode == "deterministic"
                        else Categorical(2).np_sample([rng], z)[0]
                    )
                    obs, rew, term, trunc, _ = env.step(int(a))
                    total, done = total + rew, term or trunc
                returns.append(total)
            ev = r.evaluations
            row = ev[(ev.seed == seed) & (ev["mode"] == mode) & (ev.episode == 12)]
            assert len(row) == 1
            np.testing.assert_allclose(
                row[["mean", "min", "max"]].to_numpy()[0],
                [np.mean(returns), min(returns), max(returns)],
            )


def test_gymnax_deterministic_evaluation_matches_a_hand_run():
    import jax
    import jax.numpy as jnp

    from bcrl import envs

    m = 2
    r = train(_cfg("gymnax:CartPole-v1", eval_every=12, eval_episodes=m, episodes_per_call=12))
    env, env_params = envs.make_gymnax(envs.resolve("gymnax:CartPole-v1"))
    for j, seed in enumerate((0, 1)):
        params = _seed_params(r.state, j)
        lengths = []
        for k in range(m):
            k_reset, k_run = jax.random.split(
                jax.random.fold_in(jax.random.PRNGKey(EVAL_STREAM), k)
            )
            obs, st = env.reset_env(k_reset, env_params)
            t, done = 0, False
            while not done:
                a = int(numpy_forward(params, np.asarray(obs, np.float32)[None], "relu").argmax())
                k_env = jax.random.split(jax.random.fold_in(k_run, t))[1]
                obs, st, _, term, _ = env.step_env(k_env, st, jnp.int32(a), env_params)
                t += 1
                done = bool(term) or bool(env.is_truncated(st, env_params))
            lengths.append(t)  # CartPole pays 1 per step: the return is the length
        ev = r.evaluations
        row = ev[(ev.seed == seed) & (ev["mode"] == "deterministic")]
        np.testing.assert_allclose(row[["mean", "length"]].to_numpy()[0], [np.mean(lengths)] * 2)


def test_a_dropped_seed_keeps_no_evaluation_after_its_last_episode():
    from bcrl.periodic_eval import Evaluator

    e = Evaluator(_cfg("CartPole-v1", eval_every=2), None, None)
    e.rows = [
        {
            "seed": s,
            "episode": k,
            "mode": "sampled",
            "mean": 1.0,
            "std": 0.0,
            "min": 1.0,
            "max": 1.0,
            "length": 1.0,
        }
        for s in (0, 1)
        for k in (2, 4)
    ]
    f = e.frame({0: 4, 1: 3})  # seed 1 diverged at its third episode
    assert list(zip(f.seed, f.episode, strict=True)) == [(0, 2), (0, 4), (1, 2)]


def test_the_run_store_keeps_and_verifies_evaluations(tmp_path):
    from bcrl.experiments import runner

    cfg = _cfg("gymnax:CartPole-v1", eval_every=6, eval_episodes=2, seeds=(0,))
    runner.run_config(tmp_path, cfg, [0, 1])
    ev = store.read_evaluations(tmp_path, cfg, 1)
    assert list(ev.episode) == [6, 6, 12, 12] and set(ev.seed) == {1}
    # the store key of a config without evaluation is unchanged by the new fields
    assert "eval_every" not in store.config_key(cfg.replace(eval_every=0))
    assert store.config_key(cfg) != store.config_key(cfg.replace(eval_every=0))
    # a damaged eval.parquet fails verification: the run is quarantined and counts as missing
    path = store.seed_dir(tmp_path, cfg, 1) / store.EVAL
    path.write_bytes(path.read_bytes()[:-10] + b"0123456789")
    assert store.read_run(tmp_path, cfg, 1) is None
    assert (tmp_path / store.QUARANTINE).is_dir()
    assert store.read_run(tmp_path, cfg, 0) is not None


def test_cli_writes_eval_parquet_and_tensorboard_eval_tags(tmp_path):
    from conftest import read_scalars

    out = tmp_path / "run"
    args = [
        "train",
        "--env",
        "gymnax:CartPole-v1",
        "--episodes",
        "10",
        "--seeds",
        "0",
        "--hidden",
        "16",
        "--eval-every",
        "5",
        "--eval-episodes",
        "2",
        "--out",
        str(out),
        "--tensorboard",
        str(tmp_path / "tb"),
        "--no-progress",
    ]
    assert main(args) == 0
    ev = pd.read_parquet(out / "eval.parquet")
    assert list(ev.columns) == ["seed", "episode", "mode", "mean", "std", "min", "max", "length"]
    scalars = read_scalars(tmp_path / "tb" / "seed_0")
    got = [v for _, v in scalars["eval/deterministic/return_mean"]]
    np.testing.assert_allclose(got, ev[ev["mode"] == "deterministic"]["mean"], rtol=1e-6)
    steps = pd.read_parquet(out / "metrics.parquet")["env_steps"]
    # at the env steps trained when each evaluation ran: after episodes 5 and 10
    assert [s for s, _ in scalars["eval/sampled/length"]] == [steps[4], steps[9]]


@pytest.mark.parametrize("bad, allowed", [("-1", "integer in [0, "), ("x", "")])
def test_bad_evaluation_options_are_refused_before_training(tmp_path, capsys, bad, allowed):
    out = tmp_path / "run"
    try:
        code = main(["train", "--eval-every", bad, "--out", str(out), "--no-progress"])
    except SystemExit as e:  # argparse's own type check
        code = e.code
    assert code == 2
    err = capsys.readouterr().err
    assert "eval" in err and allowed in err and len(err.strip().splitlines()) <= 2
    assert not out.exists()


def test_plot_and_export_read_the_evaluations_of_a_store(tmp_path, capsys):
    from bcrl.experiments import runner

    for order in ("forward", "backward"):
        cfg = _cfg("gymnax:CartPole-v1", order=order, eval_every=6, eval_episodes=2)
        runner.run_config(tmp_path, cfg, [0, 1])
    png = tmp_path / "eval.png"
    args = ["plot", str(tmp_path), "--eval", "deterministic", "--group-by", "order"]
    assert main([*args, "--out", str(png)]) == 0 and png.stat().st_size > 0
    out = tmp_path / "eval.csv"
    assert main(["export", str(tmp_path), "--table", "eval", "--out", str(out)]) == 0
    table = pd.read_csv(out)
    # 2 orders x 2 seeds x 2 evaluation points x 2 modes
    assert len(table) == 16 and set(table["order"]) == {"forward", "backward"}
    assert main(["plot", str(tmp_path), "--eval", "greedy", "--out", str(png)]) == 2
    assert "allowed: sampled, deterministic" in capsys.readouterr().err


def test_plot_eval_of_a_run_without_evaluations_says_how_to_get_them(tmp_path, capsys):
    out = tmp_path / "run"
    assert (
        main(
            [
                "train",
                "--env",
                "gymnax:CartPole-v1",
                "--episodes",
                "3",
                "--hidden",
                "8",
                "--out",
                str(out),
                "--no-progress",
            ]
        )
        == 0
    )
    assert main(["plot", str(out), "--eval", "sampled", "--out", str(tmp_path / "x.png")]) == 2
    assert "--eval-every N" in capsys.readouterr().err


def test_a_report_scores_evaluated_runs_on_their_final_evaluation(tmp_path):
    from bcrl import stats
    from bcrl.experiments import spec
    from conftest import SMALL

    path = tmp_path / "small.toml"
    path.write_text(
        SMALL.replace("hidden = [8]", "hidden = [8]\neval_every = 3\neval_episodes = 2")
    )
    out = tmp_path / "store"
    assert (
        main(["reproduce", str(path), "--num-seeds", "3", "--out", str(out), "--no-progress"]) == 0
    )
    text = (out / "report.md").read_text()
    assert "final evaluation, deterministic, IQM [95% CI] |" in text
    cfg = spec.load(str(path)).panels[0].runs[1].config  # backward
    finals = []
    for s in range(3):
        ev = store.read_evaluations(out, cfg, s)
        det = ev[ev["mode"] == "deterministic"]
        finals.append(det[det.episode == det.episode.max()]["mean"].item())
    p, lo, hi = stats.iqm_ci(np.array(finals))
    row = next(r for r in text.splitlines() if r.startswith("| backward |"))
    assert row.endswith(f" {p:.1f} [{lo:.1f}, {hi:.1f}] |")
