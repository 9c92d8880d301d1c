"""What `bcrl train` and `bcrl compare` print: per run, seeds solved, episodes-to-solve, mean
return and final 100-episode return as IQMs with 95% CIs; between two runs, the differences."""

from __future__ import annotations

import numpy as np

from bcrl.analysis import stats
from bcrl.metrics import WINDOW, solved_episode


def _scores(result):
    """Per seed: episodes-to-solve (None: not solved), mean return, final-window return."""
    thr = result.spec.solve_threshold
    out = []
    for _, g in result.metrics.groupby("seed"):
        r = g.sort_values("episode")["return"].to_numpy()
        out.append((solved_episode(r, thr), r.mean(), r[-min(WINDOW, len(r)) :].mean()))
    return out


def _ci(x) -> str:
    x = np.asarray(x, float)
    if len(x) == 1:
        return f"{x[0]:.1f}"
    p, lo, hi = stats.iqm_ci(x)
    return f"{p:.1f} [{lo:.1f}, {hi:.1f}]"


def lines(results: dict) -> list[str]:
    """label -> TrainResult; the table, then each run's difference from the first."""
    first = next(iter(results.values()))
    thr, n_ep = first.spec.solve_threshold, first.config.episodes
    final_w = min(WINDOW, n_ep)
    solve_head = (
        f"solved (MA{WINDOW} >= {thr:g})"
        if thr is not None
        else "solved (this env has no threshold)"
    )
    out = [
        f"{'':<12} {solve_head:<26} {'episodes-to-solve':<22} {'mean return':<22} "
        f"{f'final {final_w}-ep return':<22}",
    ]
    per = {}
    for label, res in results.items():
        s = _scores(res)
        per[label] = s
        solved = [e for e, _, _ in s if e is not None]
        to_solve = [e if e is not None else n_ep for e, _, _ in s]  # unsolved: the budget
        solve_text = _ci(to_solve) if thr is not None else "-"
        out.append(
            f"{label:<12} {f'{len(solved)}/{len(s)} seeds':<26} {solve_text:<22} "
            f"{_ci([m for _, m, _ in s]):<22} {_ci([f for _, _, f in s]):<22}"
        )
    out.append(
        "IQM over seeds [95% bootstrap CI]; an unsolved seed counts at the budget "
        f"({n_ep} episodes)."
    )
    labels = list(results)
    if len(labels) >= 2 and min(len(v) for v in per.values()) >= 2:
        base = "forward" if "forward" in per else labels[0]
        for label in labels:
            if label == base:
                continue
            d_mean = stats.difference_ci(
                np.array([m for _, m, _ in per[label]]), np.array([m for _, m, _ in per[base]])
            )
            d_final = stats.difference_ci(
                np.array([f for _, _, f in per[label]]), np.array([f for _, _, f in per[base]])
            )
            out.append(
                f"{label} - {base}: mean return {_fmt(d_mean)}, final return {_fmt(d_final)}"
                + ("" if (d_mean[1] > 0) or (d_mean[2] < 0) else " (the CI includes 0)")
            )
    return out


def _fmt(d) -> str:
    return f"{d[0]:+.1f} [{d[1]:+.1f}, {d[2]:+.1f}]"
