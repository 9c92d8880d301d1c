"""Quick learning-curve plots: the moving average of the returns (100 episodes, or a quarter
of the run when it is shorter than 200), the IQM across seeds (`stats.iqm`, as the reports)
with the range between the 25th and 75th percentile as a band."""

from __future__ import annotations

import sys
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from bcrl.metrics import WINDOW, seed_curves, window_for
from bcrl.stats import iqm, iqm_band


def curves_by_episode(metrics: pd.DataFrame, window: int = WINDOW) -> np.ndarray:
    """(seeds, episodes) moving averages (`metrics.seed_curves`: a seed that stopped early
    holds its last value)."""
    groups = [g.sort_values("episode")["return"].to_numpy() for _, g in metrics.groupby("seed")]
    return seed_curves(groups, window, max(len(g) for g in groups))


def iqm_by_column(x: np.ndarray) -> np.ndarray:
    """stats.iqm of each column's finite values (NaN where a column has none)."""
    return np.array([iqm(c[np.isfinite(c)]) if np.isfinite(c).any() else np.nan for c in x.T])


def plot_learning_curves(
    runs: dict[str, pd.DataFrame], path: str | Path, title: str = "", threshold: float | None = None
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Write the figure; returns what each line shows: label -> (episodes, IQM curve)."""
    import matplotlib

    matplotlib.use("Agg")

    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns before episode 100
        drawn = {}
        longest = max(int(m.groupby("seed").size().max()) for m in runs.values())
        window = window_for(longest)
        for label, metrics in runs.items():
            # a run shorter than the common window gets its own (it drew no curve at all)
            n = int(metrics.groupby("seed").size().max())
            own = min(window, window_for(n))
            if own < window:
                print(
                    f"bcrl: notice: {label} has {n} episodes: its curve is a {own}-episode "
                    f"moving average (the others' {window}-episode)",
                    file=sys.stderr,
                )
            c = curves_by_episode(metrics, own)
            x = np.arange(1, c.shape[1] + 1)
            drawn[label] = (x, iqm_by_column(c))
            seeds = f"IQM of {c.shape[0]} seed{'s' if c.shape[0] != 1 else ''}"
            ax.plot(
                *drawn[label], label=f"{label}: {seeds}" + (f", MA{own}" if own < window else "")
            )
            if c.shape[0] > 1:  # the interval the printed table gives, not a percentile band
                _, lo, hi = iqm_band(c)
                ax.fill_between(x, lo, hi, alpha=0.2, label=f"{label}: 95% bootstrap CI of the IQM")
    if threshold is not None:
        ax.axhline(threshold, color="k", ls="--", lw=1, label=f"solved ({threshold:g})")
    ax.set_xlabel(
        f"episode (curves start at episode {window}: the moving average needs a full window)"
        if window > 1
        else "episode"
    )
    ax.set_ylabel(f"{window}-episode moving average return")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return drawn


def plot_eval_curves(
    runs: dict[str, pd.DataFrame], path: str | Path, title: str = "", mode: str = "deterministic"
) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Evaluation during training: per label, the IQM across seeds of the mean evaluation
    return at each evaluation point (no moving average: each point already averages its
    episodes), with the 25th-75th percentile band. runs: label -> rows (seed, episode, mean)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    drawn = {}
    for label, ev in runs.items():
        table = ev.pivot_table(index="seed", columns="episode", values="mean")
        x, c = table.columns.to_numpy(), table.to_numpy()
        drawn[label] = (x, iqm_by_column(c))
        ax.plot(
            *drawn[label],
            marker="o",
            ms=3,
            label=f"{label}: IQM of {c.shape[0]} seed{'s' if c.shape[0] != 1 else ''}",
        )
        lo, hi = np.nanpercentile(c, [25, 75], axis=0)
        ax.fill_between(x, lo, hi, alpha=0.2)
    ax.set_xlabel("training episodes")
    ax.set_ylabel(f"mean evaluation return ({mode} policy)")
    ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return drawn
