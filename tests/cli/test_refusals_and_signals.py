"""Refusals of paths, spec files and damaged records (#44's list): each input gives one line
and exit 2 (or the documented code) and leaves no store; SIGTERM stops a run as Ctrl-C does,
with exit 143, and a file size limit names the file."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bcrl.cli import main

TRAIN = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]


def _one_line(argv, capsys, message, code=2):
    capsys.readouterr()
    try:
        got = main(argv)
    except SystemExit as e:
        got = e.code
    err = capsys.readouterr().err.strip()
    assert got == code, err
    assert len(err.splitlines()) == 1 and message in err and "Traceback" not in err, err


def test_output_paths_that_once_raised(tmp_path, capsys):
    bad = str(tmp_path) + "/" + os.fsdecode(b"x\xff")
    _one_line([*TRAIN, "--out", bad, "--no-progress"], capsys, "is not valid UTF-8")
    _one_line([*TRAIN, "--out", "/sys/kernel/bcrl-x", "--no-progress"], capsys, "cannot be")
    long = str(tmp_path / ("r" * 300 + ".gif"))
    _one_line(["render", "nowhere", "--out", long], capsys, "the file name is 304 bytes")
    _one_line(["render", "nowhere", "--fps", "99999999999"], capsys, "[1, 100]")
    _one_line([*TRAIN, "--out", str(tmp_path / "w"), "--wandb", "p" * 300], capsys, "128")
    assert list(tmp_path.iterdir()) == []


def test_spec_files_that_once_raised(tmp_path, capsys):
    deep = tmp_path / "deep.toml"
    deep.write_text("x = " + "[" * 5000 + "]" * 5000 + "\n")
    out = str(tmp_path / "out")
    _one_line(["sweep", str(deep), "--out", out], capsys, "nested too deep")
    _one_line(["sweep", str(tmp_path), "--out", out], capsys, "is a folder; give a TOML file")
    _one_line(["sweep", "/dev/zero", "--out", out], capsys, "is not a regular file")
    for name in ("name = 5", "[name]"):
        spec = tmp_path / "s.toml"
        spec.write_text(f'{name}\n[base]\nenv = "gymnax:CartPole-v1"\n[grid]\nlr = [1e-3]\n')
        _one_line(["sweep", str(spec), "--out", out], capsys, "name must be a non-empty string")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "argv, message",
    [
        (["compare", "--env", "gymnax:CartPole-v1", "--algo", "sac", "--episodes", "2"],
         "continuous"),
        (["sweep", "HIDDEN"], "GiB"),
        (["sweep", "INIT"], "not a saved agent"),
    ],
    ids=["compare sac on CartPole", "sweep huge hidden", "sweep init_from /etc"],
)  # fmt: skip
def test_refusals_that_once_left_a_store(argv, message, tmp_path, capsys):
    grid = {"HIDDEN": "hidden = [[100000, 100000, 100000]]", "INIT": 'init_from = ["/etc"]'}
    if argv[0] == "sweep":
        spec = tmp_path / "s.toml"
        spec.write_text(
            f'[base]\nenv = "gymnax:CartPole-v1"\nepisodes = 2\n[grid]\n{grid[argv[1]]}\n'
        )
        argv = ["sweep", str(spec)]
    out = tmp_path / "out"
    _one_line([*argv, "--out", str(out)], capsys, message)
    assert not out.exists()


def test_a_checkpoint_record_that_is_a_folder_is_discarded(tmp_path, capsys):
    out = tmp_path / "run"
    args = [*TRAIN, "--out", str(out), "--checkpoint-every", "1", "--no-progress"]
    assert main(args) == 0
    meta = next(out.glob("checkpoints/seeds_*/meta.json"))
    meta.unlink()
    meta.mkdir()
    (out / "config.json").unlink()
    capsys.readouterr()
    assert main([*args, "--resume"]) == 0
    assert "meta.json is not a file" in capsys.readouterr().err


def _start(argv, tmp_path):
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    return subprocess.Popen(
        [sys.executable, "-m", "bcrl", *argv],
        cwd=tmp_path,
        env=env,
        stderr=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        # a suite started in the background (`cmd &`) ignores SIGINT and children inherit it,
        # as in test_commands_at_first_use: the Ctrl-C under test is the default one
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )


def _wait_for(path: Path, proc, timeout=120):
    t = time.monotonic()
    while not path.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.monotonic() - t < timeout
        time.sleep(0.2)


@pytest.mark.slow
def test_sigterm_stops_a_train_run_like_ctrl_c(tmp_path):
    argv = [*TRAIN[:3], "--episodes", "100000", "--hidden", "8", "--checkpoint-every", "50",
            "--out", "run", "--no-progress"]  # fmt: skip
    proc = _start(argv, tmp_path)
    _wait_for(tmp_path / "run" / "checkpoints", proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "bcrl: terminated (SIGTERM) at episode" in err and "--resume" in err
    assert "Traceback" not in err


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, word", [(signal.SIGTERM, 143, "terminated"),
                                             (signal.SIGINT, 130, "interrupted")])  # fmt: skip
def test_a_stopped_sweep_says_what_is_kept_and_leaks_nothing(tmp_path, sig, code, word):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'seeds = [0, 1, 2, 3]\n[base]\nenv = "gymnax:CartPole-v1"\nepisodes = 3000\n'
        "hidden = [8]\n[grid]\nlr = [1e-3, 3e-3]\n"
    )
    proc = _start(["sweep", str(spec), "--out", "store", "--workers", "2", "--no-progress"],
                  tmp_path)  # fmt: skip
    # once training has begun (a first checkpoint), not a fixed time after sweep.json
    _wait_for(tmp_path / "store" / "checkpoints", proc)
    time.sleep(1)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == code, err
    assert f"bcrl: {word}" in err and "rerun the same command" in err, err
    assert "--checkpoint-every" not in err and "leaked semaphore" not in err, err


@pytest.mark.slow
def test_a_file_size_limit_names_the_file_and_keeps_what_was_stored(tmp_path):
    cmd = (
        f"ulimit -f 200; {sys.executable} -m bcrl train --env gymnax:CartPole-v1 --episodes 3 "
        "--hidden 256,256 --kernel jax --checkpoint-every 1 --out run --no-progress"
    )
    env = {**os.environ, "BCRL_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run(["bash", "-c", cmd], cwd=tmp_path, env=env, capture_output=True,
                          text=True, timeout=600)  # fmt: skip
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode == 1, done.stderr
    assert last.startswith("bcrl: error: File too large writing run/checkpoints/"), last
    assert "Traceback" not in done.stderr
