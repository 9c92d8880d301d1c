"""Sweeps: the spec, bad input, failures, divergence, and SIGKILL followed by a re-run."""

import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

from bcrl.cli import main
from bcrl.experiments import runner, sweep
from bcrl.io import store
from conftest import sweep_process

SPEC = """
name = "tiny"
seeds = 2
[base]
env = "gymnax:CartPole-v1"
episodes = 15
hidden = [8]
episodes_per_call = 5
[grid]
order = ["forward", "backward"]
lr = [1e-3, 1e-2]
"""


def write(tmp_path, text=SPEC, name="s.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_the_grid_is_every_combination(tmp_path):
    exp, seeds = sweep.load(write(tmp_path))
    assert seeds == (0, 1)
    got = {(c.order, c.lr) for c in exp.configs()}
    assert got == {("forward", 1e-3), ("forward", 1e-2), ("backward", 1e-3), ("backward", 1e-2)}


@pytest.mark.parametrize(
    "change, message",
    [
        (("[grid]", "[grid]\ncolour = ['red']"), "unknown field 'colour'"),
        (("name = ", "nmae = "), "unknown field 'nmae'"),
        (("lr = [1e-3, 1e-2]", 'lr = ["fast"]'), "lr must be a number, got 'fast'"),
        (("episodes = 15", 'episodes = "many"'), "episodes must be an integer"),
        (('order = ["forward", "backward"]\nlr = [1e-3, 1e-2]', ""), "[grid] is empty"),
        (("lr = [1e-3, 1e-2]", "lr = []"), "lr must be a non-empty list"),
        (("lr = [1e-3, 1e-2]", "lr = [0.0]"), "lr must be a positive number"),
        (("lr = [1e-3, 1e-2]", "lr = [-1e-3]"), "lr must be a positive number"),
        (("hidden = [8]", "hidden = [8, -2]"), "hidden sizes must be positive integers"),
        (('env = "gymnax:CartPole-v1"', 'env = "NoSuchEnv-v9"'), "unknown env 'NoSuchEnv-v9'"),
        (("seeds = 2", "seeds = 0"), "seeds must be a positive count"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_damages_nothing(tmp_path, capsys, change, message):
    out = tmp_path / "out"
    out.mkdir()
    (out / "keep.txt").write_text("finished results")
    spec = write(tmp_path, SPEC.replace(*change))
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and len(err.splitlines()) == 1, err
    assert sorted(p.name for p in out.iterdir()) == ["keep.txt"]


def test_a_folder_holding_another_experiment_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    small = SPEC.replace("lr = [1e-3, 1e-2]", "lr = [1e-3]").replace(
        "episodes = 15", "episodes = 4"
    )
    assert main(["sweep", str(write(tmp_path, small)), "--out", str(out), "--no-progress"]) == 0
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    other = small.replace('name = "tiny"', 'name = "other"')
    assert (
        main(["sweep", str(write(tmp_path, other, "o.toml")), "--out", str(out), "--no-progress"])
        == 2
    )
    assert "holds a different experiment" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_a_raising_run_is_recorded_as_failed_the_rest_go_on_and_exit_is_nonzero(
    tmp_path, monkeypatch, capsys
):
    real = runner.train

    def flaky(cfg, *args, **kwargs):
        if cfg.lr == 1e-2 and cfg.order == "backward":
            raise RuntimeError("boom")
        return real(cfg, *args, **kwargs)

    monkeypatch.setattr(runner, "train", flaky)
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path)), "--out", str(out), "--no-progress"]) == 1
    assert "FAILED" in capsys.readouterr().out
    exp, seeds = sweep.load(tmp_path / "s.toml")
    done = [c for c in exp.configs() if store.run_status(out, c, 0)]
    assert len(done) == 3
    failed = list(out.glob("runs/*/failed.json"))
    assert len(failed) == 1 and "boom" in json.loads(failed[0].read_text())["error"]


def test_a_diverging_learning_rate_is_recorded_as_diverged(tmp_path):
    text = SPEC.replace("lr = [1e-3, 1e-2]", "lr = [1e9]").replace(
        'order = ["forward", "backward"]', 'optimizer = ["sgd"]'
    )
    out = tmp_path / "out"
    assert main(["sweep", str(write(tmp_path, text)), "--out", str(out), "--no-progress"]) == 0
    exp, _ = sweep.load(tmp_path / "s.toml")
    rec = store.run_status(out, exp.configs()[0], 0)
    assert rec["status"] == "diverged" and rec["episodes"] < 15


@pytest.mark.slow
def test_sigkill_at_several_points_then_rerun_completes_every_run_exactly_once(tmp_path):
    spec = write(tmp_path)
    out = tmp_path / "out"
    exp, seeds = sweep.load(spec)
    kills = 0
    for finished_runs in (0, 1, 3):  # kill at start-up, after one run, after three
        p = sweep_process(spec, out, "--seed-batch", "1")
        deadline = time.time() + (2 if finished_runs == 0 else 240)
        while time.time() < deadline and p.poll() is None:
            if finished_runs and len(list(out.glob("runs/*/seed_*/run.json"))) >= finished_runs:
                break
            time.sleep(0.05)
        if p.poll() is None:
            os.kill(p.pid, signal.SIGKILL)
            kills += 1
        p.wait()
    assert kills >= 2
    assert (
        subprocess.run(
            [sys.executable, "-m", "bcrl", "sweep", str(spec), "--out", str(out), "--no-progress"],
            capture_output=True,
        ).returncode
        == 0
    )
    for cfg in exp.configs():
        for s in seeds:
            d = store.seed_dir(out, cfg, s)
            assert sorted(x.name for x in d.iterdir()) == ["metrics.parquet", "run.json"]
            m = pd.read_parquet(d / "metrics.parquet")
            assert m.episode.tolist() == list(range(15)) and (m.seed == s).all()
            assert json.loads((d / "run.json").read_text())["seed"] == s
    assert not list(out.rglob(".*.tmp"))
    assert runner.plan([exp], out, seeds) == []


def test_a_sweep_from_python(tmp_path):
    import bcrl

    summary = bcrl.sweep(write(tmp_path), tmp_path / "store")
    assert summary["planned"] == 8 and summary["runs"] == 8 and not summary["failures"]
    assert bcrl.sweep(write(tmp_path), tmp_path / "store")["runs"] == 0  # resumable
    with pytest.raises(bcrl.ConfigError, match="4 configs, more than `max_configs` 3"):
        bcrl.sweep(write(tmp_path), tmp_path / "other", max_configs=3)


@pytest.mark.slow
def test_ctrl_c_stops_a_sweep_with_workers_and_keeps_its_checkpoints(tmp_path):
    """Ctrl-C reaches the whole process group: before, each worker took its KeyboardInterrupt
    as its task's error and started the next task, and the pool's shutdown waited for all."""
    spec = write(tmp_path, SPEC.replace("episodes = 15", "episodes = 100000"))
    out = tmp_path / "out"
    p = subprocess.Popen(
        [sys.executable, "-m", "bcrl", "sweep", str(spec), "--out", str(out), "--no-progress",
         "--workers", "2", "--seed-batch", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),  # as Ctrl-C would
    )  # fmt: skip
    deadline = time.time() + 240
    while time.time() < deadline and not list(out.glob("checkpoints/*/*/meta.json")):
        time.sleep(0.2)
    assert list(out.glob("checkpoints/*/*/meta.json")), "no checkpoint was written in time"
    os.killpg(p.pid, signal.SIGINT)
    try:
        p.wait(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait()
        raise AssertionError("still training 30 s after Ctrl-C") from None
    err = p.stderr.read().decode() if p.stderr else ""
    assert p.returncode == 130, err
    assert "interrupted" in err and list(out.glob("checkpoints/*/*/meta.json"))
