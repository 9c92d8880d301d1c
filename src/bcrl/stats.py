"""Statistics across seeds: the IQM, probability of improvement and performance profiles as
rliable defines them, with 95% bootstrap CIs over seeds (scipy.stats.bootstrap, vectorized):
BCa for differences, where the percentile interval is too narrow at 10 seeds, percentile
elsewhere; and the verdict rule of the claims table.

For one task rliable's stratified bootstrap is this plain bootstrap over runs; rliable itself is
not used: its bootstrap (through arch) resamples in a Python loop, ~2 ms a replicate, 4-8 s an
interval, which made `bcrl report` take minutes per store."""

from __future__ import annotations

import itertools
import warnings

import numpy as np

# Read at call time (reps=None), so tests may lower it in one place.
BOOTSTRAP_REPS = 2000
CI = 0.95


def _iqm(x, axis=-1):
    from scipy.stats import trim_mean

    return trim_mean(np.asarray(x, float), 0.25, axis=axis)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of per-seed scores (the 25% trimmed mean, rliable's IQM)."""
    return float(_iqm(scores))


def _bootstrap(
    statistic,
    samples: tuple,
    reps: int | None,
    k: int,
    axis: int = -1,
    method: str = "percentile",
    level: float = CI,
):
    """(point, lo, hi) of `statistic` over `samples` whose seeds (along `axis`) are resampled
    independently: a seeded, reproducible bootstrap (the same resamples for either method). A
    sample of one seed gives no interval: lo = hi = point. BCa on a degenerate sample (every
    resample equal) has no interval either; the percentile one is used there."""

    from scipy.stats import bootstrap

    samples = tuple(np.asarray(x, float) for x in samples)
    point = statistic(*samples, axis=axis)
    if min(x.shape[axis] for x in samples) < 2:
        return point, point, point
    for m in (method, "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # scipy's DegenerateDataWarning: handled below
            res = bootstrap(
                samples,
                statistic,
                n_resamples=reps or BOOTSTRAP_REPS,
                vectorized=True,
                axis=axis,
                method=m,
                confidence_level=level,
                rng=np.random.default_rng(k),
            )
        lo, hi = res.confidence_interval.low, res.confidence_interval.high
        if np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)):
            break
    return point, lo, hi


def _floats(t) -> tuple[float, float, float]:
    return float(t[0]), float(t[1]), float(t[2])


def iqm_ci(scores: np.ndarray, reps: int | None = None, k: int = 0) -> tuple[float, float, float]:
    """IQM of one config's per-seed scores with its 95% bootstrap CI over seeds."""
    return _floats(_bootstrap(_iqm, (scores,), reps, k))


def iqm_band(curves: np.ndarray, reps: int = 300, k: int = 0):
    """IQM across seeds (rows) at each column of `curves`, with its 95% bootstrap band."""

    with warnings.catch_warnings():  # a column of NaNs (no seed got that far) stays NaN
        warnings.simplefilter("ignore", RuntimeWarning)
        return _bootstrap(_iqm, (curves,), reps, k, axis=0)


def _probability_of_improvement(x, y, axis=-1):
    x, y = np.moveaxis(x, axis, -1), np.moveaxis(y, axis, -1)
    pairs = x[..., :, None] - y[..., None, :]
    return ((pairs > 0) + 0.5 * (pairs == 0)).mean(axis=(-2, -1))


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int | None = None, k: int = 0
) -> tuple[float, float, float]:
    """P(a run of X scores higher than a run of Y), ties counting 1/2 (rliable's definition),
    with its 95% CI from resampling the seeds of each side independently."""
    return _floats(_bootstrap(_probability_of_improvement, (x, y), reps, k))


def _iqm_difference(x, y, axis=-1):
    return _iqm(x, axis) - _iqm(y, axis)


def difference_ci(
    x: np.ndarray,
    y: np.ndarray,
    reps: int | None = None,
    k: int = 0,
    method: str = "BCa",
    level: float = CI,
) -> tuple[float, float, float]:
    """IQM(x) - IQM(y) with a CI (95%, BCa by default) from resampling the seeds of each side
    independently."""
    return _floats(_bootstrap(_iqm_difference, (x, y), reps, k, method=method, level=level))


EXACT_SEEDS = 6  # up to 6 seeds a side every resample is enumerated (6**6 = 46,656)


def _resampled_iqms(x: np.ndarray) -> np.ndarray:
    """The IQM of each of the n**n resamples of x (every ordered draw, each equally likely),
    sorted: the bootstrap distribution itself, not a random share of it."""
    n = len(x)
    idx = np.array(list(itertools.product(range(n), repeat=n)), dtype=np.int64)
    return np.sort(_iqm(x[idx], axis=1))


def _resample_pair(x: np.ndarray, y: np.ndarray, reps: int = 200_000):
    """Both sides' resampled IQMs, sorted: exact up to EXACT_SEEDS seeds a side, beyond from
    `reps` seeded resamples a side (their shares then move by about 0.001 between seeds)."""
    if max(len(x), len(y)) <= EXACT_SEEDS:
        return _resampled_iqms(x), _resampled_iqms(y)
    rng = np.random.default_rng(0)
    a = np.sort(_iqm(x[rng.integers(0, len(x), (reps, len(x)))], axis=1))
    b = np.sort(_iqm(y[rng.integers(0, len(y), (reps, len(y)))], axis=1))
    return a, b


def _share_below(a: np.ndarray, b: np.ndarray, t: float, strict: bool) -> float:
    """P(A - B < t) (strict) or P(A - B <= t) over every pair of the sorted resamples a, b."""
    idx = np.searchsorted(b, a - t, side="right") if strict else np.searchsorted(b, a - t)
    return float(np.mean(len(b) - idx) / len(b))


def _acceleration(x: np.ndarray, y: np.ndarray) -> float:
    """BCa's acceleration of IQM(x) - IQM(y) from the jackknife of each sample, as scipy's
    multi-sample BCa computes it (Efron and Tibshirani 15.36): deterministic."""
    num = den = 0.0
    for sample, sign, other in ((x, 1.0, y), (y, -1.0, x)):
        n = len(sample)
        theta = np.array(
            [sign * (_iqm(np.delete(sample, i)) - _iqm(other)) for i in range(n)], float
        )
        u = (n - 1) * (theta.mean() - theta)
        num += float(np.sum(u**3)) / n**3
        den += float(np.sum(u**2)) / n**2
    return 0.0 if den == 0 else num / (6 * den**1.5)


def clearly_above(x: np.ndarray, y: np.ndarray, level: float = CI) -> bool:
    """Whether the BCa interval of IQM(x) - IQM(y) (level, seeds of each side resampled
    independently) lies above 0, computed without a random seed: over every pair of the two
    sides' resamples (exact up to EXACT_SEEDS seeds a side), the share of differences at or
    below 0 against BCa's adjusted level alpha_1. The near-tie rule of tuning, whose answer
    must not depend on a bootstrap's seed (with scipy's seeded BCa it did, at a borderline
    pair)."""
    from scipy.special import ndtr, ndtri

    x, y = np.asarray(x, float), np.asarray(y, float)
    if min(len(x), len(y)) < 2:
        return False
    a, b = _resample_pair(x, y)
    at_or_below_zero = _share_below(a, b, 0.0, strict=False)
    if at_or_below_zero == 0.0:
        return True
    d = iqm(x) - iqm(y)
    pct = (_share_below(a, b, d, strict=True) + _share_below(a, b, d, strict=False)) / 2
    z0 = float(ndtri(pct))
    z = float(ndtri((1 - level) / 2))
    acc = _acceleration(x, y)
    alpha_1 = float(ndtr(z0 + (z0 + z) / (1 - acc * (z0 + z))))
    return at_or_below_zero < alpha_1


def difference_p_value(x: np.ndarray, y: np.ndarray, reps: int | None = None, k: int = 0) -> float:
    """Two-sided bootstrap p-value of IQM(x) - IQM(y) = 0: twice the smaller share of
    resampled differences on either side of 0 (with the +1 of an exact permutation count), from
    10x the interval's resamples so that Holm's smallest levels are resolved."""
    from scipy.stats import bootstrap

    x, y = np.asarray(x, float), np.asarray(y, float)
    if min(len(x), len(y)) < 2:
        return 1.0
    res = bootstrap(
        (x, y),
        _iqm_difference,
        n_resamples=10 * (reps or BOOTSTRAP_REPS),
        vectorized=True,
        method="percentile",
        rng=np.random.default_rng(k),
    )
    d, b = res.bootstrap_distribution, 10 * (reps or BOOTSTRAP_REPS)
    side = min(np.sum(d <= 0), np.sum(d >= 0))
    return float(min(1.0, 2 * (side + 1) / (b + 1)))


SUPPORTED, CONTRADICTED, INCONCLUSIVE = "supported", "contradicted", "inconclusive"


def verdict_better(
    lower_is_better_x: np.ndarray, lower_is_better_y: np.ndarray
) -> tuple[str, tuple[float, float, float]]:
    """Claim 'X needs fewer episodes than Y': supported when the 95% CI of IQM(X) - IQM(Y)
    lies below 0, contradicted when it lies above 0, inconclusive when it contains 0."""
    d = difference_ci(lower_is_better_x, lower_is_better_y)
    if d[2] < 0:
        return SUPPORTED, d
    if d[1] > 0:
        return CONTRADICTED, d
    return INCONCLUSIVE, d


NEVER = 1e9  # episodes-to-solve of a seed that did not solve, in the within/beyond checks


def verdict_solve_time(
    episodes_to_solve: np.ndarray, kind: str, claim: float, budget: int
) -> tuple[str, tuple[float, float, float]]:
    """Claims 'solves within N episodes' (kind 'within') and 'needs more than N' ('beyond').

    Unsolved seeds enter as NEVER. A verdict that rests on them needs budget >= N: a seed
    unsolved after a shorter budget might still solve within N. within: supported when the
    95% CI of the IQM lies at or below N, contradicted when above N. beyond: the mirror image.
    """
    point, lo, hi = iqm_ci(episodes_to_solve)
    decidable = budget >= claim
    if kind == "within":
        if hi <= claim:
            return SUPPORTED, (point, lo, hi)
        if lo > claim and decidable:
            return CONTRADICTED, (point, lo, hi)
    elif kind == "beyond":
        if lo > claim and decidable:
            return SUPPORTED, (point, lo, hi)
        if hi <= claim:
            return CONTRADICTED, (point, lo, hi)
    else:
        raise ValueError(f"unknown kind {kind!r}")
    return INCONCLUSIVE, (point, lo, hi)


def verdict_no_difference(x: np.ndarray, y: np.ndarray) -> tuple[str, tuple[float, float, float]]:
    """Claim 'X does not improve over Y' (lower is better): contradicted when the CI of
    IQM(X) - IQM(Y) lies below 0 (X clearly better), otherwise supported."""
    d = difference_ci(x, y)
    return (CONTRADICTED if d[2] < 0 else SUPPORTED), d


def performance_profile(
    scores: np.ndarray, taus: np.ndarray, reps: int | None = None, k: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rliable's performance profile of one config's per-seed scores: at each threshold tau,
    the fraction of runs scoring above it, with its 95% bootstrap band (over runs).
    Returns (fraction, lo, hi), each of len(taus)."""
    taus = np.asarray(taus, float)

    def above(x, axis=-1):
        x = np.moveaxis(x, axis, -1)
        return (x[None] > taus.reshape((-1,) + (1,) * x.ndim)).mean(axis=-1)

    frac, lo, hi = _bootstrap(above, (scores,), reps, k)
    return np.asarray(frac), np.asarray(lo), np.asarray(hi)
