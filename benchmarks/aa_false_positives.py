"""How often the verdict rule finds a difference where there is none (#43 item 3): A/A
comparisons from the committed stores, with no new training.

- halves: every config with runs on all of the evaluation seeds 0-9 is split into seeds 0-4
  and 5-9, two independent samples of one arm, compared as backward against another arm is
  (`analysis.compare`: IQM difference of the mean return, BCa and percentile intervals,
  Holm-adjusted within a family) at n = 5 a side; the same for the arms that learned
  (`analysis.compare.learned` on their ten seeds); and all of them under the rule as the
  reports apply it, where a comparison in which neither half learned gets no verdict and
  leaves the family;
- kernels: the same config trained by the fused kernel (docs/demo) and by the JAX path
  (docs/reproduction) on the same seeds 0-4, whose trajectories agree to float32 rounding at
  first and then separate, at n = 5.

Reported: the share of A/A comparisons called *clear* and *weak* when each is a family of its
own (the rule at its least strict), and the share of families of 16 (the size of the README's
finding table) with any *clear*. n = 10 a side needs 20 seeds of one arm; no store has them.

    python -m benchmarks.aa_false_positives [--out FILE]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from bcrl.analysis import compare
from bcrl.config import TrainConfig
from bcrl.io import store
from benchmarks import write_result

ROOT = Path(__file__).resolve().parents[1]
STORES = ("docs/reproduction", "docs/mechanism", "docs/beyond")
FAMILY = 16


def _metrics(root: Path, cfg: TrainConfig, seeds) -> list | None:
    out = []
    for s in seeds:
        got = store.read_run(root, cfg, s)
        if got is None:
            return None
        out.append(got[1])
    return out


def _mean_returns(root: Path, cfg: TrainConfig, seeds) -> np.ndarray | None:
    ms = _metrics(root, cfg, seeds)
    return None if ms is None else np.array([float(m["return"].mean()) for m in ms])


def halves(learners_only: bool = False, rule: bool = False) -> list[compare.Difference]:
    """Seeds 0-4 against 5-9 of every config that has all ten; `learners_only`: of the configs
    whose arm learned (on all ten seeds); `rule`: each half's `learned` goes with its
    difference, so the verdict rule leaves out the comparisons where neither half learned."""
    diffs, seen = [], set()
    for name in STORES:
        root = ROOT / name
        for cfg, seed, _ in store.stored_runs(root):
            key = store.config_key(cfg)
            if seed != 0 or key in seen:
                continue
            seen.add(key)
            ms = _metrics(root, cfg, range(10))
            if ms is None:
                continue
            returns = [m["return"].to_numpy() for m in ms]
            floor = compare.learned_floor(cfg.env)
            if learners_only and not compare.learned(returns, floor):
                continue
            means = np.array([float(r.mean()) for r in returns])
            learned = (compare.learned(returns[:5], floor), compare.learned(returns[5:], floor))
            diffs.append(compare.difference(means[:5], means[5:], learned if rule else None))
    return diffs


def kernels() -> list[compare.Difference]:
    diffs = []
    demo = ROOT / "docs/demo"
    for cfg, seed, _ in store.stored_runs(demo):
        if seed != 0 or cfg.granularity == "episode":
            continue
        fused = _mean_returns(demo, cfg, range(5))
        jax_path = _mean_returns(ROOT / "docs/reproduction", cfg.replace(kernel="jax"), range(5))
        if fused is not None and jax_path is not None:
            diffs.append(compare.difference(fused, jax_path))
    return diffs


def rates(diffs: list[compare.Difference]) -> dict:
    alone = [compare.holm([d])[0] for d in diffs]  # NEITHER_LEARNED counts as no word
    rng = np.random.default_rng(0)  # families drawn from the A/A comparisons
    families = [
        compare.holm([diffs[i] for i in rng.choice(len(diffs), FAMILY, replace=False)])
        for _ in range(200)
    ] if len(diffs) >= FAMILY else []  # fmt: skip
    return {
        "comparisons": len(diffs),
        "clear_alone": alone.count(compare.CLEAR) / len(diffs) if diffs else None,
        "weak_alone": alone.count(compare.WEAK) / len(diffs) if diffs else None,
        "families_of_16_with_a_clear": (
            sum(compare.CLEAR in f for f in families) / len(families) if families else None
        ),
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="benchmarks/aa_false_positives.json")
    args = p.parse_args(argv)
    out = {
        "halves_n5": rates(halves()),
        "halves_of_learners_n5": rates(halves(learners_only=True)),
        "halves_under_the_rule_n5": rates(halves(rule=True)),
        "fused_vs_jax_n5": rates(kernels()),
    }
    write_result(out, args.out)
    return 0


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}%"


def markdown_table(out: dict) -> list[str]:
    """The results as docs/guide/tuning.md shows them (a test compares the two)."""
    rows = [
        "| A/A comparisons | n | count | *clear* (family of 1) | *weak* (family of 1) | "
        "families of 16 with a *clear* |",
        "|---|---|---:|---:|---:|---:|",
    ]
    names = {
        "halves_n5": "one arm, seeds 0-4 vs 5-9",
        "halves_of_learners_n5": "the same, arms that learned",
        "halves_under_the_rule_n5": "the same, all arms, neither-learned left out",
        "fused_vs_jax_n5": "fused vs JAX path",
    }
    for key, label in names.items():
        r = out[key]
        rows.append(
            f"| {label} | 5 | {r['comparisons']} | {_pct(r['clear_alone'])} | "
            f"{_pct(r['weak_alone'])} | {_pct(r['families_of_16_with_a_clear'])} |"
        )
    return rows


if __name__ == "__main__":
    raise SystemExit(main())
