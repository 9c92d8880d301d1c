"""Do the reports' statistics (bcrl.stats: scipy's vectorized percentile bootstrap) agree
with rliable's, and at what cost each?

For every config of a store (default docs/reproduction) with >= 5 seeds: the IQM's 95% CI of the
per-seed mean returns, and the probability of improvement of each config over the next, once by
rliable 1.2 (the reference; its stratified bootstrap over one task resamples runs) and once by
bcrl. Reports the largest difference of a CI end as a fraction of the CI's width, how often the
rounded numbers a report prints differ, and beside it the same for bcrl with two random streams
(the Monte Carlo error of 2,000 replicates); and the seconds per interval of each, side by side.

    python -m benchmarks.stats_agreement [--store DIR] [--out FILE.json]   (needs the bench extra)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np


def rliable_iqm_ci(x, reps):
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(0)  # rliable 1.2 draws from NumPy's global RNG, not from random_state
    point, ci = rly.get_interval_estimates(
        {"x": np.asarray(x, float).reshape(-1, 1)},
        lambda s: np.array([metrics.aggregate_iqm(s)]),
        reps=reps,
        random_state=np.random.RandomState(0),
    )
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def rliable_poi(x, y, reps):
    from rliable import library as rly
    from rliable import metrics

    np.random.seed(0)
    point, ci = rly.get_interval_estimates(
        {"p": [np.asarray(x, float).reshape(-1, 1), np.asarray(y, float).reshape(-1, 1)]},
        lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
        reps=reps,
        random_state=np.random.RandomState(0),
    )
    return float(point["p"][0]), float(ci["p"][0, 0]), float(ci["p"][1, 0])


def main(argv=None) -> int:
    import warnings

    from bcrl import stats
    from bcrl.analysis.store_runs import configs_in

    warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
    p = argparse.ArgumentParser()
    p.add_argument("--store", default="docs/reproduction")
    p.add_argument("--out", default="benchmarks/stats_agreement.json")
    args = p.parse_args(argv)
    scores = [
        np.array([m["return"].mean() for _, _, m in runs])
        for runs in configs_in(Path(args.store)).values()
        if len(runs) >= 5
    ]
    reps = stats.BOOTSTRAP_REPS
    worst_iqm = worst_poi = noise = 0.0
    printed_iqm = printed_poi = 0
    seconds = {"rliable": 0.0, "bcrl": 0.0}
    for i, x in enumerate(scores):
        y = scores[(i + 1) % len(scores)]
        t0 = time.perf_counter()
        a, c = rliable_iqm_ci(x, reps), rliable_poi(x, y, reps)
        t1 = time.perf_counter()
        b, d = stats.iqm_ci(x), stats.probability_of_improvement(x, y)
        seconds["rliable"] += t1 - t0
        seconds["bcrl"] += time.perf_counter() - t1
        width = max(a[2] - a[1], 1e-9)
        worst_iqm = max(worst_iqm, max(abs(a[1] - b[1]), abs(a[2] - b[2])) / width)
        printed_iqm += [round(v) for v in a] != [round(v) for v in b]
        other = stats.iqm_ci(x, k=1)  # the same method, another random stream
        noise = max(noise, max(abs(other[1] - b[1]), abs(other[2] - b[2])) / width)
        worst_poi = max(worst_poi, abs(c[0] - d[0]), abs(c[1] - d[1]), abs(c[2] - d[2]))
        printed_poi += [round(v, 2) for v in c] != [round(v, 2) for v in d]
    n = 2 * len(scores)
    out = {
        "store": args.store,
        "configs": len(scores),
        "bootstrap_reps": reps,
        "iqm_ci_worst_end_difference_over_ci_width": round(worst_iqm, 4),
        "iqm_ci_printed_differently": printed_iqm,
        "bcrl_seed_0_vs_1_worst_end_difference_over_ci_width": round(noise, 4),
        "poi_worst_difference": round(worst_poi, 4),
        "poi_printed_differently_2_decimals": printed_poi,
        "seconds_per_interval_rliable": round(seconds["rliable"] / n, 4),
        "seconds_per_interval_bcrl": round(seconds["bcrl"] / n, 5),
        "rliable_over_bcrl_time": round(seconds["rliable"] / seconds["bcrl"], 1),
    }
    print(json.dumps(out, indent=2))
    Path(args.out).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
