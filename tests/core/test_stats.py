"""bcrl.stats, the statistics every report and command uses: IQM (by hand), BCa and
percentile intervals of an IQM difference, the bootstrap p-value, the probability of
improvement."""

import numpy as np
import pytest

from bcrl import stats

RNG = np.random.default_rng(1)
BASE = RNG.normal(0, 1, 10)


def test_iqm_is_the_mean_of_the_middle_half_by_hand():
    assert stats.iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    assert stats.iqm(np.array([0.0, 1.0, 1.0, 100.0])) == pytest.approx(1.0)


def test_probability_of_improvement_counts_pairs_by_hand():
    # x=[3, 5] against y=[2, 4]: 3>2, 3<4, 5>2, 5>4: 3 of 4 pairs
    assert stats.probability_of_improvement(np.array([3.0, 5.0]), np.array([2.0, 4.0]))[0] == (
        pytest.approx(0.75)
    )
    # a tie counts 1/2: x=[2, 5] against y=[2, 4]: 1/2 + 0 + 1 + 1 of 4
    assert stats.probability_of_improvement(np.array([2.0, 5.0]), np.array([2.0, 4.0]))[0] == (
        pytest.approx(0.625)
    )


def test_bca_interval_differs_from_percentile_on_a_skewed_sample_and_holds_the_point():
    x = np.exp(RNG.normal(0, 1.2, 10))  # skewed: BCa corrects the percentile interval
    y = np.exp(RNG.normal(0, 1.2, 10))
    p, lo, hi = stats.difference_ci(x, y)
    _, plo, phi = stats.difference_ci(x, y, method="percentile")
    assert lo <= p <= hi and plo <= p <= phi
    assert (lo, hi) != (plo, phi)


def test_bca_on_a_degenerate_sample_falls_back_to_the_percentile_interval():
    x, y = np.full(10, 1000.0), np.full(10, 1000.0)  # every seed unsolved at the budget
    assert stats.difference_ci(x, y) == (0.0, 0.0, 0.0)


def test_p_value_is_small_for_a_large_shift_and_large_for_none():
    assert stats.difference_p_value(BASE + 5, BASE) < 0.002
    assert stats.difference_p_value(BASE, BASE[::-1]) > 0.5


# ---- the near-tie rule without a random seed (#43 item 3) --------------------------------


def test_the_exact_resample_shares_are_the_brute_force_count():
    import itertools

    from bcrl import stats

    x, y = np.array([3.0, 1.0, 2.5]), np.array([2.0, 2.2, 0.5])
    a, b = stats._resample_pair(x, y)
    assert len(a) == 27 and len(b) == 27
    diffs = [
        stats.iqm(x[list(i)]) - stats.iqm(y[list(j)])
        for i in itertools.product(range(3), repeat=3)
        for j in itertools.product(range(3), repeat=3)
    ]
    for t in (-0.5, 0.0, 0.7):
        assert stats._share_below(a, b, t, strict=False) == pytest.approx(
            np.mean(np.array(diffs) <= t)
        )


def test_clearly_above_has_no_seed_and_agrees_with_scipys_bca_where_its_seeds_agree():
    from bcrl import stats

    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(60):
        x, y = rng.normal(1.0, 1.0, 5), rng.normal(0.0, 1.0, 5)
        answers = {stats.difference_ci(x, y, k=k)[1] > 0 for k in range(5)}
        got = stats.clearly_above(x, y)
        np.random.seed(123)  # the rule reads no global or seeded generator
        assert stats.clearly_above(x, y) == got
        if len(answers) == 1:  # every seed of scipy's BCa gives one answer: it is ours
            assert got == answers.pop()
            checked += 1
    assert checked >= 40
    assert stats.clearly_above(np.array([5.0, 5, 5, 5, 5]), np.array([1.0, 1, 1, 1, 1]))
    assert not stats.clearly_above(np.array([1.0, 2, 3, 4, 5]), np.array([1.0, 2, 3, 4, 5]))
