"""Backward against another arm: which runs are compared, the difference and its intervals,
and the words a report may use for it. One rule, used by every report (paper figures,
mechanism, beyond, sweeps) and by `bcrl compare`.

A comparison is IQM(backward) - IQM(other) of the per-seed mean return over all episodes (the
area under the learning curve, which also ranks runs that never reach a threshold), with a
95% BCa bootstrap interval (the percentile one beside it where the two disagree on the side of
0). The comparisons of one report are one family, Holm-Bonferroni adjusted:

- **clear**: Holm's step-down test rejects 0 at family level 5%, with both the BCa and the
  percentile interval at the adjusted level excluding 0 on the same side (comparisons taken in
  the order of their bootstrap p-values);
- **weak**: a 95% interval excludes 0, unadjusted, but the comparison is not clear;
- **no clear difference**: neither 95% interval excludes 0;
- fewer than MIN_SEEDS seeds on a side: the intervals, but no verdict word.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bcrl import stats
from bcrl.config import TrainConfig

ALPHA = 0.05
MIN_SEEDS = 5  # fewer seeds per arm carry no verdict: 2 seeds give 3 distinct resamples

CLEAR, WEAK, NONE, TOO_FEW = "clear", "weak", "no clear difference", "too few seeds"

RULE = (
    "IQM(backward) - IQM(other) of the mean return over all episodes (the area under the "
    "learning curve); 95% BCa bootstrap interval across seeds (the percentile interval beside "
    "it where the two disagree on the side of 0). The rows of this table are one family, "
    "Holm-Bonferroni adjusted at 5% (taken in the order of their bootstrap p-values): "
    "**clear** when the adjusted test rejects 0 under both interval methods, *weak* when a "
    "95% interval excludes 0 unadjusted only, else no clear difference. Arms with fewer than "
    f"{MIN_SEEDS} seeds get no verdict. P(backward > other) is the probability of improvement "
    "(a run of backward scoring higher than a run of the other, ties counting 1/2) on the same "
    "scores."
)


@dataclass(frozen=True)
class Difference:
    """IQM(x) - IQM(y) over seeds, with what the verdict needs."""

    x: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    point: float
    bca: tuple[float, float]
    percentile: tuple[float, float]
    p_value: float
    improvement: tuple[float, float, float]  # P(x > y) [95% CI]

    @property
    def n(self) -> int:
        return min(len(self.x), len(self.y))

    @property
    def intervals_disagree(self) -> bool:
        """The BCa and percentile intervals fall on different sides of 0 (or one holds 0)."""
        return _side(*self.bca) != _side(*self.percentile)

    def ci(self) -> tuple[float, float, float]:
        return self.point, *self.bca

    def excludes_zero(self, level: float) -> int:
        """+1 / -1 when both intervals at confidence 1 - level lie above / below 0, else 0;
        from the p-value's 10x resamples, which resolve Holm's small levels."""
        reps = 10 * stats.BOOTSTRAP_REPS
        a, b = (
            _side(*stats.difference_ci(self.x, self.y, reps, method=m, level=1 - level)[1:])
            for m in ("BCa", "percentile")
        )
        return a if a == b else 0


def side(d: Difference) -> int:
    """+1 / -1 when a 95% interval (BCa or percentile) excludes 0 above / below, else 0: the
    verdict's direction, clear or weak."""
    return _side(*d.bca) or _side(*d.percentile)


def _side(lo: float, hi: float) -> int:
    return 1 if lo > 0 else -1 if hi < 0 else 0


def difference(x, y) -> Difference:
    x, y = np.asarray(x, float), np.asarray(y, float)
    point, lo, hi = stats.difference_ci(x, y)
    _, plo, phi = stats.difference_ci(x, y, method="percentile")
    return Difference(
        x,
        y,
        point,
        (lo, hi),
        (plo, phi),
        stats.difference_p_value(x, y),
        stats.probability_of_improvement(x, y),
    )


def _key(d: Difference) -> tuple[bytes, bytes]:
    return np.asarray(d.x).tobytes(), np.asarray(d.y).tobytes()


def holm(diffs: list[Difference], alpha: float = ALPHA) -> list[str]:
    """The strength word of each difference (CLEAR, WEAK, NONE or TOO_FEW), the family being
    `diffs` less those with too few seeds, a comparison of the same runs counted once (two
    panels that hold the same configs repeat one test, not two)."""
    first: dict = {}
    for i, d in enumerate(diffs):
        first.setdefault(_key(d), i)
    unique = sorted(set(first.values()))
    words = dict(zip(unique, _holm([diffs[i] for i in unique], alpha), strict=True))
    return [words[first[_key(d)]] for d in diffs]


def _holm(diffs: list[Difference], alpha: float) -> list[str]:
    words = [TOO_FEW if d.n < MIN_SEEDS else NONE for d in diffs]
    family = sorted(
        (i for i, w in enumerate(words) if w != TOO_FEW), key=lambda i: diffs[i].p_value
    )
    m, stopped = len(family), False
    for rank, i in enumerate(family):
        d = diffs[i]
        if not stopped and d.excludes_zero(alpha / (m - rank)) != 0:
            words[i] = CLEAR
            continue
        stopped = True  # Holm: the first comparison kept ends the rejections
        if _side(*d.bca) != 0 or _side(*d.percentile) != 0:
            words[i] = WEAK
    return words


def family_size(diffs: list[Difference]) -> int:
    """The comparisons Holm adjusts over: enough seeds, the same runs counted once."""
    return len({_key(d) for d in diffs if d.n >= MIN_SEEDS})


def family_line(diffs: list[Difference]) -> str:
    """The line above a family's table: how many tests Holm adjusted over."""
    n = family_size(diffs)
    if n == 0:
        return f"No verdicts: every comparison has fewer than {MIN_SEEDS} seeds a side."
    return f"Family: the {n} comparison{'s' if n != 1 else ''} of this table."


def verdict(d: Difference, strength: str, subject: str = "backward") -> str:
    """'backward better (clear)', 'backward worse (weak)', 'no clear difference', or the
    reason there is no verdict."""
    if strength == TOO_FEW:
        return f"{d.n} seeds: too few for a verdict"
    if strength == NONE:
        return NONE
    way = side(d) or (1 if d.point > 0 else -1)
    return f"{subject} {'better' if way > 0 else 'worse'} ({strength})"


def fmt_ci(point: float, lo: float, hi: float, digits: int = 0) -> str:
    """'point [lo, hi]': how every report prints an estimate with its interval."""
    return f"{point:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def interval_text(d: Difference, digits: int) -> str:
    """'point [lo, hi]' of the BCa interval, and the percentile one where they disagree."""
    text = f"{d.point:.{digits}f} [{d.bca[0]:.{digits}f}, {d.bca[1]:.{digits}f}]"
    if d.intervals_disagree:
        text += f" (percentile [{d.percentile[0]:.{digits}f}, {d.percentile[1]:.{digits}f}])"
    return text


# What may differ between a backward run and the run it is compared with: the order, and
# the rates each arm was tuned to; DQN-EBU's order-free control is uniform-replay DQN.
_PAIRED = {"order", "lr", "value_lr"}


def order_pair(backward: TrainConfig, other: TrainConfig, rates_may_differ: bool = True) -> bool:
    """Whether `other` is a control of `backward`: the same config but for the order (and,
    where each arm has its own tuned rate, the rates), or uniform-replay DQN beside DQN-EBU."""
    a, b = backward.result_fields().to_dict(), other.result_fields().to_dict()
    differ = {k for k in a if a[k] != b[k]}
    allowed = (_PAIRED if rates_may_differ else {"order"}) | (
        {"algo"} if {a["algo"], b["algo"]} == {"dqn-ebu", "dqn"} else set()
    )
    return "order" in differ and differ <= allowed
