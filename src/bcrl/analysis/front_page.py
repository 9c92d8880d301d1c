"""The front page's answer to "when does update order matter?" (#43 item 7): the order effect
at every rate of the grid for the main panels of the committed stores, as one figure and one
table, from the same curves the reports' Effect-by-rate sections print. The README shows both;
a test recomputes the table from the stores and compares.

    python -m bcrl.analysis.front_page [--docs docs]   # writes docs/effect-by-rate.png
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bcrl.analysis import effect_by_rate
from bcrl.analysis.data import StoreData
from bcrl.experiments import spec, tuning
from bcrl.experiments.spec import DEFAULT_SEEDS

FIGURE = "effect-by-rate.png"


@dataclass(frozen=True)
class Main:
    store: str  # the folder under docs/
    spec: str
    panel: str
    label: str  # short, for the figure and the table
    random: str = "random"  # what random order is in this algorithm (SAC: uniform replay)


# The panels whose every order was trained at every grid rate on the evaluation seeds, and the
# paper's main CartPole panel, whose grid only its tuning seeds hold.
MAIN = (
    Main("reproduction", "fig2-tuned", "b", "CartPole, REINFORCE with baseline"),
    Main("reproduction", "study-lunarlander", "a", "LunarLander, REINFORCE"),
    Main("reproduction", "study-lunarlander", "b", "LunarLander, REINFORCE with baseline"),
    Main("beyond", "study-a2c-grid", "b", "CartPole, A2C, per step"),
    Main("beyond", "study-a2c-grid", "a", "CartPole, A2C, 5-step windows"),
    Main("beyond", "study-ppo-grid", "a", "CartPole, PPO, minibatches of 32", "the shuffle"),
    Main("beyond", "study-ppo-grid", "b", "CartPole, PPO, minibatches of 8", "the shuffle"),
    Main("beyond", "study-dqn-grid", "a", "CartPole, DQN-EBU"),
    Main("beyond", "study-sac-grid", "a", "Pendulum, SAC", "uniform replay"),
)


def _name(m: Main, other: str) -> str:
    return {"random": m.random, "dqn": "uniform DQN"}.get(other, other)


def main_curves(docs: Path) -> list[tuple[Main, list[effect_by_rate.Curve]]]:
    """Each main panel's curves (backward - each other order), where its store holds them."""
    seeds = list(range(DEFAULT_SEEDS))
    out = []
    for m in MAIN:
        root = docs / m.store
        path = root / "specs" / f"{m.spec}.toml"  # a study spec, as the store ran it
        if path.is_file():
            exp = spec.load(str(path))
        elif spec.packaged(m.spec):  # the paper's specs, by name
            exp = spec.load(m.spec)
        else:
            continue  # not run into this store yet
        panel = next(p for p in exp.panels if p.id == m.panel)
        if exp.tune is not None:
            tunings = tuning.tune_experiment(root, exp)
            grid = effect_by_rate.tuning_grids(root, panel, tunings)
            where = f"tuning seeds {exp.tune.seeds[0]}-{exp.tune.seeds[-1]}"
        else:
            data = StoreData(root, [exp], seeds)
            try:
                grid = effect_by_rate.panel_grid(data.panel_runs(exp.name, panel.id)) or {}
            except KeyError:  # not trained yet
                grid = {}
            where = f"evaluation seeds {seeds[0]}-{seeds[-1]}"
        cs = effect_by_rate.curves(grid, m.label, where)
        if cs:
            out.append((m, cs))
    return out


def _rates(points) -> str:
    return ", ".join(f"{p.lr:g}" for p in points) or "none"


def table(found: list[tuple[Main, list[effect_by_rate.Curve]]]) -> list[str]:
    """One row per comparison: where both arms learned, the rates at which backward is clearly
    ahead and clearly behind under each score, and the rates where only one arm learned."""
    rows = [
        "| panel | backward vs | seeds | rates where both learned | mean return: ahead / "
        "behind | final-100 return: ahead / behind | only one learned |",
        "|---|---|---|---|---|---|---|",
    ]
    for m, cs in found:
        for c in cs:
            both = [p for p in c.points if all(p.learned)]
            one = [p for p in c.points if any(p.learned) and not all(p.learned)]
            mean = f"{_rates([p for p in both if p.mean[1] > 0])} / "
            mean += _rates([p for p in both if p.mean[2] < 0])
            final = f"{_rates([p for p in both if p.final[1] > 0])} / "
            final += _rates([p for p in both if p.final[2] < 0])
            alone = ", ".join(
                f"{p.lr:g} ({'backward' if p.learned[0] else _name(m, c.other)})" for p in one
            )
            rows.append(
                f"| {m.label} | {_name(m, c.other)} | "
                f"{c.seeds.replace(' seeds ', ' ')} | "
                f"{len(both)} of {len(c.points)} | {mean} | {final} | {alone or '-'} |"
            )
    return rows


def plot(found: list[tuple[Main, list[effect_by_rate.Curve]]], path: Path) -> None:
    """One small panel per main panel: backward - each other order, mean return, against the
    rate (log), 95% bands, the zero line; hollow where an arm did not learn."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    cols = 3
    rows = -(-len(found) // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(11, 2.9 * rows), squeeze=False, constrained_layout=True
    )
    for ax in axes.flat[len(found) :]:
        ax.set_visible(False)
    for ax, (m, cs) in zip(axes.flat, found, strict=False):
        ax.axhline(0, color="0.5", lw=0.8)
        for i, c in enumerate(cs):
            lrs = np.array([p.lr for p in c.points])
            d = np.array([p.mean for p in c.points])
            color = f"C{i}"
            ax.fill_between(lrs, d[:, 1], d[:, 2], alpha=0.2, color=color)
            ax.plot(lrs, d[:, 0], "-", lw=1.2, color=color,
                    label=f"- {_name(m, c.other)}")  # fmt: skip
            both = np.array([all(p.learned) for p in c.points])
            ax.plot(lrs[both], d[both, 0], "o", ms=4, color=color)
            ax.plot(lrs[~both], d[~both, 0], "o", ms=4, mfc="none", color=color)
        ax.set_xscale("log")
        ax.set_title(f"{m.label}\n({cs[0].seeds})", fontsize=8)
        ax.set_xlabel("learning rate", fontsize=8)
        ax.set_ylabel("backward - other, mean return", fontsize=7)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=6, loc="best", title="backward", title_fontsize=6)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--docs", default="docs", help="the folder holding the committed stores")
    args = p.parse_args(argv)
    docs = Path(args.docs)
    found = main_curves(docs)
    plot(found, docs / FIGURE)
    print("\n".join(table(found)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
