"""Start-up as a user sees it (#16 target 2), each timed from the shell as a fresh process:
`bcrl --help`, `bcrl train --help`, and a 1-episode `bcrl train` on gymnax CartPole with an
empty compilation cache, then again with the cache it left (then with the cache off).
`--whole-process`: the issue's whole run, `bcrl train --env gymnax:CartPole-v1 --algo
reinforce-baseline --episodes 400 --seeds 0-9` (empty cache, then warm), against the PyTorch +
Gymnasium reference script on one seed x 400 episodes (it runs seeds one after another, so one
seed gives its rate), each a fresh process timed from the shell, in env steps per second.

    python -m benchmarks.startup [--repeats 3] [--whole-process] [--out benchmarks/startup.json]

Medians of the repeats; the machine's load is recorded beside them (os.getloadavg), since a
busy machine doubles these figures.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

TRAIN = [
    "train",
    "--env",
    "gymnax:CartPole-v1",
    "--episodes",
    "1",
    "--hidden",
    "8",
    "--no-progress",
]


def _time(args, env) -> float:
    t = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "bcrl", *args],
        env=env,
        check=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    return time.perf_counter() - t


TORCH = (
    "import json, sys; from benchmarks.torch_reference import train; "
    "outs = [train('CartPole-v1', s, int(sys.argv[1])) for s in range(int(sys.argv[2]))]; "
    "print(json.dumps(sum(o['env_steps'] for o in outs)))"
)


def bcrl_process(episodes: int, seeds: int, env: dict, extra=()) -> dict:
    """One fresh `bcrl train` process on gymnax CartPole (backward REINFORCE with baseline,
    default options plus `extra`), timed from the shell: seconds, env steps, env steps/s, and
    the kernel it says it trained with."""
    import pandas as pd

    with tempfile.TemporaryDirectory() as d:
        args = ["train", "--env", "gymnax:CartPole-v1", "--algo", "reinforce-baseline"]
        args += ["--order", "backward", "--episodes", str(episodes), "--seeds", f"0-{seeds - 1}"]
        args += ["--no-progress", *extra, "--out", str(Path(d) / "run")]
        t = time.perf_counter()
        done = subprocess.run(
            [sys.executable, "-m", "bcrl", *args],
            env=env,
            check=True,
            capture_output=True,
            text=True,
        )
        s = time.perf_counter() - t
        lengths = pd.read_parquet(Path(d) / "run" / "metrics.parquet", columns=["length"])
    said = [ln for ln in done.stdout.splitlines() if ", kernel " in ln]  # the summary line
    kernel = said[0].split(", kernel ", 1)[1] if said else None
    steps = int(lengths["length"].sum())
    return {"seconds": s, "env_steps": steps, "steps_per_s": steps / s, "kernel": kernel}


def torch_process(episodes: int, seeds: int) -> dict:
    """One fresh process of the PyTorch + Gymnasium script, its seeds one after another (as a
    user's script runs them), timed from the shell."""
    t = time.perf_counter()
    done = subprocess.run(
        [sys.executable, "-c", TORCH, str(episodes), str(seeds)],
        check=True,
        capture_output=True,
        text=True,
    )
    s = time.perf_counter() - t
    steps = int(json.loads(done.stdout.strip().splitlines()[-1]))
    return {"seconds": s, "env_steps": steps, "steps_per_s": steps / s}


def whole_process(episodes: int) -> dict:
    """Env steps/s of bcrl's 10-seed run and of the PyTorch script's one seed, each including
    its process's start-up."""
    out = {}
    with tempfile.TemporaryDirectory() as d:
        env = {**os.environ, "BCRL_CACHE_DIR": str(Path(d) / "cache")}
        for name in ("bcrl, 10 seeds, empty cache", "bcrl, 10 seeds, warm cache"):
            out[name] = bcrl_process(episodes, 10, env, ["--kernel", "jax"])
    torch = torch_process(episodes, 1)
    out["PyTorch + Gymnasium, 1 seed"] = torch
    ref = torch["steps_per_s"]
    for v in out.values():
        v["vs_pytorch"] = v["steps_per_s"] / ref
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--whole-process", action="store_true")
    p.add_argument("--episodes", type=int, default=400, help="of the whole-process runs")
    p.add_argument("--out", default=None)
    args = p.parse_args(argv)
    rows: dict[str, list[float]] = {}
    for _ in range(args.repeats):
        with tempfile.TemporaryDirectory() as d:
            env = {**os.environ, "BCRL_CACHE_DIR": str(Path(d) / "cache")}
            out = ["--out", str(Path(d) / "run")]
            rows.setdefault("bcrl --help", []).append(_time(["--help"], env))
            rows.setdefault("bcrl train --help", []).append(_time(["train", "--help"], env))
            rows.setdefault("train 1 episode, empty cache", []).append(_time(TRAIN + out, env))
            rows.setdefault("train 1 episode, warm cache", []).append(_time(TRAIN + out, env))
            off = {**env, "BCRL_COMPILE_CACHE": "0"}
            rows.setdefault("train 1 episode, cache off", []).append(_time(TRAIN + out, off))
            shutil.rmtree(Path(d) / "cache", ignore_errors=True)
    result: dict = {
        "median_s": {k: statistics.median(v) for k, v in rows.items()},
        "all_s": rows,
    }
    for k, v in result["median_s"].items():
        print(f"{k:<32} {v:6.2f} s")
    if args.whole_process:
        result["whole_process"] = whole_process(args.episodes)
        for k, v in result["whole_process"].items():
            print(
                f"{k:<32} {v['seconds']:6.1f} s, {v['env_steps']:,} env steps, "
                f"{v['steps_per_s']:,.0f}/s, {v['vs_pytorch']:.1f}x"
            )
    result["load_average_1min"] = os.getloadavg()[0]
    print(f"load average (1 min): {result['load_average_1min']:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
