"""The command line: the train contract, `python -m bcrl`, and one-line errors with exit 2."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from bcrl.cli import main


def bcrl(*args):
    return subprocess.run(
        [sys.executable, "-m", "bcrl", *args], capture_output=True, text=True, timeout=300
    )


def test_train_writes_metrics_and_config_and_prints_solve_episodes(tmp_path):
    out = tmp_path / "run"
    r = bcrl(
        "train",
        "--env",
        "gymnax:CartPole-v1",
        "--algo",
        "reinforce-baseline",
        "--order",
        "backward",
        "--granularity",
        "chunk:4",
        "--normalize-returns",
        "--hidden",
        "16,16",
        "--lr",
        "1e-3",
        "--value-lr",
        "1e-3",
        "--gamma",
        "0.99",
        "--episodes",
        "6",
        "--seeds",
        "0,2",
        "--out",
        str(out),
        "--progress",  # stderr is a pipe here: the bar shows only when asked
    )
    assert r.returncode == 0, r.stderr
    assert "seed 0: not solved" in r.stdout and "seed 2: not solved" in r.stdout
    assert "mean return of the last 6 episodes" in r.stderr  # the progress bar names its window
    m = pd.read_parquet(out / "metrics.parquet")
    assert sorted(m.seed.unique()) == [0, 2] and len(m) == 12
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["granularity"] == "chunk:4" and cfg["hidden"] == [16, 16]
    assert cfg["normalize_returns"] is True and cfg["seeds"] == [0, 2]


@pytest.mark.parametrize(
    "args, message",
    [
        (["--env", "NoSuchEnv-v0"], "unknown env 'NoSuchEnv-v0'"),
        (["--env", "gymnax:NoSuchEnv-v0"], "unknown env 'gymnax:NoSuchEnv-v0'"),
        (["--env", "Pendulum-v1", "--algo", "dqn-ebu"], "--algo dqn-ebu needs discrete actions"),
        (["--env", "gymnax:Breakout-MinAtar"], "only flat vector observations"),
        (["--lr", "0"], "lr must be a positive number, got 0.0"),
        (["--lr=-1e-3"], "lr must be a positive number"),
        (["--value-lr", "-1"], "value-lr must be a positive number"),
        (["--lr", "fast"], "not a number in digits 0-9: 'fast'"),
        (["--hidden", "128,0"], "hidden sizes must be positive integers"),
        (["--hidden", "128,x"], "hidden sizes must be positive integers"),
        (["--order", "sideways"], "unknown order 'sideways'"),
        (["--algo", "ppo2"], "unknown algo 'ppo2'"),
        (["--granularity", "chunk:0"], "unknown granularity 'chunk:0'"),
        (["--seeds", "3-1"], "end before start"),
        (["--seeds", "a"], "bad seeds 'a'"),
        (["--episodes", "0"], "episodes must be a positive integer"),
        (["--gamma", "1.5"], "gamma must be in [0, 1]"),
    ],
)
def test_bad_input_is_one_line_and_exit_code_2(args, message, tmp_path, capsys):
    try:
        code = main(["train", *args, "--out", str(tmp_path / "x"), "--no-progress"])
    except SystemExit as e:  # argparse's own errors
        code = e.code
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert message in err and len(err.splitlines()) == 1, err
    assert not (tmp_path / "x").exists()


def test_parse_errors_exit_2_too(capsys):
    with pytest.raises(SystemExit) as e:
        main(["train", "--episodes", "many", "--out", "x"])
    assert e.value.code == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_lunarlander_v2_is_an_alias_with_a_notice(capsys):
    from bcrl import envs

    envs.resolve.cache_clear()
    spec = envs.resolve("LunarLander-v2")
    assert spec.id == "LunarLander-v3" and spec.solve_threshold == 200
    assert "LunarLander-v2 is not in Gymnasium 1.x; using LunarLander-v3" in capsys.readouterr().err


def test_python_dash_m_matches_the_console_script():
    import shutil
    from pathlib import Path

    script = shutil.which("bcrl", path=str(Path(sys.executable).parent))
    assert script is not None, "the bcrl console script is installed beside the interpreter"
    r = bcrl("--help")
    c = subprocess.run([script, "--help"], capture_output=True, text=True, timeout=300)
    assert r.returncode == c.returncode == 0 and "train" in r.stdout and "compare" in r.stdout
    # the same parser: only the program name may differ
    assert r.stdout.replace("python -m bcrl", "bcrl") == c.stdout


def test_compare_prints_both_orders_side_by_side_and_saves_a_plot(tmp_path, capsys):
    args = "compare --env gymnax:CartPole-v1 --hidden 8 --episodes 4 --seeds 0,1 --no-progress"
    assert main([*args.split(), "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "forward" in out and "backward" in out and "not solved" in out
    assert (tmp_path / "compare.png").stat().st_size > 10_000
    # the folder is a run store: the report and export read it like any other
    assert (tmp_path / "report.md").is_file()
    assert main(["export", str(tmp_path), "--out", str(tmp_path / "x.csv")]) == 0
    import pandas as pd

    rows = pd.read_csv(tmp_path / "x.csv")
    assert set(rows.order) == {"forward", "backward"} and set(rows.seed) == {0, 1}


def test_the_cli_progress_bar_shows_on_a_terminal_or_when_asked(tmp_path, capsys):
    """Redirected to a file (here: captured), stderr gets no bar unless --progress asks."""
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "3", "--hidden", "8"]
    assert main([*args, "--out", str(tmp_path / "a")]) == 0
    assert "mean return of the last" not in capsys.readouterr().err
    assert main([*args, "--out", str(tmp_path / "b"), "--progress"]) == 0
    assert "mean return of the last 3 episodes" in capsys.readouterr().err
