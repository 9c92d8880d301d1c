"""Host-side action draws (NumPy, for Gymnasium rollouts and saved agents): the categorical
draw is the inverse-CDF of one uniform number per row, from that row's own generator."""

import numpy as np
import pytest

from bcrl.core.policies import Categorical


def _row_by_row(rngs, out, epsilon=None):
    """The definition: per row, searchsorted(cdf, u * cdf[-1], side="right"), capped."""
    cdf = np.cumsum(Categorical(out.shape[1]).np_weights(out, epsilon), axis=1)
    actions = np.zeros(len(out), np.int32)
    for j, rng in enumerate(rngs):
        u = rng.random() * cdf[j, -1]
        actions[j] = min(int(np.searchsorted(cdf[j], u, side="right")), cdf.shape[1] - 1)
    return actions


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")  # the inf and NaN rows
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("epsilon", [None, 0.1])
def test_categorical_draws_equal_the_row_by_row_inverse_cdf(dtype, epsilon):
    source = np.random.default_rng(0)
    dist = Categorical(4)
    for trial in range(300):
        rows = int(source.integers(1, 9))
        out = (source.normal(size=(rows, 4)) * source.choice([0.01, 1, 30, 1e4])).astype(dtype)
        if trial % 10 == 0:  # values a diverging policy gives
            out[0, source.integers(4)] = source.choice([np.nan, np.inf, -np.inf])
        seeds = source.integers(0, 2**31, rows)
        got = dist.np_sample([np.random.default_rng(s) for s in seeds], out, epsilon)
        want = _row_by_row([np.random.default_rng(s) for s in seeds], out, epsilon)
        np.testing.assert_array_equal(got, want, err_msg=f"trial {trial}: {out}")
        assert got.dtype == np.int32


def test_categorical_draws_follow_the_softmax():
    logits = np.array([[0.0, 1.0, -1.0, 2.0]], np.float32)
    rng = np.random.default_rng(1)
    draws = np.array([Categorical(4).np_sample([rng], logits)[0] for _ in range(20_000)])
    p = np.exp(logits[0]) / np.exp(logits[0]).sum()
    freq = np.bincount(draws, minlength=4) / len(draws)
    np.testing.assert_allclose(freq, p, atol=0.01)  # 4 standard errors at most


class _Fixed:
    """A generator stand-in whose uniform number is chosen."""

    def __init__(self, u):
        self.u = u

    def random(self):
        return self.u


def test_the_uniform_number_is_scaled_in_the_cdf_dtype_as_the_row_by_row_draw_does():
    # equal logits: cdf [1, 2, 3, 4]; u * 4 = 0.9999999996 rounds to 1.0 in float32, which
    # searchsorted(side="right") puts past the first action
    out = np.zeros((1, 4), np.float32)
    u = 0.2499999999
    want = _row_by_row([_Fixed(u)], out)
    assert want[0] == 1
    np.testing.assert_array_equal(Categorical(4).np_sample([_Fixed(u)], out), want)
