"""Quick learning-curve plots: the 100-episode moving average, IQM across seeds with the
range between the 25th and 75th percentile as a band."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from bcrl.metrics import moving_average


def curves_by_episode(metrics: pd.DataFrame) -> np.ndarray:
    """(seeds, episodes) moving averages; a seed that stopped early is NaN after its end."""
    groups = [g.sort_values("episode")["return"].to_numpy() for _, g in metrics.groupby("seed")]
    n = max(len(g) for g in groups)
    out = np.full((len(groups), n), np.nan)
    for i, g in enumerate(groups):
        out[i, : len(g)] = moving_average(g)
    return out


def _iqm(x: np.ndarray) -> np.ndarray:
    """Interquartile mean over axis 0, ignoring NaN."""
    lo, hi = np.nanpercentile(x, [25, 75], axis=0)
    inside = np.where((x >= lo) & (x <= hi), x, np.nan)
    return np.nanmean(inside, axis=0)


def plot_learning_curves(
    runs: dict[str, pd.DataFrame], path: str | Path, title: str = "", threshold: float | None = None
) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import warnings

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns before episode 100
        for label, metrics in runs.items():
            c = curves_by_episode(metrics)
            x = np.arange(1, c.shape[1] + 1)
            ax.plot(x, _iqm(c), label=f"{label} (IQM of {c.shape[0]} seeds)")
            lo, hi = np.nanpercentile(c, [25, 75], axis=0)
            ax.fill_between(x, lo, hi, alpha=0.2)
    if threshold is not None:
        ax.axhline(threshold, color="k", ls="--", lw=1, label=f"solved ({threshold:g})")
    ax.set_xlabel("episode")
    ax.set_ylabel("100-episode moving average return")
    ax.set_title(title)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
