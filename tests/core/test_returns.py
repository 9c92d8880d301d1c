import jax.numpy as jnp
import numpy as np
import pytest

from bcrl.core.returns import discount_weights, discounted_returns, normalize_returns


def test_discounted_returns_by_hand():
    r = jnp.array([1.0, 2.0, 3.0, 0.0, 0.0])  # 3 valid steps, 2 padded
    valid = jnp.arange(5) < 3
    g = discounted_returns(r, valid, 0.5)
    # G2 = 3, G1 = 2 + 0.5*3 = 3.5, G0 = 1 + 0.5*3.5 = 2.75
    np.testing.assert_allclose(g, [2.75, 3.5, 3.0, 0.0, 0.0])


def test_padding_rewards_do_not_leak_into_returns():
    valid = jnp.arange(4) < 2
    g = discounted_returns(jnp.array([1.0, 1.0, 100.0, 100.0]), valid, 0.9)
    np.testing.assert_allclose(g, [1.9, 1.0, 0.0, 0.0], rtol=1e-6)


def test_gamma_one_is_the_plain_sum_to_go():
    g = discounted_returns(jnp.ones(4), jnp.ones(4, bool), 1.0)
    np.testing.assert_allclose(g, [4, 3, 2, 1])


def test_equation_1_normalization_by_hand():
    g = jnp.array([2.75, 3.5, 3.0, 0.0])
    valid = jnp.arange(4) < 3
    mean = (2.75 + 3.5 + 3.0) / 3
    std = np.sqrt(((np.array([2.75, 3.5, 3.0]) - mean) ** 2).mean())
    out = normalize_returns(g, valid)
    np.testing.assert_allclose(out[:3], (np.array([2.75, 3.5, 3.0]) - mean) / std, rtol=1e-5)
    assert out[3] == 0.0
    assert abs(float(out[:3].mean())) < 1e-6


def test_one_step_episode_normalizes_to_zero_not_nan():
    out = normalize_returns(jnp.array([5.0, 0.0]), jnp.array([True, False]))
    assert np.all(np.isfinite(out))
    np.testing.assert_array_equal(out, [0.0, 0.0])


@pytest.mark.parametrize("enabled", [True, False])
def test_discount_weights(enabled):
    w = discount_weights(3, 0.5, enabled)
    np.testing.assert_allclose(w, [1.0, 0.5, 0.25] if enabled else [1.0, 1.0, 1.0])
