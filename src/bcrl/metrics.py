"""'Solved', defined once: the moving average of the last 100 episode returns reaching the env's
threshold. A full window is required, so the earliest possible solve is episode 100. Also the
names of the per-episode metric columns."""

from __future__ import annotations

import numpy as np

WINDOW = 100


def moving_average(returns, window: int = WINDOW) -> np.ndarray:
    """Trailing mean over the last `window` episodes; NaN until a full window exists."""
    x = np.asarray(returns, dtype=np.float64)
    out = np.full(x.shape, np.nan)
    if len(x) >= window:
        c = np.cumsum(np.concatenate([[0.0], x]))
        out[window - 1 :] = (c[window:] - c[:-window]) / window
    return out


def seed_curves(returns_per_seed, window: int, length: int) -> np.ndarray:
    """(seeds, length) moving averages of each seed's returns: the one curve builder of the
    reports' figures and `bcrl plot`. A seed that stopped early (diverged) holds its last
    value, so an aggregate over seeds does not turn into one over the survivors."""
    out = np.full((len(returns_per_seed), length), np.nan)
    for i, r in enumerate(returns_per_seed):
        ma = moving_average(r, window)[:length]
        out[i, : len(ma)] = ma
        if 0 < len(ma) < length:
            out[i, len(ma) :] = ma[-1]
    return out


def solved_episode(returns, threshold: float | None, window: int = WINDOW) -> int | None:
    """Number of episodes after which the moving average first reached `threshold` (1-based),
    or None if it never did (or the env has no threshold)."""
    if threshold is None:
        return None
    ma = moving_average(returns, window)
    hit = np.nonzero(ma >= threshold)[0]
    return int(hit[0]) + 1 if len(hit) else None


def window_for(episodes: int) -> int:
    """The curves' moving-average window: 100, or a quarter of a run shorter than 200
    episodes (so short runs still draw a curve; the axis label says which)."""
    return WINDOW if episodes >= 2 * WINDOW else max(1, episodes // 4)


# Order diagnostics (cfg.diagnostics; REINFORCE and REINFORCE with baseline): how far
# credit travelled in one sweep. "third_k": the optimizer steps on the k-th third of the
# episode in time (a chunk counts where its first step lies), whatever the order.
DIAGNOSTIC_COLUMNS = (
    "value_error_s0_before",  # |G_0 - V(s_0)| before the episode's updates (baseline only)
    "value_error_s0_after",  # ... and after them
    "policy_kl",  # mean over the episode's states of KL(pi_before || pi_after)
    "policy_loss_third_1",
    "policy_loss_third_2",
    "policy_loss_third_3",
    "policy_grad_norm_third_1",
    "policy_grad_norm_third_2",
    "policy_grad_norm_third_3",
)
BASE_COLUMNS = ("policy_loss", "value_loss", "updates", "policy_grad_norm", "value_grad_norm")


class Block:
    """The metrics of a block of episodes by column name: each a (batch seeds, episodes)
    array, in `metric_columns` order, with the block's first episode and the batch's wall time
    (seconds) at the end of each of its episodes. The training loop, its checkpoints, the
    metric sinks and the metrics table read columns by name, never by position."""

    def __init__(self, columns, arrays, first: int = 0, wall=None):
        arrays = list(arrays)
        if len(columns) != len(arrays):
            raise ValueError(f"{len(arrays)} metric arrays for {len(columns)} columns")
        self.columns = tuple(columns)
        self._by_name = dict(zip(self.columns, arrays, strict=True))
        self.first = first
        n = arrays[0].shape[1] if arrays else 0
        self.wall = np.zeros(n) if wall is None else np.asarray(wall, np.float64)

    def __getitem__(self, name: str) -> np.ndarray:
        return self._by_name[name]

    def __len__(self) -> int:
        """Episodes in the block."""
        return len(self.wall)

    def items(self):
        return self._by_name.items()

    def at(self, first: int, wall_s: float) -> Block:
        """This block as episodes first .. first+n-1, all ended `wall_s` into the batch."""
        return Block(self.columns, self._by_name.values(), first, np.full(len(self), wall_s))

    @property
    def episodes(self) -> np.ndarray:
        return np.arange(self.first, self.first + len(self))

    @classmethod
    def concat(cls, blocks) -> Block:
        """The blocks side by side along the episode axis (the first one's first episode)."""
        blocks = list(blocks)
        cols = blocks[0].columns
        return cls(
            cols,
            [np.concatenate([b[c] for b in blocks], axis=1) for c in cols],
            blocks[0].first,
            np.concatenate([b.wall for b in blocks]),
        )


def metric_columns(cfg) -> tuple[str, ...]:
    """Per seed and episode, in the order the training loops produce them; "diverged" last."""
    extra = DIAGNOSTIC_COLUMNS if cfg.diagnostics else ()
    return ("return", "length", *BASE_COLUMNS, *extra, "diverged")
