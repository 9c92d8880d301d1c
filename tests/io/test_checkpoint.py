"""A checkpointed run killed with SIGKILL and resumed gives the metrics of an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

import bcrl
from bcrl.io import files


def kill_after_checkpoint(args, out, episodes_done):
    p = subprocess.Popen(
        [sys.executable, "-m", "bcrl", "train", *args, "--out", str(out), "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    meta = list((out / "checkpoints").glob("*/meta.json"))
    deadline = time.time() + 300
    while time.time() < deadline and p.poll() is None:
        meta = list((out / "checkpoints").glob("*/meta.json"))
        if meta and files.read_json(meta[0])["episodes_done"] >= episodes_done:
            break
        time.sleep(0.02)
    assert p.poll() is None, "the run ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    return files.read_json(meta[0])["episodes_done"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "env, episodes, every", [("gymnax:CartPole-v1", 200, 10), ("CartPole-v1", 60, 5)]
)
def test_resume_after_sigkill_matches_an_uninterrupted_run(tmp_path, env, episodes, every):
    args = [
        "--env",
        env,
        "--episodes",
        str(episodes),
        "--seeds",
        "0,1",
        "--hidden",
        "16",
        "--lr",
        "1e-3",
        "--episodes-per-call",
        "5",
        "--checkpoint-every",
        str(every),
        "--eval-every",  # the evaluations made before the kill survive it
        str(2 * every),
        "--eval-episodes",
        "2",
    ]
    out = tmp_path / "run"
    killed_at = kill_after_checkpoint(args, out, every)
    assert 0 < killed_at < episodes and not (out / "metrics.parquet").exists()
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "bcrl",
            "train",
            *args,
            "--resume",
            "--out",
            str(out),
            "--no-progress",
        ],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 0, r.stderr
    resumed = pd.read_parquet(out / "metrics.parquet").drop(columns="wall_time_s")
    whole = bcrl.train(
        bcrl.TrainConfig(
            env=env,
            episodes=episodes,
            seeds=(0, 1),
            hidden=(16,),
            lr=1e-3,
            episodes_per_call=5,
            eval_every=2 * every,
            eval_episodes=2,
        )
    )
    pd.testing.assert_frame_equal(resumed, whole.metrics.drop(columns="wall_time_s"))
    pd.testing.assert_frame_equal(pd.read_parquet(out / "eval.parquet"), whole.evaluations)
    # after success only the final checkpoint stays, to train on from (--resume --episodes N)
    (meta,) = (out / "checkpoints").glob("*/meta.json")
    final = files.read_json(meta)
    assert final["finished"] and final["episodes_done"] == len(whole.metrics) // 2
    assert len(list(meta.parent.iterdir())) == 3  # meta.json, state_N, rows_N


def test_resume_needs_a_checkpoint_interval(tmp_path, capsys):
    from bcrl.cli import main

    assert main(["train", "--resume", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "--resume needs --checkpoint-every" in capsys.readouterr().err
