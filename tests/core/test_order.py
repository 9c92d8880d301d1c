import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl.core.order import Granularity, Order, apply_sequentially, ordered_steps, schedule
from bcrl.errors import ConfigError

KEY = jax.random.PRNGKey(0)


def steps(order, length, max_len=8, episode=0, key=KEY):
    idx = ordered_steps(Order.parse(order), jnp.int32(length), max_len, jnp.int32(episode), key)
    return np.asarray(idx)[:length].tolist()


def test_forward_and_backward_cover_only_the_valid_part():
    assert steps("forward", 5) == [0, 1, 2, 3, 4]
    # backward reverses the 5 valid steps, not the padded array of 8
    assert steps("backward", 5) == [4, 3, 2, 1, 0]


def test_random_is_a_permutation_of_the_valid_steps_and_changes_with_the_key():
    a = steps("random", 6, key=jax.random.PRNGKey(1))
    b = steps("random", 6, key=jax.random.PRNGKey(2))
    assert sorted(a) == list(range(6)) and sorted(b) == list(range(6))
    assert a != b


def test_backward_then_forward_switches_at_episode_k():
    assert steps("backward-then-forward:10", 3, episode=9) == [2, 1, 0]
    assert steps("backward-then-forward:10", 3, episode=10) == [0, 1, 2]


def test_anneal_fades_from_backward_to_forward():
    keys = jax.random.split(KEY, 200)

    def backward_share(episode):
        return np.mean([steps("anneal:100", 3, episode=episode, key=k) == [2, 1, 0] for k in keys])

    assert backward_share(0) == 1.0 and backward_share(100) == backward_share(150) == 0.0
    assert 0.35 < backward_share(50) < 0.65  # probability 1/2, 200 draws


def rows(order, gran, length, max_len=8):
    s = schedule(
        Order.parse(order), Granularity.parse(gran), jnp.int32(length), max_len, jnp.int32(0), KEY
    )
    n = int(s.n_chunks)
    return [
        np.asarray(i)[np.asarray(v)].tolist()
        for i, v in zip(s.indices[:n], s.valid[:n], strict=True)
    ]


def test_step_granularity_is_one_step_per_update():
    assert rows("backward", "step", 3) == [[2], [1], [0]]
    assert rows("forward", "step", 3) == [[0], [1], [2]]


def test_chunks_follow_the_order_and_the_last_is_partial():
    assert rows("forward", "chunk:2", 5) == [[0, 1], [2, 3], [4]]
    assert rows("backward", "chunk:2", 5) == [[4, 3], [2, 1], [0]]


def test_episode_granularity_is_one_update_on_every_valid_step():
    assert rows("backward", "episode", 5) == [[0, 1, 2, 3, 4]]
    assert rows("forward", "episode", 5) == [[0, 1, 2, 3, 4]]


def test_apply_sequentially_runs_only_the_real_chunks_in_order():
    s = schedule(Order("backward"), Granularity(1), jnp.int32(3), 8, jnp.int32(0), KEY)

    def record(carry, idx, valid):
        seen, n = carry
        return seen.at[n].set(idx[0]), n + 1

    seen, n = apply_sequentially(record, (jnp.full(8, -1), 0), s)
    assert int(n) == 3
    assert np.asarray(seen).tolist() == [2, 1, 0, -1, -1, -1, -1, -1]


@pytest.mark.parametrize(
    "text",
    [
        "sideways",
        "backward:3",
        "backward-then-forward",
        "backward-then-forward:0",
        "anneal",
        "backward-then-forward:x",
    ],
)
def test_bad_order_is_a_config_error(text):
    with pytest.raises(ConfigError, match="order"):
        Order.parse(text)


@pytest.mark.parametrize("text", ["steps", "chunk", "chunk:0", "chunk:-2", "chunk:a"])
def test_bad_granularity_is_a_config_error(text):
    with pytest.raises(ConfigError, match="granularity"):
        Granularity.parse(text)


def test_parse_round_trips():
    for text in ["forward", "backward", "random", "backward-then-forward:7"]:
        assert str(Order.parse(text)) == text
    for text in ["step", "episode", "chunk:4"]:
        assert str(Granularity.parse(text)) == text
