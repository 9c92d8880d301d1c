"""How long `bcrl export-agent --format onnx` takes (#47 item 9), and where the time goes: a
saved agent of each network size (the paper's 2x128, the deep 3x256), exported by the command
in a fresh process (the whole wall time), and in another fresh process split into importing
jax2onnx, converting the policy (tracing it to ONNX) and writing the file. Repeats alternate;
medians with min-max; the load before and after is recorded.

    python -m benchmarks.onnx_export [--repeats 3] [--out benchmarks/onnx_export.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

from benchmarks import machine, write_result

NETWORKS = {"2x128": "128,128", "3x256": "256,256,256"}

PHASES = """
import json, sys, time
t0 = time.perf_counter()
import jax2onnx  # noqa: F401
t1 = time.perf_counter()
from bcrl.io.agent import load
from bcrl.tools import export_onnx
policy = load(sys.argv[1], seed=0)
t2 = time.perf_counter()
model = export_onnx.to_onnx(policy)
t3 = time.perf_counter()
open(sys.argv[2], "wb").write(model.SerializeToString())
t4 = time.perf_counter()
print(json.dumps({"import_s": t1 - t0, "load_s": t2 - t1, "convert_s": t3 - t2,
                  "write_s": t4 - t3}))
"""


def _bcrl(*args: str) -> None:
    subprocess.run([sys.executable, "-m", "bcrl", *args], check=True, capture_output=True)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default="benchmarks/onnx_export.json")
    args = p.parse_args(argv)
    load_before = os.getloadavg()[0]
    runs: dict[str, dict[str, list[float]]] = {n: {} for n in NETWORKS}
    with tempfile.TemporaryDirectory() as tmp:
        for name, hidden in NETWORKS.items():
            _bcrl("train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", hidden,
                  "--seed", "0", "--out", f"{tmp}/{name}/run", "--save", f"{tmp}/{name}/agent",
                  "--no-progress")  # fmt: skip
        for _ in range(args.repeats):
            for name in NETWORKS:
                agent, onnx = f"{tmp}/{name}/agent", f"{tmp}/{name}/p.onnx"
                t = time.perf_counter()
                _bcrl("export-agent", agent, "--format", "onnx", "--out", onnx)
                runs[name].setdefault("whole_s", []).append(time.perf_counter() - t)
                done = subprocess.run(
                    [sys.executable, "-c", PHASES, agent, onnx],
                    check=True, capture_output=True, text=True,
                )  # fmt: skip
                for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items():
                    runs[name].setdefault(k, []).append(v)
    out = {
        "machine": machine(load_before),
        "repeats": args.repeats,
        "networks": {
            name: {
                k: {"median": statistics.median(v), "min": min(v), "max": max(v)}
                for k, v in r.items()
            }  # fmt: skip
            for name, r in runs.items()
        },
    }
    write_result(out, args.out)
    print("\n".join(markdown_table(out)))
    return 0


def markdown_table(out: dict) -> list[str]:
    """The results as docs/benchmarks.md shows them (a test compares the two)."""
    cols = (("whole_s", "whole command"), ("import_s", "import jax2onnx"),
            ("load_s", "load the agent"), ("convert_s", "convert (trace to ONNX)"),
            ("write_s", "write"))  # fmt: skip
    rows = ["| network | " + " | ".join(c for _, c in cols) + " |",
            "|---|" + "---:|" * len(cols)]  # fmt: skip
    for name, r in out["networks"].items():
        cells = [f"{r[k]['median']:.2f} s ({r[k]['min']:.2f}-{r[k]['max']:.2f})" for k, _ in cols]
        rows.append(f"| {name} | " + " | ".join(cells) + " |")
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
