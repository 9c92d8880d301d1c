"""The commands as a newcomer first uses them (#14): help that answers, one meaning of the
seed options, summaries without None, Ctrl-C with one line, agents saved from the API, and
report, plot and export on a sweep store."""

import signal
import subprocess
import sys
import time

import pytest

import bcrl
from bcrl.cli import build_parser, main


def test_every_option_has_help_and_shows_its_default():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.dest == "help" or action.help == "==SUPPRESS==":
                continue
            assert action.help, f"{name} {action.option_strings or action.dest} has no help"
        text = p.format_help()
        if name in ("train", "compare"):
            for default in (
                "(default: CartPole-v1)",
                "(default: reinforce-baseline)",
                "0.0001",
                "(default: 500)",
                "(default: 0)",
            ):
                assert default in text, (name, default)


def test_version_and_bare_bcrl(capsys):
    assert main(["--version"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("bcrl 0.2.0 (commit ") and "jax 0.10.2" in out and "gymnax" in out
    assert main([]) == 0
    out = capsys.readouterr().out
    for command in (
        "train",
        "evaluate",
        "render",
        "plot",
        "compare",
        "reproduce",
        "sweep",
        "report",
    ):
        assert f"  {command} " in out


def test_seed_options_mean_the_same_everywhere(tmp_path, capsys):
    from bcrl.cli import _seed_list, _train_seeds

    p = build_parser()
    train = lambda *a: _train_seeds(p.parse_args(["train", "--out", "o", *a]))  # noqa: E731
    repro = lambda *a: _seed_list(p.parse_args(["reproduce", "fig2", "--out", "o", *a]), ())  # noqa: E731
    assert train("--seeds", "3") == (3,) and train("--seeds", "0-2") == (0, 1, 2)
    assert train("--num-seeds", "3") == (0, 1, 2) == repro("--num-seeds", "3")
    assert repro("--seeds", "0,4,7") == (0, 4, 7)
    capsys.readouterr()
    assert repro("--seeds", "3") == (0, 1, 2)  # the old count form still works, with a notice
    assert "read as a count" in capsys.readouterr().err
    with pytest.raises(bcrl.ConfigError, match="not both"):
        repro("--seeds", "0-2", "--num-seeds", "3")


def test_evaluate_takes_agent_seed_and_the_old_names_with_a_notice(capsys):
    from bcrl.cli import _agent_seeds

    p = build_parser()
    parse = lambda *a: _agent_seeds(p.parse_args(["evaluate", "d", *a]))  # noqa: E731
    assert parse("--agent-seed", "2", "--seed", "5") == (2, 5)
    assert parse() == (None, 0)
    assert capsys.readouterr().err == ""
    assert parse("--seed", "1", "--eval-seed", "7") == (1, 7)  # the old pair, as before
    assert "--eval-seed is now --seed" in capsys.readouterr().err
    assert parse("--seed", "1") == (None, 1)
    # no multi-seed agent in 'd' saved seed 1: nothing to mix up, so no notice (#25); the
    # notice where it applies: test_messages_resume_and_envs
    assert "use --agent-seed" not in capsys.readouterr().err


def test_a_summary_without_a_threshold_prints_no_none(tmp_path, capsys):
    out = tmp_path / "o"
    args = ["train", "--env", "gymnax:Pendulum-v1", "--episodes", "2", "--hidden", "8"]
    assert main([*args, "--out", str(out), "--no-progress", "--num-seeds", "2"]) == 0
    text = capsys.readouterr().out
    assert "None" not in text and "mean return" in text
    # no env threshold: no 'solved' column and no '0/2 seeds' as if every seed had failed (#25)
    assert "solved" not in text and "0/2 seeds" not in text and "unsolved" not in text


def test_compare_prints_the_difference_with_its_ci(tmp_path, capsys):
    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "4", "--hidden", "8"]
    assert main([*args, "--seeds", "0-2", "--out", str(tmp_path), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "backward - forward: mean return" in out and "0/3 seeds" in out


@pytest.mark.slow
def test_ctrl_c_during_train_is_one_line_and_exit_130(tmp_path):
    out = tmp_path / "o"
    cmd = [
        sys.executable,
        "-m",
        "bcrl",
        "train",
        "--env",
        "gymnax:CartPole-v1",
        "--hidden",
        "8",
        "--episodes",
        "100000",
        "--episodes-per-call",
        "5",
        "--checkpoint-every",
        "10",
        "--out",
        str(out),
        "--no-progress",
    ]
    # a suite started as a background job (`cmd &` without job control) ignores SIGINT, and
    # children inherit that; the user's Ctrl-C under test is the default one
    p = subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, preexec_fn=_default_sigint
    )
    deadline = time.time() + 120
    while not list(out.glob("checkpoints/*/meta.json")) and time.time() < deadline:
        time.sleep(0.2)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 130
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1 and "interrupted at episode" in lines[0] and "--resume" in lines[0], err
    from bcrl.io import files

    (meta,) = out.glob("checkpoints/*/meta.json")
    assert files.read_json(meta)["episodes_done"] % 10 == 0  # a usable checkpoint is left


def test_save_agent_from_the_api(tmp_path):
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=2, hidden=(8,), seeds=(0, 1))
    result = bcrl.train(cfg)
    result.save_agent(tmp_path)
    policy = bcrl.load(tmp_path, seed=1)
    assert policy.seed == 1 and policy.act([0.0, 0.0, 0.0, 0.0], deterministic=True) in (0, 1)


def test_an_agent_of_a_gymnax_only_env_evaluates_on_gymnax(tmp_path, capsys):
    env = "gymnax:DeepSea-bsuite?size=4"
    args = ["train", "--env", env, "--episodes", "2", "--hidden", "8", "--no-progress"]
    assert main([*args, "--out", str(tmp_path / "o"), "--save", str(tmp_path / "a")]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "a"), "--episodes", "3"]) == 0
    out = capsys.readouterr().out
    assert out.startswith(f"{env}, seed 0's policy, 3 episodes")
    assert main(["render", str(tmp_path / "a"), "--out", str(tmp_path / "x.gif")]) == 2
    assert "exists only in gymnax" in capsys.readouterr().err


def test_evaluate_says_which_backend_ran(tmp_path, capsys):
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    assert (
        main([*args, "--no-progress", "--out", str(tmp_path / "o"), "--save", str(tmp_path / "a")])
        == 0
    )
    capsys.readouterr()
    assert main(["evaluate", str(tmp_path / "a"), "--episodes", "2"]) == 0
    assert capsys.readouterr().out.startswith("CartPole-v1 (Gymnasium's, for gymnax:CartPole-v1)")


SWEEP = """
name = "tiny"
seeds = [0, 1]
[base]
env = "gymnax:CartPole-v1"
hidden = [8]
episodes = 6
[grid]
lr = [1e-3, 1e-2]
order = ["forward", "backward"]
"""


@pytest.fixture(scope="module")
def sweep_store(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    (d / "s.toml").write_text(SWEEP)
    assert main(["sweep", str(d / "s.toml"), "--out", str(d / "out"), "--no-progress"]) == 0
    return d / "out"


def test_report_on_a_sweep_store(sweep_store):
    import pandas as pd

    from bcrl import stats

    assert main(["report", str(sweep_store)]) == 0
    text = (sweep_store / "report.md").read_text()
    assert "# Sweep report: tiny" in text and "varying: lr, order" in text
    assert "**By lr**" in text and "**By order**" in text
    assert text.count("| backward vs forward |") == 2  # one per lr
    # a row's mean return is the IQM of the stored runs', by hand
    runs = sorted(sweep_store.glob("runs/*backward*lr0.01-*/seed_*/metrics.parquet"))
    means = [pd.read_parquet(p)["return"].mean() for p in runs]
    assert "| lr=0.01, order=backward | 2 | " in text
    assert (
        f"{stats.iqm(means):.1f} [" in text.split("| lr=0.01, order=backward |")[1].split("\n")[0]
    )


def test_plot_a_store_grouped_and_filtered(sweep_store, tmp_path):
    from bcrl.analysis import store_runs

    runs = store_runs.select(store_runs.configs_in(sweep_store), {"lr": "0.01"})
    groups = store_runs.grouped_metrics(runs, "order")
    assert sorted(groups) == ["order=backward", "order=forward"]
    assert all(g.seed.nunique() == 2 for g in groups.values())
    out = tmp_path / "p.png"
    assert (
        main(
            [
                "plot",
                str(sweep_store),
                "--group-by",
                "order",
                "--where",
                "lr=0.01",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert out.stat().st_size > 0
    assert main(["plot", str(sweep_store), "--where", "lr=7", "--out", str(out)]) == 2


def test_plot_keeps_folders_of_the_same_name_apart(sweep_store, tmp_path):
    from bcrl.api import _unique

    taken = {}
    a, b = sorted(sweep_store.glob("runs/*/seed_0"))[:2]
    taken[_unique(taken, a.name, a)] = 1
    taken[_unique(taken, b.name, b)] = 2
    assert len(taken) == 2


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_export_writes_one_long_table_of_the_store(sweep_store, tmp_path, suffix, capsys):
    import pandas as pd

    out = tmp_path / f"all{suffix}"
    assert main(["export", str(sweep_store), "--out", str(out)]) == 0
    table = pd.read_csv(out) if suffix == ".csv" else pd.read_parquet(out)
    stored = [pd.read_parquet(p) for p in sweep_store.glob("runs/*/seed_*/metrics.parquet")]
    assert len(table) == sum(len(m) for m in stored)  # the export's rows are the store's
    assert {"config", "lr", "order", "seed", "episode", "return", "status"} <= set(table.columns)
    assert table.groupby(["lr", "order"]).seed.nunique().eq(2).all()
    assert main(["export", str(sweep_store), "--out", str(tmp_path / "x.xlsx")]) == 2


@pytest.mark.slow
def test_wandb_offline_logs_the_tensorboard_keys_per_seed(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    monkeypatch.setenv("WANDB_DIR", str(tmp_path))
    monkeypatch.setenv("WANDB_SILENT", "true")
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "3", "--hidden", "8"]
    assert (
        main(
            [
                *args,
                "--seeds",
                "0-1",
                "--out",
                str(tmp_path / "o"),
                "--wandb",
                "bcrl-test",
                "--no-progress",
            ]
        )
        == 0
    )
    runs = sorted((tmp_path / "wandb").glob("offline-run-*"))
    assert len(runs) == 2  # one per seed
    from bcrl.io.loggers import TAGS

    for run in runs:
        # wandb 0.31 writes offline runs in its binary log, with no reader in Python: the keys
        # and the run's name stand in it as text
        (log,) = run.glob("run-*.wandb")
        data = log.read_bytes()
        assert all(tag.encode() in data for tag in TAGS.values())
    assert {b"seed_0", b"seed_1"} <= {
        n
        for run in runs
        for n in (b"seed_0", b"seed_1")
        if n in next(run.glob("*.wandb")).read_bytes()
    }


def test_the_progress_bar_starts_after_compilation_and_at_a_resumed_episode():
    from bcrl.cli import _progress_bar

    progress, close = _progress_bar("x", 1000)
    bar = close.__self__
    created = bar.start_t
    time.sleep(0.05)  # compilation (or a checkpoint's 550 episodes) before the first call
    progress(550, 1000, 1.0)
    first = bar.start_t
    progress(600, 1000, 1.0)
    d = bar.format_dict
    assert d["initial"] == 550 and d["n"] == 600
    # the rate and ETA count from the first update on: the bar's clock restarted there
    assert first > created and bar.start_t == first
    close()


def _default_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)
