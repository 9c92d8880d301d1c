"""Statistics across seeds, with rliable: IQM and stratified bootstrap CIs, probability of
improvement, and the verdict rule of the claims table."""

from __future__ import annotations

import warnings
from contextlib import contextmanager

import numpy as np

# rliable's bootstrap (through arch) costs ~2 ms a replicate; 2000 keeps a full report to minutes.
# Read at call time (reps=None), so tests may lower it in one place.
BOOTSTRAP_REPS = 2000
# arch warns about RandomState on every call; rliable 1.2 passes one.
warnings.filterwarnings("ignore", message="random_state is deprecated", category=FutureWarning)
CI = 0.95


def _rng(k: int = 0):
    return np.random.RandomState(k)


@contextmanager
def _seeded(k: int = 0):
    """rliable 1.2 draws its stratified resamples from NumPy's global RNG (not from the
    random_state it is given), so a report is reproducible only with that RNG seeded; the
    caller's global state is restored after."""
    saved = np.random.get_state()
    np.random.seed(k)
    try:
        yield
    finally:
        np.random.set_state(saved)


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean of per-seed scores (the 25% trimmed mean, as rliable's IQM)."""
    from scipy.stats import trim_mean

    return float(trim_mean(np.asarray(scores, float), 0.25))


def iqm_ci(scores: np.ndarray, reps: int | None = None) -> tuple[float, float, float]:
    """IQM of one config's per-seed scores with its 95% stratified bootstrap CI."""
    from rliable import library as rly
    from rliable import metrics

    x = np.asarray(scores, float).reshape(-1, 1)
    with _seeded():
        point, ci = rly.get_interval_estimates(
            {"x": x},
            lambda s: np.array([metrics.aggregate_iqm(s)]),
            reps=reps or BOOTSTRAP_REPS,
            random_state=_rng(),
        )
    return float(point["x"][0]), float(ci["x"][0, 0]), float(ci["x"][1, 0])


def probability_of_improvement(
    x: np.ndarray, y: np.ndarray, reps: int | None = None
) -> tuple[float, float, float]:
    """P(a run of X scores higher than a run of Y), with its 95% CI (rliable, ties count 1/2)."""
    from rliable import library as rly
    from rliable import metrics

    sx, sy = np.asarray(x, float).reshape(-1, 1), np.asarray(y, float).reshape(-1, 1)
    with _seeded():
        point, ci = rly.get_interval_estimates(
            {"p": [sx, sy]},
            lambda a, b: np.array([metrics.probability_of_improvement(a, b)]),
            reps=reps or BOOTSTRAP_REPS,
            random_state=_rng(),
        )
    return float(point["p"][0]), float(ci["p"][0, 0]), float(ci["p"][1, 0])


def difference_ci(
    x: np.ndarray, y: np.ndarray, reps: int | None = None, k: int = 0
) -> tuple[float, float, float]:
    """IQM(x) - IQM(y) with a 95% CI from resampling the seeds of each side independently."""
    from scipy.stats import trim_mean

    x, y = np.asarray(x, float), np.asarray(y, float)
    rng = np.random.default_rng(k)
    reps = reps or BOOTSTRAP_REPS
    bx = rng.choice(x, (reps, len(x)))
    by = rng.choice(y, (reps, len(y)))
    d = trim_mean(bx, 0.25, axis=1) - trim_mean(by, 0.25, axis=1)
    lo, hi = np.quantile(d, [(1 - CI) / 2, 1 - (1 - CI) / 2])
    return float(trim_mean(x, 0.25) - trim_mean(y, 0.25)), float(lo), float(hi)


def bootstrap_iqm(x: np.ndarray, reps: int | None = None, k: int = 0) -> tuple[float, float, float]:
    """IQM of per-seed scores with a 95% percentile bootstrap CI over seeds (for one task the
    same resampling as rliable's stratified bootstrap, in NumPy: the tuning tables need
    hundreds of them)."""
    from scipy.stats import trim_mean

    x = np.asarray(x, float)
    draws = np.random.default_rng(k).choice(x, (reps or BOOTSTRAP_REPS, len(x)))
    boot = trim_mean(draws, 0.25, axis=1)
    lo, hi = np.quantile(boot, [(1 - CI) / 2, 1 - (1 - CI) / 2])
    return float(trim_mean(x, 0.25)), float(lo), float(hi)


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
    scores: np.ndarray, taus: np.ndarray, reps: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """rliable's performance profile of one config's per-seed scores: at each threshold tau,
    the fraction of runs scoring above it, with its 95% bootstrap band (over runs).
    Returns (fraction, lo, hi), each of len(taus)."""
    from rliable import library as rly

    x = np.asarray(scores, float).reshape(-1, 1)
    with _seeded():
        profile, ci = rly.create_performance_profile(
            {"x": x}, np.asarray(taus, float), reps=reps or BOOTSTRAP_REPS
        )
    return np.asarray(profile["x"]), np.asarray(ci["x"][0]), np.asarray(ci["x"][1])
