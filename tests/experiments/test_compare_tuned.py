"""`bcrl compare` as a generated spec through the runner: --tune tunes every arm on its own
(tuning seeds, grid, extension, near-ties) and evaluates it at its rate; the folder is a run
store that resumes, trains nothing twice, and reads back as data (`bcrl.compare`)."""

import os
import signal
import subprocess
import sys
import time
import tomllib

import pandas as pd
import pytest

import bcrl
from bcrl.cli import main
from bcrl.experiments import comparison
from bcrl.io import store

TINY = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=5, seeds=(0, 1))


@pytest.fixture(scope="module")
def tuned(tmp_path_factory):
    out = tmp_path_factory.mktemp("cmp") / "c"
    first = bcrl.compare(TINY, out, tune=True, tune_lrs=[1e-4, 1e-3], tune_seeds=[100, 101],
                         tune_extend=0)  # fmt: skip
    again = bcrl.compare(TINY, out, tune=True, tune_lrs=[1e-4, 1e-3], tune_seeds=[100, 101],
                         tune_extend=0)  # fmt: skip
    return out, first, again


def test_every_arm_is_tuned_on_the_tuning_seeds_and_evaluated_at_its_rate(tuned):
    out, first, _ = tuned
    t = first.tuning
    arms = ["forward", "backward", "random", comparison.REFERENCE]
    assert list(dict.fromkeys(t.arm)) == arms and set(t.lr) == {1e-4, 1e-3}
    assert t.groupby("arm").chosen.sum().tolist() == [1, 1, 1, 1]  # one rate per arm
    chosen = t[t.chosen].set_index("arm").lr
    # each arm was evaluated at its own chosen rate, on the evaluation seeds only
    assert first.arms.set_index("arm").lr.to_dict() == chosen.to_dict()
    assert first.arms.seeds.tolist() == [2, 2, 2, 2]
    for arm, lr in chosen.items():
        granularity = "episode" if arm == comparison.REFERENCE else "step"
        order = "forward" if arm == comparison.REFERENCE else arm
        (folder,) = (out / "runs").glob(f"*-{order}-{granularity}-lr{lr:g}-*")
        assert sorted(p.name for p in folder.glob("seed_*")) == [
            "seed_0", "seed_1", "seed_100", "seed_101"
        ]  # fmt: skip


def test_the_tables_come_back_as_data_and_as_printed_lines(tuned):
    out, first, _ = tuned
    v = first.verdicts
    assert v.other.tolist() == ["forward", "random", comparison.REFERENCE]
    assert (v.verdict == "2 seeds: too few for a verdict").all()  # no verdict from 2 seeds
    assert {"bca_lo", "bca_hi", "p_improvement", "near_tie"} <= set(v.columns)
    text = "\n".join(first.lines)
    assert text.startswith("tuning: each arm at every rate on tuning seeds 100, 101")
    assert "backward - forward: mean return" in text and "one step per episode" in text
    # the report's effect-by-rate headlines, on the tuning seeds (every grid rate is there)
    effect = [line for line in first.lines if line.startswith("effect by rate")]
    assert [line.split(":")[0] for line in effect] == [
        "effect by rate (tuning seeds 100, 101), backward - forward",
        "effect by rate (tuning seeds 100, 101), backward - random",
    ]  # fmt: skip
    assert all("mean return" in line for line in effect)
    assert first.figure == out / "compare.png" and first.figure.stat().st_size > 10_000
    assert (out / "compare-tuning.png").is_file() and first.report == out / "report.md"
    # the folder is a store `bcrl report` reads: the same comparison family in its report
    assert "backward vs one step per episode" in first.report.read_text()


def test_a_second_call_trains_nothing_and_gives_the_same_tables(tuned):
    _, first, again = tuned
    # tuning 4 arms x 2 rates x 2 seeds, evaluation 4 arms x 2 seeds, and each near-tie's
    # runner-up on the evaluation seeds
    ties = first.tuning.groupby("arm").near_tie_with.first().notna().sum()
    assert first.runs_trained == 4 * 2 * 2 + 4 * 2 + ties * 2 and again.runs_trained == 0
    pd.testing.assert_frame_equal(first.verdicts, again.verdicts)
    pd.testing.assert_frame_equal(first.tuning, again.tuning)
    assert first.lines[:-1] == again.lines[:-1]  # all but the wall times line


def test_the_kept_spec_reads_back_as_the_same_arms(tuned):
    out, _, _ = tuned
    from bcrl.experiments import spec

    exp = spec.load(str(out / "specs" / "compare.toml"))
    assert exp.tune.lrs == (1e-4, 1e-3) and exp.tune.seeds == (100, 101)
    (panel,) = exp.panels
    assert [r.config.order for r in panel.runs] == ["forward", "backward", "random"]
    assert all(r.config.hidden == (8,) and r.config.episodes == 5 for r in panel.runs)
    assert panel.reference[0].config.granularity == "episode"


def test_the_default_grid_is_the_1_3_10_ladder_around_the_rate():
    assert comparison.default_grid(1e-4) == (3e-5, 1e-4, 3e-4)
    assert comparison.default_grid(3e-3) == (1e-3, 3e-3, 1e-2)


def test_plain_compare_with_a_reference_rate_compares_with_the_standard_update(tmp_path):
    got = bcrl.compare(TINY, tmp_path / "c", lr={"forward": 1e-4, "backward": 3e-4},
                       reference_lr=1e-3)  # fmt: skip
    assert got.tuning is None
    assert got.arms.set_index("arm").lr.to_dict() == {
        "forward": 1e-4, "backward": 3e-4, comparison.REFERENCE: 1e-3
    }  # fmt: skip
    assert got.verdicts.other.tolist() == ["forward", comparison.REFERENCE]


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--tune", "--lr", "forward=1e-4,backward=1e-4"], "drop the per-order --lr"),
        (["--tune", "--value-lr", "1e-3"], "drop --value-lr"),
        (["--tune", "--reference-lr", "1e-3"], "tunes the reference's rate too"),
        (["--tune", "--seeds", "100-101"], "are also tuning seeds"),
        (["--tune", "--tune-lrs", "1e-4,abc"], "--tune-lrs takes positive rates"),
        (["--tune", "--tune-lrs", "1e-4,-1"], "--tune-lrs takes positive rates"),
        (["--tune", "--tune-extend", "9"], "extend must be an integer in [0, 4]"),
        (["--tune", "--tune-seeds", "x"], "seeds"),
        (["--tune-lrs", "1e-4"], "add --tune"),
        (["--no-reference", "--orders", "forward,forward"], "names an order twice"),
        (["--workers", "0"], "--workers must be at least 1"),
    ],
)
def test_bad_compare_input_is_one_line_before_any_folder(extra, message, tmp_path, capsys):
    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    assert main([*args, *extra, "--out", str(tmp_path / "o"), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "o").exists()


def test_a_folder_holds_one_comparison(tmp_path, capsys):
    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    out = ["--out", str(tmp_path / "o"), "--no-progress"]
    assert main([*args, *out]) == 0
    kept = (tmp_path / "o" / "specs" / "compare.toml").read_text()
    assert main([*args, "--lr", "3e-4", *out]) == 2
    assert "holds another comparison" in capsys.readouterr().err
    assert (tmp_path / "o" / "specs" / "compare.toml").read_text() == kept
    assert tomllib.loads(kept)["panels"][0]["runs"][0]["lr"] == 1e-4


def _stored(out):
    """(config key, seed) -> metrics of every finished run of a store."""
    got = {}
    for rec in sorted((out / store.RUNS).glob("*/seed_*/run.json")):
        got[(rec.parent.parent.name, rec.parent.name)] = pd.read_parquet(
            rec.parent / "metrics.parquet"
        )
    return got


@pytest.mark.slow
def test_a_tuned_compare_killed_midway_resumes_to_the_uninterrupted_store(tmp_path):
    argv = [sys.executable, "-m", "bcrl", "compare", "--env", "gymnax:CartPole-v1",
            "--hidden", "8", "--episodes", "8", "--seeds", "0-1", "--tune",
            "--tune-lrs", "1e-4,1e-3", "--tune-seeds", "100-101", "--tune-extend", "1",
            "--seed-batch", "1", "--no-progress", "--out"]  # fmt: skip
    killed, whole = tmp_path / "killed", tmp_path / "whole"
    p = subprocess.Popen([*argv, str(killed)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 300
    while time.time() < deadline and p.poll() is None:
        if len(list(killed.glob("runs/*/seed_*/run.json"))) >= 3:
            break
        time.sleep(0.05)
    assert p.poll() is None, "the comparison ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert subprocess.run([*argv, str(killed)], capture_output=True).returncode == 0
    assert subprocess.run([*argv, str(whole)], capture_output=True).returncode == 0
    a, b = _stored(killed), _stored(whole)
    assert a.keys() == b.keys() and len(a) >= 4 * 2 * 2 + 4 * 2
    for k in a:  # everything but the clock
        pd.testing.assert_frame_equal(
            a[k].drop(columns="wall_time_s"), b[k].drop(columns="wall_time_s")
        )
    reports = [
        [
            x
            for x in (d / "report.md").read_text().replace(str(d), "X").splitlines()
            if " s " not in x
        ]
        for d in (killed, whole)
    ]  # the same report but for the seconds the runs took
    assert reports[0] == reports[1]


def test_a_step_budget_ends_each_seed_with_the_episode_that_reaches_it():
    cfg = TINY.replace(episodes=40, lr=1e-3, episodes_per_call=7)
    whole = bcrl.train(cfg, progress=False).metrics
    cut = bcrl.train(cfg.replace(total_steps=300), progress=False).metrics
    for seed in cfg.seeds:
        w, c = whole[whole.seed == seed], cut[cut.seed == seed]
        steps = c.env_steps.to_numpy()
        assert steps[-1] >= 300 and (len(steps) == 1 or steps[-2] < 300)
        # the same episodes as the run without a step budget, up to the one that reaches it
        pd.testing.assert_frame_equal(
            c.drop(columns="wall_time_s").reset_index(drop=True),
            w.drop(columns="wall_time_s").iloc[: len(c)].reset_index(drop=True),
        )
    assert bcrl.TrainConfig().key_fields() == bcrl.TrainConfig(total_steps=None).key_fields()
    assert "total_steps" not in bcrl.TrainConfig().key_fields()  # stored runs keep their keys


@pytest.mark.parametrize("bad", ["0", "-5", "1.5", "x"])
def test_a_bad_step_budget_is_refused_before_any_folder(bad, tmp_path, capsys):
    args = ["train", "--env", "gymnax:CartPole-v1", "--total-steps", bad]
    try:
        rc = main([*args, "--out", str(tmp_path / "o")])
    except SystemExit as e:  # argparse's own refusal of a non-integer
        rc = e.code
    assert rc == 2
    assert "total-steps" in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_your_own_gymnasium_env_instance_is_compared_as_it_is(tmp_path):
    import gymnasium as gym

    class Hallway(gym.Env):
        """Three steps to the end; reward 1 per step."""

        observation_space = gym.spaces.Box(-1.0, 1.0, (2,))
        action_space = gym.spaces.Discrete(2)

        def reset(self, *, seed=None, options=None):
            super().reset(seed=seed)
            self.t = 0
            return self.observation_space.sample() * 0, {}

        def step(self, action):
            self.t += 1
            return self.observation_space.sample() * 0, 1.0, self.t >= 3, False, {}

    env = gym.wrappers.TimeLimit(Hallway(), 10)
    got = bcrl.compare(bcrl.TrainConfig(hidden=(8,), episodes=3, seeds=(0, 1)), tmp_path, env=env)
    assert got.arms.arm.tolist() == ["forward", "backward"]
    assert "Hallway-v0" in (tmp_path / "specs" / "compare.toml").read_text()
    with pytest.raises(bcrl.ConfigError, match="workers > 1"):
        bcrl.compare(bcrl.TrainConfig(episodes=3), tmp_path / "x", env=env, workers=2)


def test_with_a_step_budget_train_prints_steps_to_solve(tmp_path, capsys):
    args = ["train", "--env", "gymnax:CartPole-v1", "--hidden", "8", "--episodes", "50"]
    assert main([*args, "--total-steps", "400", "--out", str(tmp_path / "o"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "env-steps-to-solve" in out and "counts at the budget (400 env steps)" in out


def test_specs_and_sweeps_take_a_step_budget():
    from bcrl.experiments import spec

    doc = {"name": "s", "env": "gymnax:CartPole-v1", "defaults": {"total_steps": 5000},
           "panels": [{"id": "a", "runs": [{"order": "backward"}]}]}  # fmt: skip
    (run,) = spec.parse(doc, "s.toml").panels[0].runs
    assert run.config.total_steps == 5000
    with pytest.raises(bcrl.ConfigError, match="total-steps must be an integer"):
        spec.parse({**doc, "defaults": {"total_steps": 0}}, "s.toml")


@pytest.mark.parametrize(
    "kw",
    [
        dict(tune=True, tune_lrs=[1e-4, 1e-3], tune_seeds=[100, 101]),
        dict(orders=["forward", "backward"], lr={"forward": 3e-5, "backward": 1e-4},
             reference_lr=1e-3),
        dict(orders=["backward", "random"], lr=1e-4, value_lr=3e-4),
    ],
)  # fmt: skip
def test_the_spec_is_built_once_and_its_kept_text_reads_back_as_the_same_experiment(kw):
    """`plan` builds the Experiment from the document and writes the document's TOML once
    (#45 item 1); the text the store keeps, read back, is that same Experiment."""
    from bcrl.experiments import spec

    exp, text = comparison.plan(comparison.ComparisonRequest(TINY, **kw))
    assert spec.parse(tomllib.loads(text), "compare.toml") == exp
