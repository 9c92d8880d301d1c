"""The floor of a reproduction on this machine (issue #4, target 3), from its run store.

    python -m benchmarks.floor docs/reproduction [--updates-json benchmarks/results.json]
        [--spec fig2-tuned --spec fig3-tuned ...]

Sums, over every finished run in the store, the environment steps (per backend) and the
optimizer steps (each weighted by its network's parameter count relative to 2x128, since an
update's cost is its bytes moved; see roofline.py), measures the raw step rate of the fastest
backend of each env once (random actions, no learning), takes the per-step update rate from the
benchmark's results, and divides the sum of both times by the 2 cores. `--spec NAME` (repeatable)
counts only the runs of those experiment specs (their tuning runs included). The floor assumes
perfect use of both cores and no compile time; the achieved wall time is printed beside it.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pandas as pd

from benchmarks.roofline import update_cost

CORES = 2


def spec_keys(root: Path, names) -> set[str]:
    """The store keys of the configs of experiment specs `names` that are in the store."""
    from bcrl.experiments.spec import load
    from bcrl.experiments.tuning import stored_configs
    from bcrl.io import store

    return {store.config_key(c) for n in names for c in stored_configs(root, load(n))}


def store_totals(root: Path, keys: set[str] | None = None) -> dict:
    """{env id: {"steps", "updates" (2x128-equivalent), "runs", "batches" (seed batch ->
    its wall seconds)}} over the finished runs (of the configs `keys`, if given)."""
    base = update_cost()["parameters"]
    totals = defaultdict(lambda: {"steps": 0, "updates": 0.0, "runs": 0, "batches": {}})
    for run_json in sorted(Path(root).glob("runs/*/seed_*/run.json")):
        if keys is not None and run_json.parent.parent.name not in keys:
            continue
        rec = json.loads(run_json.read_text())
        cfg, env = rec["config"], rec["env"]
        m = pd.read_parquet(run_json.parent / "metrics.parquet", columns=["length", "updates"])
        weight = update_cost(env["obs_dim"], env["n_actions"], cfg["hidden"])["parameters"] / base
        t = totals[cfg["env"]]
        t["steps"] += int(m["length"].sum())
        t["updates"] += float(m["updates"].sum()) * weight
        t["runs"] += 1
        batch = (run_json.parent.parent.name, tuple(rec.get("batch_seeds", [rec["seed"]])))
        t["batches"][batch] = rec.get("batch_wall_time_s", 0.0)
    return dict(totals)


def raw_step_rate(env_id: str, steps: int = 20_000) -> float:
    """Env steps/s with random actions: gymnax ids compiled (10 envs vmapped), Gymnasium ids on
    the host (one env)."""
    if env_id.startswith("gymnax:"):
        import gymnax
        import jax

        env, params = gymnax.make(env_id.removeprefix("gymnax:").split("?")[0])
        n = 10

        @jax.jit
        def run(key):
            keys = jax.random.split(key, n)
            _, states = jax.vmap(env.reset, in_axes=(0, None))(keys, params)

            def body(c, k):
                ks = jax.random.split(k, n)
                acts = jax.vmap(lambda kk: env.action_space(params).sample(kk))(ks)
                _, s, r, *_ = jax.vmap(env.step, in_axes=(0, 0, 0, None))(ks, c, acts, params)
                return s, r.sum()

            return jax.lax.scan(body, states, jax.random.split(key, steps // n))[1].sum()

        run(jax.random.PRNGKey(0)).block_until_ready()
        t0 = time.perf_counter()
        run(jax.random.PRNGKey(1)).block_until_ready()
        return steps / (time.perf_counter() - t0)
    import gymnasium as gym

    env = gym.make(env_id)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(int(rng.integers(env.action_space.n)))
        if term or trunc:
            env.reset()
    return steps / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("store")
    ap.add_argument("--updates-json", default="benchmarks/results.json")
    ap.add_argument("--spec", action="append", default=None, help="only this spec's runs")
    args = ap.parse_args()
    rows = json.loads(Path(args.updates_json).read_text())["rows"]
    update_rate = max(
        r["median"] for r in rows if r["contender"].startswith("bcrl") and r["unit"] == "updates/s"
    )
    root = Path(args.store)
    totals = store_totals(root, spec_keys(root, args.spec) if args.spec else None)
    floor_s = 0.0
    for env_id, t in totals.items():
        rate = raw_step_rate(env_id)
        env_s, upd_s = t["steps"] / rate, t["updates"] / update_rate
        floor_s += (env_s + upd_s) / CORES
        print(
            f"{env_id}: {t['runs']} runs, {t['steps']:.3g} env steps at {rate:,.0f}/s "
            f"({env_s:,.0f} s), {t['updates']:.3g} updates (2x128-equivalent) at "
            f"{update_rate:,.0f}/s ({upd_s:,.0f} s)"
        )
    # each seed batch's wall time (resumed batches include the time before their checkpoint)
    achieved = sum(sum(t["batches"].values()) for t in totals.values())
    print(f"floor on {CORES} cores: {floor_s / 60:,.1f} min")
    print(
        f"achieved: {achieved / 60:,.1f} min of training summed over seed batches "
        f"({achieved / CORES / 60:,.1f} min if both cores were always busy)"
    )


if __name__ == "__main__":
    main()
