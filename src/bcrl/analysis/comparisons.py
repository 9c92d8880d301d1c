"""The comparison tables of a paper/mechanism/beyond report: which runs of a panel are compared
(backward against every other order of its panel, and at tuned rates against the one-step-per-
episode reference), the family's table, the three-way headline, and the near-tie repeats at
the runner-up rates. The verdict rule itself is `compare.py`'s; the report's text, `report.py`.
"""

from __future__ import annotations

import dataclasses

from bcrl import stats
from bcrl.analysis import compare
from bcrl.analysis.data import StoreData
from bcrl.config import TrainConfig
from bcrl.experiments.spec import Experiment, Run

_fmt = compare.fmt_ci


COMPARISON_RULE = (
    "each backward run against every other run of its panel whose config differs only in "
    "the order (and, at tuned rates, the learning rates; DQN-EBU's control is uniform-replay "
    "DQN), and at tuned rates also against the same algorithm with one optimizer step per "
    "episode (the standard update) at its own tuned rate. " + compare.RULE + " Near-ties: "
    "where an arm's chosen rate is a near-tie with its runner-up on the tuning seeds (see the "
    "Tuning sections), the comparison is repeated with that arm at the runner-up rate, on the "
    "same evaluation seeds; the verdict is **fragile** when its direction there (a 95% "
    "interval above 0, below 0, or neither) differs, *near-tie untested* while that runner-up "
    "is not evaluated."
)


@dataclasses.dataclass(frozen=True)
class Comparison:
    """One row of a report's family of comparisons."""

    exp: str
    panel: str  # the panel's id
    title: str  # the panel's title
    label: str  # 'backward', 'backward vs random', ...
    other: str  # 'forward', 'random', 'one step per episode'
    diff: compare.Difference
    solve: str  # the episodes-to-solve difference, or 'n/a'
    # near-tie rule: (which arm moved to its runner-up rate, the difference there or None
    # while that runner-up is not evaluated)
    at_runner_up: tuple[tuple[str, compare.Difference | None], ...] = ()

    def fragile(self) -> str:
        """'' or the note of a verdict that the runner-up rates change (or may change)."""
        moved = [
            f"{what}: {compare.interval_text(d, _digits(d))}"
            for what, d in self.at_runner_up
            if d is not None and compare.side(d) != compare.side(self.diff)
        ]
        untested = [what for what, d in self.at_runner_up if d is None]
        if moved:
            return "; **fragile** (" + "; ".join(moved) + ")"
        if untested:
            return "; near-tie untested (" + ", ".join(untested) + " not evaluated)"
        return "; holds at the runner-up rates" if self.at_runner_up else ""


def comparisons(
    data: StoreData, exp: Experiment, panel, with_reference: bool, runner_up: dict | None = None
) -> list[Comparison]:
    """Each (backward, other) pair of the panel by the rule above; with_reference adds each
    backward run against the panel's one-step-per-episode reference. runner_up (chosen config
    -> the arm at its near-tie runner-up rate) gives each pair again with one arm moved."""
    runner_up = runner_up or {}

    def moved(run, to: TrainConfig):
        try:
            alt = data.run(Run(run.label, to))
        except KeyError:
            return None
        return alt if len(alt.metrics) == len(run.metrics) else None

    runs = dict(data.panel_runs(exp.name, panel.id))
    ref = data.reference(exp.name, panel.id) if with_reference else None
    out = []
    for label, bwd in runs.items():
        if bwd.config.order != "backward":
            continue
        prefix = label[: -len("backward")] if label.endswith("backward") else ""
        others = [
            (other_label.removeprefix(prefix), other)
            for other_label, other in runs.items()
            if other_label != label and compare.order_pair(bwd.config, other.config)
        ]
        if ref is not None and ref.config.algo == bwd.config.algo:
            others.append(("one step per episode", ref))
        for other_label, other in others:
            solve = (
                _fmt(*stats.difference_ci(bwd.solve, other.solve))
                + (" env steps" if bwd.solve_unit != "episodes" else "")
                if bwd.threshold is not None
                else "n/a"
            )
            d = compare.difference(bwd.mean_return, other.mean_return, (bwd.learned, other.learned))
            alts = []
            for side, run in (("backward", bwd), (other_label, other)):
                if run.config in runner_up:
                    to = runner_up[run.config]
                    alt = moved(run, to)
                    pair = (alt, other) if side == "backward" else (bwd, alt)
                    alts.append(
                        (
                            f"{side} at {to.lr:g}",
                            None
                            if alt is None
                            else compare.difference(pair[0].mean_return, pair[1].mean_return),
                        )
                    )
            out.append(
                Comparison(
                    exp.name, panel.id, panel.title, label, other_label, d, solve, tuple(alts)
                )
            )
    return out


def _digits(d: compare.Difference) -> int:
    return 3 if max(map(abs, d.ci())) < 1 else 1  # navix's and DeepSea's returns lie in [0, 1]


def comparison_lines(rows: list[Comparison], words: list[str]) -> list[str]:
    """The family's table: every comparison with its interval and verdict."""
    table = [
        f"| {r.exp} {r.title} | {r.label} vs {r.other} | "
        f"{compare.interval_text(r.diff, _digits(r.diff))} | "
        f"{_fmt(*r.diff.improvement, 2)} | {r.solve} | **{compare.verdict(r.diff, w)}**"
        f"{r.fragile()} |"
        for r, w in zip(rows, words, strict=True)
    ]
    return [
        "## Backward against the other orders",
        "",
        f"Rule: {COMPARISON_RULE}",
        "",
        compare.family_line([r.diff for r in rows]),
        "",
        "| panel | comparison | mean-return difference, IQM [95% BCa CI] | "
        "P(backward > other) | episodes-to-solve difference | verdict |",
        "|---|---|---|---|---|---|",
        *table,
        "",
    ]


HEADLINE_OTHERS = ("forward", "random", "one step per episode")


def headline_lines(rows: list[Comparison], words: list[str], tuned: set[str]) -> list[str]:
    """The three-way headline of every tuned panel: backward against forward, random order and
    the standard one-update-per-episode algorithm, each at its tuned rate (the family's
    verdicts, so the words match the table below)."""
    cells: dict[tuple[str, str], dict[str, str]] = {}
    for r, w in zip(rows, words, strict=True):
        if r.exp in tuned and r.label == "backward" and r.other in HEADLINE_OTHERS:
            word = compare.verdict(r.diff, w)
            text = f"{compare.interval_text(r.diff, _digits(r.diff))}: {word}{r.fragile()}"
            cells.setdefault((r.exp, r.title), {})[r.other] = text
    if not cells:
        return []
    return [
        "## In short: backward at its tuned rate against the others at theirs",
        "",
        "Mean return over all episodes, IQM(backward) - IQM(other) [95% BCa CI] across seeds, "
        "with the verdict of the family of comparisons below (Holm-adjusted).",
        "",
        "| panel | vs forward | vs random order | vs one step per episode |",
        "|---|---|---|---|",
        *(
            f"| {exp} {title} | " + " | ".join(c.get(o, "not run") for o in HEADLINE_OTHERS) + " |"
            for (exp, title), c in cells.items()
        ),
        "",
    ]


def verdict_frame(rows: list[Comparison], words: list[str]):
    """The family's comparisons as data: one row each, with both intervals, the p-value,
    P(backward > other), the verdict and the near-tie note (what `comparison_lines` prints)."""
    import pandas as pd

    return pd.DataFrame(
        [
            {
                "panel": r.panel,
                "backward": r.label,
                "other": r.other,
                "difference": r.diff.point,
                "bca_lo": r.diff.bca[0],
                "bca_hi": r.diff.bca[1],
                "percentile_lo": r.diff.percentile[0],
                "percentile_hi": r.diff.percentile[1],
                "p_value": r.diff.p_value,
                "p_improvement": r.diff.improvement[0],
                "seeds": r.diff.n,
                "verdict": compare.verdict(r.diff, w),
                "near_tie": r.fragile().removeprefix("; "),
            }
            for r, w in zip(rows, words, strict=True)
        ]
    )
