"""What `bcrl train` and `bcrl compare` print: per run, seeds solved, episodes-to-solve, mean
return and final 100-episode return as IQMs with 95% CIs; between two runs, the differences."""

from __future__ import annotations

import numpy as np

from bcrl import stats
from bcrl.metrics import WINDOW, solved_episode


def _scores(result):
    """Per seed: episodes-to-solve (None: not solved), or with a step budget the env steps
    until then; mean return; final-window return."""
    thr = result.spec.solve_threshold
    by_steps = getattr(result.config, "total_steps", None) is not None
    out = []
    for _, g in result.metrics.groupby("seed"):
        g = g.sort_values("episode")
        r = g["return"].to_numpy()
        solved = solved_episode(r, thr)
        if by_steps and solved is not None:  # the steps taken by the solving episode's end
            solved = int(g["env_steps"].to_numpy()[solved - 1])
        out.append((solved, r.mean(), r[-min(WINDOW, len(r)) :].mean()))
    return out


def _ci(x) -> str:
    x = np.asarray(x, float)
    if len(x) == 1:
        return f"{x[0]:.1f}"
    p, lo, hi = stats.iqm_ci(x)
    return f"{p:.1f} [{lo:.1f}, {hi:.1f}]"


def lines(results: dict) -> list[str]:
    """label -> TrainResult; the table, then each run's difference from the first (forward
    where there is one), with the reports' verdict words (analysis/compare.py)."""
    from bcrl.analysis import compare

    first = next(iter(results.values()))
    thr, n_ep = first.spec.solve_threshold, first.config.episodes
    steps = getattr(first.config, "total_steps", None)
    budget, unit = (n_ep, "episodes") if steps is None else (steps, "env steps")
    final_w = min(WINDOW, n_ep)
    w = max(12, *(len(label) + 1 for label in results))  # long order names keep the columns
    cols = ["mean return", f"final {final_w}-ep return"]
    if thr is not None:
        cols = [f"solved (MA{WINDOW} >= {thr:g})", f"{unit.replace(' ', '-')}-to-solve", *cols]
    out = [f"{'':<{w}} " + " ".join(f"{c:<26}" for c in cols).rstrip()]
    per, learned = {}, {}
    for label, res in results.items():
        s = _scores(res)
        per[label] = s
        returns = [
            g.sort_values("episode")["return"].to_numpy() for _, g in res.metrics.groupby("seed")
        ]
        learned[label] = compare.learned(returns, compare.learned_floor(res.config.env))
        cells = [_ci([m for _, m, _ in s]), _ci([f for _, _, f in s])]
        if thr is not None:
            solved = [e for e, _, _ in s if e is not None]
            to_solve = [e if e is not None else budget for e, _, _ in s]  # unsolved: the budget
            cells = [f"{len(solved)}/{len(s)} seeds", _ci(to_solve), *cells]
        out.append(f"{label:<{w}} " + " ".join(f"{c:<26}" for c in cells).rstrip())
    n = min(len(v) for v in per.values())
    out.append(
        (
            "One seed: its own scores, no interval"
            if n == 1
            else f"IQM over {n} seeds [95% bootstrap CI]"
        )
        + (
            f"; an unsolved seed counts at the budget ({budget} {unit})."
            if thr is not None
            else "."
        )
    )
    labels = list(results)
    if len(labels) >= 2 and n >= 2:
        # backward against each other order, as in the reports; else each against the first
        subject = "backward" if "backward" in per else None
        pairs = (
            [(subject, o) for o in labels if o != subject]
            if subject
            else [(label, labels[0]) for label in labels[1:]]
        )

        def diff(a, b, k):
            return compare.difference(
                np.array([x[k] for x in per[a]]),
                np.array([x[k] for x in per[b]]),
                (learned[a], learned[b]),
            )

        means = [diff(a, b, 1) for a, b in pairs]
        words = compare.holm(means)
        for (a, b), d_mean, word in zip(pairs, means, words, strict=True):
            out.append(
                f"{a} - {b}: mean return {_fmt(d_mean.ci())}, final return "
                f"{_fmt(diff(a, b, 2).ci())}: {compare.verdict(d_mean, word, a)}"
            )
        size = compare.family_size(means)
        family = f", Holm-adjusted over the {size}" if size > 1 else ""
        out.append(
            f"Differences: IQM(a) - IQM(b) [95% BCa CI]; verdict on the mean return{family} "
            f"(clear / weak / no clear difference; none under {compare.MIN_SEEDS} seeds or "
            "where neither arm learned)."
        )
    return out


def _fmt(d) -> str:
    return f"{d[0]:+.1f} [{d[1]:+.1f}, {d[2]:+.1f}]"
