"""Loggers together (#23 item 4): TensorBoard, W&B and a CSV log in one run, `bcrl export` of a
train folder, and refused commands that leave nothing behind."""

import json

import numpy as np
import pandas as pd
import pytest

from bcrl.cli import main
from conftest import read_scalars

TRAIN = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "4", "--hidden", "8"]


def _csv_returns(path) -> dict[int, list[float]]:
    log = pd.read_csv(path)
    assert list(log.columns) == ["seed", "episode", "env_steps", "metric", "value"]
    ret = log[log.metric == "episode/return"].sort_values(["seed", "episode"])
    return {int(s): g.value.tolist() for s, g in ret.groupby("seed")}


@pytest.fixture(scope="module")
def logged(tmp_path_factory):
    root = tmp_path_factory.mktemp("logged")
    args = [*TRAIN, "--seeds", "0-1", "--out", str(root / "run"), "--no-progress"]
    args += ["--tensorboard", str(root / "tb"), "--csv", str(root / "log" / "train.csv")]
    assert main(args) == 0
    return root


def test_tensorboard_and_csv_log_the_same_points_in_one_run(logged):
    m = pd.read_parquet(logged / "run" / "metrics.parquet")
    csv = _csv_returns(logged / "log" / "train.csv")
    for seed in (0, 1):
        rows = m[m.seed == seed].sort_values("episode")
        stored = rows["return"].tolist()
        scalars = read_scalars(logged / "tb" / f"seed_{seed}")
        tb = [v for _, v in scalars["episode/return"]]
        np.testing.assert_allclose(csv[seed], stored, rtol=0)  # repr(float): exact
        np.testing.assert_allclose(tb, stored, rtol=1e-6)
        # the x-axis is env steps, as SB3's and CleanRL's; the episode rides beside it
        assert [s for s, _ in scalars["episode/return"]] == rows["env_steps"].tolist()
        assert [v for _, v in scalars["episode/index"]] == rows["episode"].tolist()
    log = pd.read_csv(logged / "log" / "train.csv")
    assert {"loss/policy", "loss/value", "grad_norm/policy"} <= set(log.metric)
    assert not log.duplicated(["seed", "episode", "metric"]).any()


def test_export_reads_a_train_folder_as_it_reads_a_store(logged, tmp_path, capsys):
    out = tmp_path / "x.csv"
    assert main(["export", str(logged / "run"), "--out", str(out)]) == 0
    table = pd.read_csv(out)
    m = pd.read_parquet(logged / "run" / "metrics.parquet")
    assert len(table) == len(m) and table.config.nunique() == 1
    assert {"config", "seed", "episode", "return", "status"} <= set(table.columns)
    assert set(table.status) == {"done"}
    np.testing.assert_array_equal(table["return"], m["return"])
    # no evaluation rows in this folder: one line, exit 2
    assert main(["export", str(logged / "run"), "--out", str(out), "--table", "eval"]) == 2
    assert "eval.parquet" in capsys.readouterr().err


def test_export_of_a_damaged_or_foreign_folder_is_refused(logged, tmp_path, capsys):
    import shutil

    run = tmp_path / "run"
    shutil.copytree(logged / "run", run)
    (run / "config.json").write_text(json.dumps({"config": {"algo": "nope"}}))
    assert main(["export", str(run), "--out", str(tmp_path / "x.csv")]) == 2
    assert "config.json is unsealed" in capsys.readouterr().err  # an edited record
    (run / "config.json").write_text("{")
    assert main(["export", str(run), "--out", str(tmp_path / "x.csv")]) == 2
    assert "config.json is missing or unreadable" in capsys.readouterr().err
    assert main(["export", str(tmp_path / "empty"), "--out", str(tmp_path / "x.csv")]) == 2
    assert "neither a run store" in capsys.readouterr().err
    assert not (tmp_path / "x.csv").exists()


@pytest.mark.parametrize(
    "bad",
    [
        ["--csv", "log/train.txt"],  # not a .csv
        ["--save-every", "2"],  # needs --save
        ["--episodes", "0"],
        ["--wandb", "p", "--checkpoint-every", "0"],
    ],
)
def test_a_refused_command_with_loggers_leaves_no_folder(tmp_path, monkeypatch, capsys, bad):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("WANDB_MODE", "offline")
    args = [*TRAIN, "--out", "cp", "--tensorboard", "tb", "--csv", "log/train.csv", *bad]
    assert main(args) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_the_csv_sink_appends_on_resume_and_starts_afresh_otherwise(tmp_path):
    from bcrl.io.loggers import TAGS, CsvSink

    path = tmp_path / "log.csv"
    cols = {c: np.array([[1.0, 2.0]]) for c in TAGS} | {"diverged": np.array([[0, 0]])}
    for append, rows in ((False, 2), (True, 4), (False, 2)):
        sink = CsvSink(path, append=append)
        sink((0,), 0, cols)
        sink.close()
        assert len(pd.read_csv(path).query("metric == 'episode/return'")) == rows


@pytest.mark.slow
def test_tensorboard_wandb_and_csv_together(tmp_path, monkeypatch):
    # W&B's own offline files are checked in test_commands_at_first_use; here a stand-in for
    # wandb.init records what the W&B sink logs, since wandb keeps its directory across tests
    # in a process
    wandb = pytest.importorskip("wandb")
    logged: dict = {}

    class Run:
        def __init__(self, name):
            self.name = name

        def log(self, values, step):
            logged.setdefault(self.name, []).append(step)

        def finish(self):
            pass

    monkeypatch.setattr(wandb, "init", lambda **kw: Run(kw["name"]))
    monkeypatch.setenv("WANDB_MODE", "offline")
    args = [*TRAIN, "--seeds", "0-1", "--out", str(tmp_path / "o"), "--no-progress"]
    args += ["--tensorboard", str(tmp_path / "tb"), "--wandb", "bcrl-test"]
    assert main([*args, "--csv", str(tmp_path / "train.csv")]) == 0
    m = pd.read_parquet(tmp_path / "o" / "metrics.parquet")
    assert {k: sorted(set(v)) for k, v in logged.items()} == {
        f"seed_{s}": m[m.seed == s]["env_steps"].tolist() for s in (0, 1)
    }
    assert {p.name for p in (tmp_path / "tb").iterdir()} == {"seed_0", "seed_1"}
    assert set(_csv_returns(tmp_path / "train.csv")) == {0, 1}


def test_export_of_a_store_with_an_arm_missing_a_metric_warns_nothing(tmp_path):
    """docs/demo's standard-update arm has no per-step gradient norms: pandas warned that such
    empty columns would soon set the dtype (a FutureWarning leaking to every export)."""
    import warnings
    from pathlib import Path

    import pandas as pd

    from bcrl.analysis.store_runs import long_table

    demo = Path(__file__).resolve().parents[2] / "docs" / "demo"
    with warnings.catch_warnings():
        warnings.simplefilter("error", FutureWarning)
        table = long_table(demo)
    assert len(table) == 20 * 1000 and table["value_loss"].dtype.kind == "f"
    assert list(table.columns[:2]) == ["config", "granularity"]
    assert isinstance(table, pd.DataFrame)


def test_a_step_budget_run_logs_no_episode_past_a_seeds_budget(tmp_path):
    """The metrics end each seed at the round that spends its budget while its batch trains
    on; the loggers end there too (the block's later rows, once played and thrown away, are
    now not even played)."""
    out, log = tmp_path / "run", tmp_path / "train.csv"
    args = [*TRAIN[:3], "--hidden", "8", "--episodes", "60", "--total-steps", "150",
            "--seeds", "0-2", "--num-envs", "2", "--algo", "a2c", "--episodes-per-call", "30",
            "--out", str(out), "--csv", str(log), "--no-progress"]  # fmt: skip
    assert main(args) == 0
    m = pd.read_parquet(out / "metrics.parquet")
    logged = pd.read_csv(log).query("metric == 'episode/return'")
    for seed in (0, 1, 2):
        mine = logged[logged.seed == seed].sort_values("episode")
        rows = m[m.seed == seed]
        assert mine.episode.tolist() == rows.episode.tolist()
        assert mine.env_steps.tolist() == rows.env_steps.tolist()
        np.testing.assert_array_equal(mine.value, rows["return"])


def test_a_csv_log_begun_before_env_steps_goes_on_in_its_own_columns(tmp_path):
    from bcrl.io.loggers import TAGS, CsvSink

    path = tmp_path / "log.csv"
    path.write_text("seed,episode,metric,value\n0,0,episode/return,1.0\n")
    cols = {c: np.array([[1.0, 2.0]]) for c in TAGS} | {"diverged": np.array([[0, 0]])}
    sink = CsvSink(path, append=True)
    sink((0,), 1, cols | {"env_steps": np.array([[5.0, 9.0]])})
    sink.close()
    log = pd.read_csv(path)
    assert list(log.columns) == ["seed", "episode", "metric", "value"]
    assert log.query("metric == 'episode/return'").episode.tolist() == [0, 1, 2]


def test_env_steps_go_on_where_a_resumed_run_left_them(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = [*TRAIN[:3], "--hidden", "8", "--seeds", "0-1", "--checkpoint-every", "2",
            "--out", "run", "--csv", "log.csv", "--no-progress"]  # fmt: skip
    assert main([*args, "--episodes", "4"]) == 0
    assert main([*args, "--episodes", "8", "--resume"]) == 0  # extended from its checkpoint
    m = pd.read_parquet("run/metrics.parquet")
    log = pd.read_csv("log.csv").query("metric == 'episode/return'")
    for seed in (0, 1):
        mine = log[log.seed == seed].sort_values("episode")
        assert mine.env_steps.tolist() == m[m.seed == seed].env_steps.tolist()
        assert mine.episode.tolist() == list(range(8))


def test_every_tag_has_its_peer_names_in_the_agents_guide():
    from pathlib import Path

    from bcrl.io import loggers

    assert set(loggers.TAGS.values()) | {loggers.EPISODE_TAG} <= set(loggers.PEER_NAMES)
    guide = Path(__file__).resolve().parents[2] / "docs" / "guide" / "agents.md"
    assert "\n".join(loggers.peer_names_table()) in guide.read_text()
