"""The report's figures: the paper's panel layout as IQM curves across seeds with bootstrap
bands, by episode and by environment steps."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np

from bcrl import stats
from bcrl.analysis.data import PanelRun, StoreData
from bcrl.experiments.spec import Experiment
from bcrl.metrics import moving_average, seed_curves, window_for


def episode_curves(run: PanelRun, n_points: int = 300):
    """(x, seeds x points) 100-episode moving averages on a grid of episodes. A seed that
    stopped early (diverged) holds its last value."""
    n = run.config.episodes
    w = window_for(n)
    x = np.unique(np.linspace(w, n, min(n_points, n - w + 1)).astype(int))
    curves = seed_curves([m["return"].to_numpy() for m in run.metrics], w, n)
    return x, curves[:, x - 1]


def step_curves(run: PanelRun, n_points: int = 300):
    """The same moving averages against environment steps (sample efficiency); each seed is
    interpolated onto a common grid up to the median seed's total of steps, a seed past its
    own end holding its last value (as a seed that stopped early does by episode), so one
    seed of short episodes does not cut its arm's curve short."""
    w = window_for(run.config.episodes)
    totals = [m["env_steps"].to_numpy()[-1] for m in run.metrics]
    first = max(m["env_steps"].to_numpy()[min(w, len(m)) - 1] for m in run.metrics)
    x = np.linspace(first, max(float(np.median(totals)), first), n_points)
    rows = []
    for m in run.metrics:
        ma = moving_average(m["return"].to_numpy(), w)
        ok = ~np.isnan(ma)
        rows.append(
            np.interp(x, m["env_steps"].to_numpy()[ok], ma[ok])
            if ok.any()
            else np.full_like(x, np.nan)
        )
    return x, np.array(rows)


def _wrapped(text: str, inches: float, points: float) -> str:
    """`text` in lines that fit `inches` of width at a font of `points` (about 0.55 em a
    character), so a long title is neither cut off at the figure's edges nor overlapping."""
    width = max(20, int(inches * 72 / (0.55 * points)) - 4)
    return "\n".join(textwrap.wrap(text, width, break_on_hyphens=False))


def plot_experiment(data: StoreData, exp: Experiment, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(exp.panels)
    width = max(5 * n, 8)
    fig, axes = plt.subplots(2, n, figsize=(width, 7.5), squeeze=False)
    for j, panel in enumerate(exp.panels):
        runs = dict(data.panel_runs(exp.name, panel.id))
        ref = data.reference(exp.name, panel.id)
        for row, curves in enumerate((episode_curves, step_curves)):
            ax = axes[row, j]
            for label, run in runs.items():
                x, c = curves(run)
                point, lo, hi = stats.iqm_band(c)
                tag = " (diverged)" if run.diverged.any() else ""
                ax.plot(x, point, label=f"{label}{tag}")
                ax.fill_between(x, lo, hi, alpha=0.2)
            if ref is not None:
                x, c = curves(ref)
                ax.plot(x, stats.iqm_band(c)[0], "k:", label=f"reference: {ref.label}")
            thr = next(iter(runs.values())).threshold
            if thr is not None:
                ax.axhline(thr, color="gray", ls="--", lw=1)
            ax.set_xlabel("episode" if row == 0 else "environment steps")
            windows = {window_for(r.config.episodes) for r in runs.values()}  # the curves' own
            w = "-".join(map(str, sorted(windows)))
            ax.set_ylabel(f"{w}-episode average return (IQM, 95% CI)")
            if row == 0 and panel.title != exp.title:  # a compare's one panel: said above
                ax.set_title(_wrapped(panel.title, width / n, 9), fontsize=9)
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(_wrapped(f"{exp.title} ({len(data.seeds)} seeds)", width, 11), fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


PROFILE_CAPTION = (
    "Performance profiles (as rliable defines them): per panel, the fraction of seeds whose "
    "mean return over all episodes exceeds each threshold, with 95% bootstrap bands; a curve "
    "above another is better at every threshold."
)


def plot_profiles(data: StoreData, exp: Experiment, path: Path) -> None:
    """One subplot per panel: each arm's performance profile on the mean return over all
    episodes (the score of the comparisons), the reference dotted."""
    import matplotlib

    matplotlib.use("Agg")

    import matplotlib.pyplot as plt

    n = len(exp.panels)
    cols = min(n, 3)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.2 * rows), squeeze=False)
    for ax in axes.flat[n:]:
        ax.axis("off")
    for j, panel in enumerate(exp.panels):
        ax = axes.flat[j]
        runs = dict(data.panel_runs(exp.name, panel.id))
        ref = data.reference(exp.name, panel.id)
        arms = list(runs.items()) + ([(f"reference: {ref.label}", ref)] if ref else [])
        everything = np.concatenate([r.mean_return for _, r in arms])
        lo, hi = float(everything.min()), float(everything.max())
        taus = np.linspace(lo, hi if hi > lo else lo + 1.0, 101)
        for label, run in arms:
            frac, band_lo, band_hi = stats.performance_profile(run.mean_return, taus)
            style = "k:" if label.startswith("reference") else "-"
            ax.plot(taus, frac, style, label=label)
            ax.fill_between(taus, band_lo, band_hi, alpha=0.15)
        ax.set_xlabel("mean return over all episodes (threshold)")
        ax.set_ylabel("fraction of seeds above")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title("\n".join(textwrap.wrap(panel.title, 48)), fontsize=9)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{exp.title}: performance profiles ({len(data.seeds)} seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---- tables and the report ---------------------------------------------------------------------
