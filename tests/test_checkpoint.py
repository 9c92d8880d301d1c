"""A checkpointed run killed with SIGKILL and resumed gives the metrics of an uninterrupted run."""

import os
import signal
import subprocess
import sys
import time

import pandas as pd
import pytest

import bcrl
from bcrl import store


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
        if meta and store.read_json(meta[0])["episodes_done"] >= episodes_done:
            break
        time.sleep(0.02)
    assert p.poll() is None, "the run ended before it could be killed"
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    return store.read_json(meta[0])["episodes_done"]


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
            env=env, episodes=episodes, seeds=(0, 1), hidden=(16,), lr=1e-3, episodes_per_call=5
        )
    ).metrics
    pd.testing.assert_frame_equal(resumed, whole.drop(columns="wall_time_s"))
    assert not list((out / "checkpoints").glob("*/*"))  # cleared after success


def test_resume_needs_a_checkpoint_interval(tmp_path, capsys):
    from bcrl.cli import main

    assert main(["train", "--resume", "--out", str(tmp_path), "--no-progress"]) == 2
    assert "--resume needs --checkpoint-every" in capsys.readouterr().err


def test_resume_from_a_checkpoint_without_column_names(tmp_path):
    """Checkpoints written before metrics had names (positional, six columns) still resume:
    the metrics they hold come back, the ones they lack are NaN for those episodes."""
    import numpy as np

    from bcrl.checkpoint import Checkpointer
    from bcrl.train import METRIC_COLUMNS, Snapshots, train

    class Stop(Exception):
        pass

    def stop(seeds, done, state):
        raise Stop

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=20, seeds=(0, 1), hidden=(16,))
    whole = train(cfg).metrics.drop(columns="wall_time_s")
    ckpt = Checkpointer(tmp_path, every=10)
    with pytest.raises(Stop):  # right after the checkpoint at episode 10
        train(cfg, checkpoint=ckpt, snapshots=Snapshots(10, stop))
    d = next(tmp_path.glob("seeds_*"))
    meta = store.read_json(d / "meta.json")
    with np.load(d / "rows_10.npz") as z:
        old = {f"col{i}": z[f"col_{c}"] for i, c in enumerate(METRIC_COLUMNS) if "grad" not in c}
        wall = z["wall"]
    (d / "rows_10.npz").unlink()
    with open(d / "rows_10.npz", "wb") as f:
        np.savez(f, wall=wall, **{f"col{i}": old[k] for i, k in enumerate(old)})
    del meta["columns"]
    store.write_json(d / "meta.json", meta | {"n_cols": 6})

    resumed = train(cfg, checkpoint=ckpt, resume=True).metrics.drop(columns="wall_time_s")
    early = resumed["episode"] < 10
    assert resumed.loc[early, "policy_grad_norm"].isna().all()
    assert resumed.loc[~early, "policy_grad_norm"].notna().all()
    cols = [c for c in resumed.columns if "grad_norm" not in c]
    pd.testing.assert_frame_equal(resumed[cols], whole[cols])
