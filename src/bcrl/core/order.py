"""The backward curriculum: which steps of an episode to train on, in which order, in how many
sequential optimizer steps.

This is the paper's idea in one place. Every algorithm asks `schedule` for the ordered chunks of
an episode and runs its update over them with `apply_sequentially`. Order only matters because
each chunk is one optimizer step taken with the parameters left by the previous chunk.

Everything here is traceable: `length` may be a traced scalar, and padded positions beyond it
never reach an update.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

from bcrl.errors import ConfigError

if TYPE_CHECKING:  # JAX is imported where it runs: parsing an order (the CLI) stays light
    import jax


@dataclass(frozen=True)
class OrderKind:
    """What an order's name means beside `ordered_steps`: how it is written, and whether it
    shuffles (each episode its own permutation, drawn per episode; SAC reads it as uniform
    replay). Parsing, its messages, the help and those rules read this table."""

    name: str
    counted: bool = False  # written NAME:K, K an episode count
    shuffles: bool = False

    @property
    def written(self) -> str:
        return f"{self.name}:K" if self.counted else self.name


KINDS = {
    k.name: k
    for k in (
        OrderKind("forward"),
        OrderKind("backward"),
        OrderKind("random", shuffles=True),
        OrderKind("backward-then-forward", counted=True),
        OrderKind("anneal", counted=True),
    )
}
ORDER_KINDS = tuple(KINDS)


def syntax(sep: str = " | ") -> str:
    """'forward | backward | random | backward-then-forward:K | anneal:K'."""
    return sep.join(k.written for k in KINDS.values())


MAX_COUNT = 2**31 - 1  # counts become int32 in compiled code


def count(text: str) -> int | None:
    """A positive count written in ASCII digits ('500'), or None: str.isdigit also takes
    superscripts and other scripts' digits, which int() then rejects or reads as numbers."""
    if not (text.isascii() and text.isdigit()):
        return None
    k = int(text)
    return k if 1 <= k <= MAX_COUNT else None


@dataclass(frozen=True)
class Order:
    """In which order an episode's steps are trained on.

    forward: t = 0 .. T-1.  backward: t = T-1 .. 0 (the paper).  random: a fresh permutation of
    the valid steps every episode.  backward-then-forward:K: backward for episodes 0 .. K-1, then
    forward (a curriculum that is switched off). anneal:K: each episode is backward with
    probability max(0, 1 - episode / K), else forward (a curriculum that fades out).
    """

    kind: str
    horizon: int = 0  # K: the episodes the curriculum lasts (where it switches, or fades out)

    @classmethod
    def parse(cls, text: str) -> Order:
        name, _, arg = text.partition(":")
        if name not in KINDS:
            raise ConfigError(f"unknown order {text!r}; allowed: {syntax(', ')}")
        if KINDS[name].counted:
            k = count(arg)
            if k is None:
                raise ConfigError(
                    f"order {text!r} needs a positive episode count (ASCII digits, at most "
                    f"{MAX_COUNT:,}), e.g. {name}:500"
                )
            return cls(name, k)
        if arg:
            raise ConfigError(f"order {text!r} takes no ':' argument")
        return cls(name)

    def __str__(self) -> str:
        return f"{self.kind}:{self.horizon}" if self.horizon else self.kind

    @property
    def shuffles(self) -> bool:
        return KINDS[self.kind].shuffles


@dataclass(frozen=True)
class Granularity:
    """How many consecutive (in training order) steps make one optimizer step.

    step = 1 step per update (the paper); chunk:K = K steps per update; episode = one update on
    the summed loss of the whole episode (the control where order cannot matter).
    """

    steps_per_update: int | None  # None: the whole episode

    @classmethod
    def parse(cls, text: str) -> Granularity:
        if text == "step":
            return cls(1)
        if text == "episode":
            return cls(None)
        name, _, arg = text.partition(":")
        if name == "chunk" and (k := count(arg)) is not None:
            return cls(k)
        raise ConfigError(
            f"unknown granularity {text!r}; allowed: step, episode, chunk:K "
            f"with K a positive integer in ASCII digits (at most {MAX_COUNT:,})"
        )

    def __str__(self) -> str:
        if self.steps_per_update is None:
            return "episode"
        k = self.steps_per_update
        return "step" if k == 1 else f"chunk:{k}"


class Schedule(NamedTuple):
    """The optimizer steps of one episode: chunk c trains on steps `indices[c]` where `valid[c]`.

    Only the first `n_chunks` rows are real; the rest are padding and must not be applied.
    """

    indices: jax.Array  # (max_chunks, steps_per_update) int32 time indices
    valid: jax.Array  # (max_chunks, steps_per_update) bool
    n_chunks: jax.Array  # () int32


def ordered_steps(
    order: Order, length: jax.Array, max_len: int, episode: jax.Array, key: jax.Array
) -> jax.Array:
    """Time indices of the valid steps in training order, followed by padding (index 0)."""
    import jax
    import jax.numpy as jnp

    pos = jnp.arange(max_len, dtype=jnp.int32)
    valid = pos < length
    forward = pos
    backward = length - 1 - pos  # reverses the valid part only; padding stays at the end
    if order.kind == "forward":
        idx = forward
    elif order.kind == "backward":
        idx = backward
    elif order.kind == "backward-then-forward":
        idx = jnp.where(episode < order.horizon, backward, forward)
    elif order.kind == "anneal":
        p_backward = jnp.maximum(0.0, 1.0 - episode / order.horizon)
        idx = jnp.where(jax.random.uniform(key) < p_backward, backward, forward)
    else:  # random: sort random keys, with padding sorted last
        u = jnp.where(valid, jax.random.uniform(key, (max_len,)), 2.0)
        idx = jnp.argsort(u).astype(jnp.int32)
    return jnp.where(valid, idx, 0)


def schedule(
    order: Order,
    granularity: Granularity,
    length: jax.Array,
    max_len: int,
    episode: jax.Array,
    key: jax.Array,
) -> Schedule:
    """Split the ordered steps of one episode into the chunks of sequential optimizer steps.

    `length` of shape (N,): N episodes played side by side (num_envs), stepped through
    together: chunk c holds, from each episode, the steps at positions c*K .. c*K+K-1 of its own
    order (so backward aligns the episodes at their ends, forward at their starts; random
    permutes each episode on its own), indexed into the episodes laid end to end (episode i's
    step t at i * max_len + t). One episode's schedule is this with N = 1."""
    import jax
    import jax.numpy as jnp

    length = jnp.asarray(length, jnp.int32)
    if length.ndim == 1:
        n = length.shape[0]
        keys = jax.vmap(lambda i: jax.random.fold_in(key, i))(jnp.arange(n))
        if not order.shuffles:  # one draw per round (anneal): every episode alike
            keys = jnp.broadcast_to(key, keys.shape)
        each = jax.vmap(lambda n, k: schedule(order, granularity, n, max_len, episode, k))(
            length, keys
        )
        offset = (jnp.arange(n, dtype=jnp.int32) * max_len)[:, None, None]

        def side_by_side(x):  # (n, chunks, K) -> (chunks, n * K)
            return jnp.swapaxes(x, 0, 1).reshape(x.shape[1], -1)

        return Schedule(
            side_by_side(each.indices + offset), side_by_side(each.valid), each.n_chunks.max()
        )
    if granularity.steps_per_update is None or granularity.steps_per_update >= max_len:
        # One update on the whole episode. The order is not consulted: the summed loss is then
        # bitwise the same for every order (no permuted summation, no rounding drift).
        pos = jnp.arange(max_len, dtype=jnp.int32)
        return Schedule(pos[None], (pos < length)[None], jnp.minimum(length, 1))
    k = granularity.steps_per_update
    max_chunks = -(-max_len // k)
    idx = ordered_steps(order, length, max_len, episode, key)
    pad = max_chunks * k - max_len
    idx = jnp.pad(idx, (0, pad)).reshape(max_chunks, k)
    pos = jnp.arange(max_chunks * k, dtype=jnp.int32).reshape(max_chunks, k)
    return Schedule(idx, pos < length, (length + k - 1) // k)


def apply_sequentially(
    update: Callable[[Any, jax.Array, jax.Array], Any], carry: Any, sched: Schedule
) -> Any:
    """carry <- update(carry, indices[c], valid[c]) for c = 0 .. n_chunks-1, one after another.

    A `while_loop` over the true number of chunks: padded chunks cost nothing and change nothing
    (no optimizer step either, so Adam's moments stay untouched). Under `vmap` over seeds the
    loop runs to the longest seed and keeps the finished seeds' carry unchanged.
    """
    import jax
    import jax.numpy as jnp

    def cond(state):
        return state[0] < sched.n_chunks

    def body(state):
        c, inner = state
        return c + 1, update(inner, sched.indices[c], sched.valid[c])

    return jax.lax.while_loop(cond, body, (jnp.int32(0), carry))[1]
