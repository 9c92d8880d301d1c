"""Start-up as a user sees it (#12 target 2), each timed from the shell as a fresh process:
`bcrl --help`, `bcrl train --help`, and a 1-episode `bcrl train` on gymnax CartPole with an
empty compilation cache, then again with the cache it left (then with the cache off).

    python -m benchmarks.startup [--repeats 3] [--out benchmarks/startup.json]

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


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--repeats", type=int, default=3)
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
    result = {
        "median_s": {k: statistics.median(v) for k, v in rows.items()},
        "all_s": rows,
        "load_average_1min": os.getloadavg()[0],
    }
    for k, v in result["median_s"].items():
        print(f"{k:<32} {v:6.2f} s")
    print(f"load average (1 min): {result['load_average_1min']:.2f}")
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
