"""Can the reports' CIs come from a plain NumPy bootstrap instead of rliable (#15 item 6)?

For every config of a store (default docs/reproduction), the IQM's 95% CI of the per-seed mean
returns by rliable (`stats.iqm_ci`) and by NumPy's percentile bootstrap over seeds
(`stats.bootstrap_iqm`, the same resampling for one task), and the probability of improvement
of each config over the next (rliable vs a NumPy bootstrap of the Mann-Whitney statistic).
Reports the largest difference of a CI end as a fraction of the CI's width, and how often the
rounded numbers a report prints (0 decimals) differ; beside it, the same for the NumPy bootstrap
with two random streams (the Monte Carlo error of 2,000 replicates).

    python -m benchmarks.stats_agreement [--store DIR] [--out FILE.json]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np


def numpy_poi(x, y, reps, k=0):
    """P(X > Y) + P(X = Y)/2 with a percentile bootstrap CI, resampling each side's seeds."""
    rng = np.random.default_rng(k)

    def poi(a, b):
        return ((a[:, :, None] > b[:, None, :]) + 0.5 * (a[:, :, None] == b[:, None, :])).mean(
            axis=(1, 2)
        )

    bx = rng.choice(x, (reps, len(x)))
    by = rng.choice(y, (reps, len(y)))
    b = poi(bx, by)
    lo, hi = np.quantile(b, [0.025, 0.975])
    return float(poi(x[None], y[None])[0]), float(lo), float(hi)


def main(argv=None) -> int:
    from bcrl.analysis import stats
    from bcrl.analysis.store_runs import configs_in

    p = argparse.ArgumentParser()
    p.add_argument("--store", default="docs/reproduction")
    p.add_argument("--out", default="benchmarks/stats_agreement.json")
    args = p.parse_args(argv)
    scores = [
        np.array([m["return"].mean() for _, _, m in runs])
        for runs in configs_in(Path(args.store)).values()
        if len(runs) >= 5
    ]
    worst_iqm = worst_poi = noise = 0.0
    printed_iqm = printed_poi = 0
    for i, x in enumerate(scores):
        a, b = stats.iqm_ci(x), stats.bootstrap_iqm(x)
        width = max(a[2] - a[1], 1e-9)
        worst_iqm = max(worst_iqm, max(abs(a[1] - b[1]), abs(a[2] - b[2])) / width)
        printed_iqm += [round(v) for v in a] != [round(v) for v in b]
        other = stats.bootstrap_iqm(x, k=1)  # the same method, another random stream
        noise = max(noise, max(abs(other[1] - b[1]), abs(other[2] - b[2])) / width)
        y = scores[(i + 1) % len(scores)]
        c, d = stats.probability_of_improvement(x, y), numpy_poi(x, y, stats.BOOTSTRAP_REPS)
        worst_poi = max(worst_poi, abs(c[0] - d[0]), abs(c[1] - d[1]), abs(c[2] - d[2]))
        printed_poi += [round(v, 2) for v in c] != [round(v, 2) for v in d]
    out = {
        "store": args.store,
        "configs": len(scores),
        "bootstrap_reps": stats.BOOTSTRAP_REPS,
        "iqm_ci_worst_end_difference_over_ci_width": round(worst_iqm, 4),
        "iqm_ci_printed_differently": printed_iqm,
        "numpy_seed_0_vs_1_worst_end_difference_over_ci_width": round(noise, 4),
        "poi_worst_difference": round(worst_poi, 4),
        "poi_printed_differently_2_decimals": printed_poi,
    }
    print(json.dumps(out, indent=2))
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
