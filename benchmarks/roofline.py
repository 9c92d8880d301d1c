"""How close the per-step update is to this machine's limits (issue #4, target 5).

    python -m benchmarks.roofline [--updates-json benchmarks/results.json]

Counts the bytes one per-step update must move and its floating-point operations for the
2x128 policy and value nets, measures memory bandwidth (a large copy, and a copy that fits in
L2) and a float32 matrix-product rate once, and reports the achieved fractions.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

F32 = 4


def mlp_sizes(in_dim: int, hidden, out: int) -> tuple[int, int]:
    """(parameters, multiply-adds of one forward pass on one sample)."""
    dims = [in_dim, *hidden, out]
    params = sum(a * b + b for a, b in zip(dims[:-1], dims[1:], strict=True))
    macs = sum(a * b for a, b in zip(dims[:-1], dims[1:], strict=True))
    return params, macs


def update_cost(obs_dim=4, n_actions=2, hidden=(128, 128)) -> dict:
    p_pi, mac_pi = mlp_sizes(obs_dim, hidden, n_actions)
    p_v, mac_v = mlp_sizes(obs_dim, hidden, 1)
    params, macs = p_pi + p_v, mac_pi + mac_v
    # Adam reads params, grads, m, v and writes params, m, v: 7 float32 per parameter; the
    # gradient is written once and the weights read by the forward and the backward pass.
    bytes_min = params * F32 * (7 + 1 + 2)
    # forward 2 flops/MAC, backward ~2x forward; Adam ~12 flops per parameter (incl. sqrt, div)
    flops = 2 * macs * 3 + 12 * params
    return {"parameters": params, "bytes_per_update": bytes_min, "flops_per_update": flops}


def bandwidth_gbs(n_bytes: int, repeats: int) -> float:
    a = np.ones(n_bytes // F32, np.float32)
    b = np.empty_like(a)
    np.copyto(b, a)
    best = float("inf")
    for _ in range(repeats):
        t = time.perf_counter()
        np.copyto(b, a)
        best = min(best, time.perf_counter() - t)
    return 2 * n_bytes / best / 1e9  # read + write


def matmul_gflops(n: int = 1024, repeats: int = 5) -> float:
    a = np.random.default_rng(0).normal(size=(n, n)).astype(np.float32)
    a @ a
    best = min(_timed(lambda: a @ a) for _ in range(repeats))
    return 2 * n**3 / best / 1e9


def _timed(f) -> float:
    t = time.perf_counter()
    f()
    return time.perf_counter() - t


def main(argv=None) -> dict:
    p = argparse.ArgumentParser()
    p.add_argument("--updates-json", default="benchmarks/results.json")
    p.add_argument("--out", default="benchmarks/roofline.json")
    args = p.parse_args(argv)
    cost = update_cost()
    machine = {
        "dram_copy_gbs": bandwidth_gbs(512 * 2**20, 3),
        "l2_copy_gbs": bandwidth_gbs(512 * 2**10, 200),
        "matmul_gflops": matmul_gflops(),
    }
    out = {"cost": cost, "machine": machine, "achieved": {}}
    path = Path(args.updates_json)
    if path.is_file():
        rows = json.loads(path.read_text())["rows"]
        for r in rows:
            if r["unit"] == "updates/s" and r["contender"].startswith("bcrl"):
                rate = r["median"]
                out["achieved"][r["contender"]] = {
                    "updates_per_s": rate,
                    "gbs": rate * cost["bytes_per_update"] / 1e9,
                    "fraction_of_l2_bw": rate
                    * cost["bytes_per_update"]
                    / 1e9
                    / machine["l2_copy_gbs"],
                    "fraction_of_dram_bw": rate
                    * cost["bytes_per_update"]
                    / 1e9
                    / machine["dram_copy_gbs"],
                    "gflops": rate * cost["flops_per_update"] / 1e9,
                    "fraction_of_matmul_rate": rate
                    * cost["flops_per_update"]
                    / 1e9
                    / machine["matmul_gflops"],
                }
    print(json.dumps(out, indent=2))
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return out


if __name__ == "__main__":
    main()
