"""How fast bad input is refused (#25 item 5), each as a fresh `bcrl` process timed from the
shell: the CPU time (user + system) of the process and its wall time, medians of the repeats.
Target: under 0.5 s of process time for every refusal that needs no env to be resolved.

    python -m benchmarks.refusals [--repeats 3] [--out benchmarks/refusals.json]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

CASES = {
    "lr -1": ["train", "--lr", "-1"],
    "lr 1e-320": ["train", "--lr", "1e-320"],
    "episodes 0": ["train", "--episodes", "0"],
    "order sideways": ["train", "--order", "sideways"],
    "chunk:²": ["train", "--granularity", "chunk:\u00b2"],
    "seeds 2^31": ["train", "--seeds", "2147483648"],
    "hidden 0": ["train", "--hidden", "0"],
    "unknown env (resolves the registries)": ["train", "--env", "NoSuch-v0"],
}


def _one(argv: list[str], out: Path) -> tuple[float, float, int]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    code = subprocess.run(
        [sys.executable, "-m", "bcrl", *argv, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    ).returncode
    wall = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, wall, code


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/refusals.json")
    args = ap.parse_args()
    rows = {}
    with tempfile.TemporaryDirectory() as d:
        for name, argv in CASES.items():
            runs = [_one(argv, Path(d) / "out") for _ in range(args.repeats)]
            assert all(code == 2 for _, _, code in runs), (name, runs)
            rows[name] = {
                "cpu_s": statistics.median(c for c, _, _ in runs),
                "wall_s": statistics.median(w for _, w, _ in runs),
            }
            print(f"{name:<40} cpu {rows[name]['cpu_s']:.2f} s   wall {rows[name]['wall_s']:.2f} s")
    Path(args.out).write_text(
        json.dumps({"load_average": os.getloadavg(), "cases": rows}, indent=2) + "\n"
    )


if __name__ == "__main__":
    main()
