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
- fewer than MIN_SEEDS seeds on a side: the intervals, but no verdict word;
- neither arm learned (`learned`): the intervals, no verdict, and out of the family, since a
  difference between two arms that stay where they started carries no information about the
  order (the A/A comparisons found every false *clear* there: benchmarks/aa_false_positives.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bcrl import stats
from bcrl.config import TrainConfig
from bcrl.registry import ALGORITHMS

ALPHA = 0.05
MIN_SEEDS = 5  # fewer seeds per arm carry no verdict: 2 seeds give 3 distinct resamples

CLEAR, WEAK, NONE, TOO_FEW = "clear", "weak", "no clear difference", "too few seeds"
NEITHER_LEARNED = "neither arm learned"

LEARNED_RULE = (
    "an arm learned when the IQM over seeds of its last W episodes' mean return less its "
    "first W's is clearly above 0 (95% bootstrap interval), W a fifth of the run, at most 100, "
    "and, on DeepSea, when its last W's IQM is above 0, which only the treasure pays"
)
RULE = (
    "IQM(backward) - IQM(other) of the mean return over all episodes (the area under the "
    "learning curve); 95% BCa bootstrap interval across seeds (the percentile interval beside "
    "it where the two disagree on the side of 0). The rows of this table are one family, "
    "Holm-Bonferroni adjusted at 5% (taken in the order of their bootstrap p-values): "
    "**clear** when the adjusted test rejects 0 under both interval methods, *weak* when a "
    "95% interval excludes 0 unadjusted only, else no clear difference. Arms with fewer than "
    f"{MIN_SEEDS} seeds get no verdict, and so does a comparison where neither arm learned "
    f"({LEARNED_RULE}): it is left out of the family. "
    "P(backward > other) is the probability of improvement "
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
    learned: tuple[bool, bool] | None = None  # (x, y) learned (`learned`); None: not known

    @property
    def n(self) -> int:
        return min(len(self.x), len(self.y))

    @property
    def neither_learned(self) -> bool:
        return self.learned == (False, False)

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


# Returns an arm must pass to have learned, where improving on its start is not enough.
# DeepSea: only the treasure pays more than 0; an arm that learns to avoid the move cost
# improves from -0.01 to 0 and still never finds it.
LEARNED_FLOORS = {"DeepSea-bsuite": 0.0}


def learned_floor(env_id: str) -> float | None:
    """The stated floor of an env (`gymnax:DeepSea-bsuite?size=10` -> 0.0), None for most."""
    return LEARNED_FLOORS.get(env_id.split(":", 1)[-1].split("?", 1)[0])


def learned(returns, floor: float | None = None) -> bool:
    """Whether an arm learned: per seed, the mean return of its last W episodes minus its first
    W's (W a fifth of the shortest run, at most 100, so short runs compare windows that do not
    overlap), and the IQM of those improvements clearly above 0 (its 95% bootstrap interval);
    where the env states a floor, the IQM of the last W's above it too. `returns`: one array
    of episode returns per seed."""
    returns = [np.asarray(r, float) for r in returns]
    w = max(1, min(100, min(len(x) for x in returns) // 5))
    last = np.array([x[-w:].mean() for x in returns])
    _, lo, _ = stats.iqm_ci(last - np.array([x[:w].mean() for x in returns]))
    return bool(lo > 0) and (floor is None or stats.iqm(last) > floor)


def difference(x, y, learned: tuple[bool, bool] | None = None) -> Difference:
    """IQM(x) - IQM(y) of per-seed scores; `learned` (each arm learned, where known) takes a
    comparison of two arms that learned nothing out of the family."""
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
        learned,
    )


def _key(d: Difference) -> tuple[bytes, bytes]:
    return np.asarray(d.x).tobytes(), np.asarray(d.y).tobytes()


def holm(diffs: list[Difference], alpha: float = ALPHA) -> list[str]:
    """The strength word of each difference (CLEAR, WEAK, NONE, TOO_FEW or NEITHER_LEARNED),
    the family being `diffs` less those with too few seeds or where neither arm learned, a
    comparison of the same runs counted once (two panels that hold the same configs repeat one
    test, not two)."""
    first: dict = {}
    for i, d in enumerate(diffs):
        first.setdefault(_key(d), i)
    unique = sorted(set(first.values()))
    words = dict(zip(unique, _holm([diffs[i] for i in unique], alpha), strict=True))
    return [words[first[_key(d)]] for d in diffs]


def _holm(diffs: list[Difference], alpha: float) -> list[str]:
    words = [
        TOO_FEW if d.n < MIN_SEEDS else NEITHER_LEARNED if d.neither_learned else NONE
        for d in diffs
    ]
    family = sorted((i for i, w in enumerate(words) if w == NONE), key=lambda i: diffs[i].p_value)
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
    """The comparisons Holm adjusts over: enough seeds, an arm that learned, the same runs
    counted once."""
    return len({_key(d) for d in diffs if d.n >= MIN_SEEDS and not d.neither_learned})


def family_line(diffs: list[Difference]) -> str:
    """The line above a family's table: how many tests Holm adjusted over."""
    n = family_size(diffs)
    idle = len({_key(d) for d in diffs if d.n >= MIN_SEEDS and d.neither_learned})
    if n == 0 and idle:
        return "No verdicts: in every comparison neither arm learned, or an arm has too few seeds."
    if n == 0:
        return f"No verdicts: every comparison has fewer than {MIN_SEEDS} seeds a side."
    out = f"Family: the {n} comparison{'s' if n != 1 else ''} of this table"
    if idle:
        out += f", less {idle} where neither arm learned (no verdict)"
    return out + "."


def verdict(d: Difference, strength: str, subject: str = "backward") -> str:
    """'backward better (clear)', 'backward worse (weak)', 'no clear difference', or the
    reason there is no verdict."""
    if strength == TOO_FEW:
        return f"{d.n} seeds: too few for a verdict"
    if strength == NEITHER_LEARNED:
        return f"{NEITHER_LEARNED}: no verdict"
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
    control = (
        b["algo"] == ALGORITHMS[a["algo"]].control or a["algo"] == ALGORITHMS[b["algo"]].control
    )
    allowed = (_PAIRED if rates_may_differ else {"order"}) | ({"algo"} if control else set())
    return "order" in differ and differ <= allowed
