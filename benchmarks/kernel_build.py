"""What the portable kernel costs (#44): the fused kernel's builds side by side in one run, each
repeat alternating between them, each measurement a fresh process with BCRL_KERNEL_BUILD set
(one build per process).

The builds: portable (the default: x86-64-v3 where the CPU has AVX2), portable as a CPU without
AVX2 gets it (x86-64-v2), native (-march=native, the same arithmetic), and with `--with-old`
the flags before portability (-march=native with floating-point contraction on, so FMA; the
current source, so with its own exp and log: what contraction alone costs or buys).

- per step: one 500-step episode of per-step REINFORCE with baseline (2x128 ReLU, Adam), the
  fused update jitted, at 1 seed and at 10 (vmapped, one call), in updates/s;
- whole process: `bcrl train --env gymnax:CartPole-v1 --episodes E --seeds 0-9` timed from the
  shell (imports, the kernel's build excluded: each build is compiled once before), env steps/s.

    python -m benchmarks.kernel_build [--repeats 3] [--episodes 400] [--with-old] [--out FILE]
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

from benchmarks import write_result

PER_STEP = """
import json, sys, time
import jax, jax.numpy as jnp
from bcrl import TrainConfig, envs
from bcrl.algos import fused, make_algorithm
from benchmarks.fused_step import T, episode
if sys.argv[1] == "old":
    fused.FLAGS = tuple(f for f in fused.FLAGS if f != "-ffp-contract=off")
if sys.argv[1] == "portable-v2":
    fused._cpu_flags = set
spec, traj, key = envs.resolve("gymnax:CartPole-v1"), episode(), jax.random.PRNGKey(1)
cfg = TrainConfig(env="gymnax:CartPole-v1", kernel="fused")
algo = make_algorithm(cfg, spec)
one = algo.init(jax.random.PRNGKey(0))
ten = jax.vmap(algo.init)(jax.random.split(jax.random.PRNGKey(0), 10))
out = {}
for name, f, state, seeds in [
    ("1 seed", jax.jit(algo.update), one, 1),
    ("10 seeds", jax.jit(jax.vmap(algo.update, in_axes=(0, None, None, None))), ten, 10),
]:
    jax.block_until_ready(f(state, traj, jnp.int32(0), key))
    best = 0.0
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(10 if seeds == 1 else 2):
            new, _ = f(state, traj, jnp.int32(0), key)
        jax.block_until_ready(new)
        best = max(best, (10 if seeds == 1 else 2) * T * seeds / (time.perf_counter() - t))
    out[name] = best
out["build"] = fused.build_record()
print(json.dumps(out))
"""

WHOLE = """
import sys
from bcrl.algos import fused
if sys.argv[1] == "old":
    fused.FLAGS = tuple(f for f in fused.FLAGS if f != "-ffp-contract=off")
if sys.argv[1] == "portable-v2":
    fused._cpu_flags = set
from bcrl.cli import main
raise SystemExit(main(sys.argv[2:]))
"""


def _env(build: str, cache: str) -> dict:
    return {
        **os.environ,
        "BCRL_KERNEL_BUILD": "native" if build in ("native", "old") else "portable",
        "BCRL_CACHE_DIR": cache,
    }


def per_step(build: str, cache: str) -> dict:
    done = subprocess.run(
        [sys.executable, "-c", PER_STEP, build],
        capture_output=True,
        text=True,
        env=_env(build, cache),
        check=True,
    )
    return json.loads(done.stdout.strip().splitlines()[-1])


def whole(build: str, cache: str, episodes: int) -> float:
    """env steps/s of a fresh `bcrl train` process, timed from the shell."""
    with tempfile.TemporaryDirectory() as d:
        args = [
            "train", "--env", "gymnax:CartPole-v1", "--episodes", str(episodes), "--seeds",
            "0-9", "--out", d + "/run", "--no-progress",
        ]  # fmt: skip
        t = time.perf_counter()
        subprocess.run(
            [sys.executable, "-c", WHOLE, build, *args],
            env=_env(build, cache),
            check=True,
            capture_output=True,
        )
        elapsed = time.perf_counter() - t
        import pandas as pd

        steps = int(pd.read_parquet(d + "/run/metrics.parquet")["length"].sum())
    return steps / elapsed


def summary(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--with-old", action="store_true")
    p.add_argument("--out", default="benchmarks/kernel_build.json")
    args = p.parse_args(argv)
    builds = ["portable", "portable-v2", "native", *(["old"] if args.with_old else [])]
    rates: dict = {b: {"1 seed": [], "10 seeds": [], "whole": []} for b in builds}
    records = {}
    with tempfile.TemporaryDirectory() as cache:
        for b in builds:  # each build compiled once, outside the clock
            records[b] = per_step(b, cache)["build"]
        for _ in range(args.repeats):
            for b in builds:
                r = per_step(b, cache)
                rates[b]["1 seed"].append(r["1 seed"])
                rates[b]["10 seeds"].append(r["10 seeds"])
            for b in builds:
                rates[b]["whole"].append(whole(b, cache, args.episodes))
    out = {
        "load_before": os.getloadavg()[0],
        "repeats": args.repeats,
        "whole_process": f"bcrl train, gymnax CartPole-v1, 10 seeds, {args.episodes} episodes",
        "per_step": "500-step episode, REINFORCE with baseline, 2x128 ReLU, Adam",
        "builds": {
            b: {"record": records[b], **{k: summary(v) for k, v in rates[b].items()}}
            for b in builds
        },  # fmt: skip
        "cpu": _cpu(),
    }
    med = {b: {k: out["builds"][b][k]["median"] for k in rates[b]} for b in builds}
    out["portable_over_native"] = {k: med["portable"][k] / med["native"][k] for k in med["native"]}
    if "old" in med:
        out["portable_over_old"] = {k: med["portable"][k] / med["old"][k] for k in med["old"]}
    out["load_after"] = os.getloadavg()[0]
    write_result(out, args.out)
    return 0


def _cpu() -> str | None:
    from bcrl.io.provenance import machine

    return machine()["cpu"]


def markdown_table(out: dict) -> list[str]:
    """The results as docs/benchmarks.md shows them (a test compares the two)."""
    rows = [
        "| build | -march | updates/s, 1 seed | updates/s, 10 seeds | whole process, env steps/s |",
        "|---|---|---:|---:|---:|",
    ]
    for b, r in out["builds"].items():
        cells = [
            f"{r[k]['median']:,.0f} ({r[k]['min']:,.0f}-{r[k]['max']:,.0f})"
            for k in ("1 seed", "10 seeds", "whole")
        ]
        name = {
            "old": "native, contraction on (the flags before portability)",
            "portable-v2": "portable, on a CPU without AVX2",
        }.get(b, b)
        rows.append(f"| {name} | {r['record']['march']} | " + " | ".join(cells) + " |")
    ratio = out["portable_over_native"]
    rows.append(
        f"| portable / native | | {ratio['1 seed']:.2f}x | {ratio['10 seeds']:.2f}x | "
        f"{ratio['whole']:.2f}x |"
    )
    if "portable_over_old" in out:
        ratio = out["portable_over_old"]
        rows.append(
            f"| portable / before | | {ratio['1 seed']:.2f}x | {ratio['10 seeds']:.2f}x | "
            f"{ratio['whole']:.2f}x |"
        )
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
