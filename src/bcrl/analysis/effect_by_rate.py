"""The order effect as a curve over the rate grid (#43), not at one tuned point: wherever two
orders of the same arm were trained at the same learning rates, IQM(backward) - IQM(other) of
the mean return (area under the curve) and of the final-100 return at each rate, with the 95%
BCa interval across seeds; a table, a figure and a headline that says where the sign holds.

An arm learned at a rate by `compare.learned` (its last episodes' return clearly above its
first's), the rule that also keeps comparisons of two idle arms out of a family. The headline
counts the rates where both arms learned; a rate where only one did is named apart (backward
rescuing forward's collapse, say); a rate where neither did says nothing and is only shown.
Tuning seeds give the curve for every tuned panel (each grid rate is trained there); a panel
whose arms are orders x rates gives it on the evaluation seeds."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bcrl import stats
from bcrl.analysis.compare import LEARNED_RULE, MIN_SEEDS, fmt_ci
from bcrl.analysis.data import PanelRun, StoreData
from bcrl.experiments.spec import Run
from bcrl.registry import ALGORITHMS

SCORES = (("mean", "mean return"), ("final", "final-100 return"))


@dataclass(frozen=True)
class Point:
    lr: float
    mean: tuple[float, float, float]  # IQM(backward) - IQM(other), lower, upper
    final: tuple[float, float, float]
    learned: tuple[bool, bool]  # (backward, the other) learned at this rate
    seeds: int  # the fewer of the two arms'


@dataclass(frozen=True)
class Curve:
    panel: str  # the panel's title
    other: str  # the order backward is compared with
    seeds: str  # which seeds: "tuning seeds 100-104" or "evaluation seeds 0-9"
    points: tuple[Point, ...]


def curves(grid: dict[str, dict[float, PanelRun]], panel: str, seeds: str) -> list[Curve]:
    """grid: order -> rate -> runs of one arm. A curve per order compared with backward, over
    the rates both were trained at (two or more)."""
    if "backward" not in grid:
        return []
    back = grid["backward"]
    out = []
    first = [o for o in ("forward", "random") if o in grid]  # then controls (uniform DQN)
    for other in first + sorted(set(grid) - {"backward", *first}):
        rates = sorted(set(back) & set(grid[other]))
        if len(rates) < 2:
            continue
        points = []
        for lr in rates:
            b, o = back[lr], grid[other][lr]
            points.append(
                Point(
                    lr,
                    stats.difference_ci(b.mean_return, o.mean_return),
                    stats.difference_ci(b.final, o.final),
                    (b.learned, o.learned),
                    min(len(b.metrics), len(o.metrics)),
                )
            )
        out.append(Curve(panel, other, seeds, tuple(points)))
    return out


def _arm_and_line(cfg):
    """(the arm a run belongs to, its line in the arm's grid): the config less its order and
    rate, and its order; an order-free control (uniform DQN beside DQN-EBU) belongs to the
    algorithm it controls, on a line named after itself."""
    treated = next((a.name for a in ALGORITHMS.values() if a.control == cfg.algo), None)
    line = cfg.order if treated is None else cfg.algo
    arm = cfg.replace(algo=treated or cfg.algo, order="forward", lr=1.0, value_lr=None)
    return arm.replace(seeds=(0,)), line


def panel_grid(runs: dict[str, PanelRun]) -> dict[str, dict[float, PanelRun]] | None:
    """A panel whose runs are one arm at several orders x rates (the study specs; an
    order-free control beside it, uniform DQN beside DQN-EBU, is a line of its own): line ->
    rate -> run; None for any other panel."""
    arms = {_arm_and_line(r.config)[0] for r in runs.values()}
    if len(arms) != 1:
        return None
    grid: dict[str, dict[float, PanelRun]] = {}
    for r in runs.values():
        grid.setdefault(_arm_and_line(r.config)[1], {})[r.config.lr] = r
    # every order at two or more rates (a tuned panel has each order at its own one rate)
    return grid if len(grid) > 1 and all(len(g) > 1 for g in grid.values()) else None


def tuning_grids(root: Path, panel, tunings: dict) -> dict[str, dict[float, PanelRun]]:
    """A tuned panel's per-step arms on their tuning seeds: order -> rate -> the tuning runs
    (at the tuning budget), for the orders whose arms differ from backward's only in order."""
    by_order: dict[str, dict[float, PanelRun]] = {}
    arms = {}
    for r in panel.runs:
        t = tunings.get(r.config)
        if t is None or t.tune is None:
            continue
        data = StoreData(root, [], t.tune.seeds)
        rates = {}
        for lr in t.rates:
            cfg = t.tune.run_config(t.arm, lr)
            try:
                rates[lr] = data.run(Run(f"{r.label} {lr:g}", cfg))
            except KeyError:
                continue  # not trained yet
        arm, line = _arm_and_line(t.arm)
        arms[line], by_order[line] = arm, rates
    if "backward" not in arms:
        return {}
    return {o: g for o, g in by_order.items() if arms[o] == arms["backward"]}


def _who(p: Point, other: str) -> str:
    return {
        (True, True): "both",
        (True, False): "backward only",
        (False, True): f"{other} only",
        (False, False): "neither",
    }[p.learned]


def headline(c: Curve) -> str:
    """Where the sign of the mean-return difference holds over the rates where both arms
    learned, and what it is where only one did."""
    few = [p for p in c.points if p.seeds < MIN_SEEDS]  # no verdict word from so few
    counted = [p for p in c.points if p.seeds >= MIN_SEEDS]
    both = [p for p in counted if all(p.learned)]
    one = [p for p in counted if any(p.learned) and not all(p.learned)]
    parts = []
    if both:
        ahead = [f"{p.lr:g}" for p in both if p.mean[1] > 0]
        behind = [f"{p.lr:g}" for p in both if p.mean[2] < 0]
        positive = sum(p.mean[0] > 0 for p in both)
        parts.append(
            f"where both learned, clearly ahead at {len(ahead)} of {len(both)} rates"
            + (f" ({', '.join(ahead)})" if ahead else "")
            + f", clearly behind at {len(behind)}"
            + (f" ({', '.join(behind)})" if behind else "")
            + f", the estimate positive at {positive} of {len(both)}"
        )
    else:
        parts.append("no rate where both learned")
    for p in one:
        sign = (
            "clearly ahead"
            if p.mean[1] > 0
            else "clearly behind"
            if p.mean[2] < 0
            else "not clearly apart"
        )
        parts.append(f"at {p.lr:g} only {_who(p, c.other).split()[0]} learned: backward {sign}")
    neither = [f"{p.lr:g}" for p in counted if not any(p.learned)]
    if neither:
        parts.append(f"at {', '.join(neither)} neither learned")
    if few:
        parts.append(
            "left out for fewer than "
            f"{MIN_SEEDS} seeds: " + ", ".join(f"{p.lr:g} ({p.seeds})" for p in few)
        )
    text = "mean return: " + "; ".join(parts)
    if both:  # the other reading of "better", over the same rates; where it differs, said so
        f_ahead = [f"{p.lr:g}" for p in both if p.final[1] > 0]
        f_behind = [f"{p.lr:g}" for p in both if p.final[2] < 0]
        m_sides = [(p.mean[1] > 0) - (p.mean[2] < 0) for p in both]
        f_sides = [(p.final[1] > 0) - (p.final[2] < 0) for p in both]
        text += (
            f". Final-100 return, where both learned: clearly ahead at {len(f_ahead)} of "
            f"{len(both)}"
            + (f" ({', '.join(f_ahead)})" if f_ahead else "")
            + f", clearly behind at {len(f_behind)}"
            + (f" ({', '.join(f_behind)})" if f_behind else "")
            + ("" if m_sides == f_sides else " (the two scores disagree)")
        )
    return text


def lines(cs: list[Curve], png: Path | None) -> list[str]:
    """The section's text: per curve, its headline and a table of both scores at every rate."""
    if not cs:
        return []
    out = [
        "### Effect by rate",
        "",
        "IQM(backward) - IQM(other) at every rate both orders were trained at [95% BCa CI "
        "across seeds], the mean return over all episodes and the final-100 return. At each "
        f"rate, {LEARNED_RULE}; the headline counts the rates where both did. The intervals "
        "are per rate, not corrected across rates.",
        "",
    ]
    if png is not None:
        out += [f"![effect by rate]({png.name})", ""]
    for c in cs:
        out += [
            f"**{c.panel}**, backward - {c.other}, {c.seeds}: {headline(c)}.",
            "",
            "| lr | seeds | mean return | final-100 return | learned |",
            "|---|---|---|---|---|",
        ]
        for p in c.points:
            out.append(
                f"| {p.lr:g} | {p.seeds} | {fmt_ci(*p.mean, 1)} | {fmt_ci(*p.final, 1)} | "
                f"{_who(p, c.other)} |"
            )
        out.append("")
    return out


def plot(cs: list[Curve], path: Path) -> None:
    """One row per curve, one column per score: the difference against the rate (log), its
    band, the zero line; rates where an arm did not learn are hollow."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(
        len(cs), 2, figsize=(9, 2.6 * len(cs)), squeeze=False, constrained_layout=True
    )
    for row, c in zip(axes, cs, strict=True):
        lrs = np.array([p.lr for p in c.points])
        for ax, (key, name) in zip(row, SCORES, strict=True):
            d = np.array([getattr(p, key) for p in c.points])
            ax.axhline(0, color="0.5", lw=0.8)
            ax.fill_between(lrs, d[:, 1], d[:, 2], alpha=0.25)
            ax.plot(lrs, d[:, 0], "-", lw=1.2)
            filled = np.array([all(p.learned) for p in c.points])
            ax.plot(lrs[filled], d[filled, 0], "o", ms=4, color="C0")
            ax.plot(lrs[~filled], d[~filled, 0], "o", ms=4, mfc="none", color="C0")
            ax.set_xscale("log")
            ax.set_title(f"{c.panel}\nbackward - {c.other}, {name}", fontsize=8)
            ax.set_xlabel(f"learning rate ({c.seeds})", fontsize=8)
            ax.tick_params(labelsize=7)
    fig.savefig(path, dpi=110)
    plt.close(fig)
