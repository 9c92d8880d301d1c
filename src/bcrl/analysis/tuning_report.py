"""The tuning section of a report: per panel, each arm's score at every rate tried (IQM over
the tuning seeds with a 95% bootstrap CI), the chosen rate, and a figure of score vs rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bcrl.analysis import stats


def _arm_rows(panel, tunings: dict):
    """(label, ArmTuning) per arm of the panel, the reference last."""
    rows = [(r.label, tunings[r.config]) for r in panel.runs]
    rows += [("one step per episode", tunings[r.config]) for r in panel.reference]
    return rows


def tuning_lines(exp, tunings: dict, png: Path | None) -> list[str]:
    t = exp.tune
    out = [
        f"### Tuning ({exp.name})",
        "",
        f"Every arm trained at each rate of {', '.join(f'{lr:g}' for lr in t.lrs)} on tuning "
        f"seeds {', '.join(map(str, t.seeds))} (never scored on), with the panel's budget. "
        f"Score of a run: `{t.score}` "
        + (
            "(mean return over all episodes, the area under the learning curve)"
            if t.score == "mean_return"
            else ""
        )
        + "; of a rate: the IQM over the tuning seeds [95% bootstrap CI]; chosen: the best "
        "rate (ties: the smaller), a rate with a diverged tuning seed only if all diverged. A "
        f"best rate at an edge of the grid adds the next rate on the 1-3-10 ladder (at most "
        f"{t.extend} per arm); **edge** marks a choice still at an edge.",
        "",
    ]
    if png is not None:
        out += [f"![{exp.name} tuning]({png.name})", ""]
    for panel in exp.panels:
        rows = _arm_rows(panel, tunings)
        rates = sorted({r for _, a in rows for r in a.rates})
        out += [
            f"**{panel.title}**",
            "",
            "| arm | " + " | ".join(f"lr {r:g}" for r in rates) + " | chosen |",
            "|---|" + "---|" * (len(rates) + 1),
        ]
        for label, a in rows:
            cells = []
            for r in rates:
                if r not in a.scores:
                    cells.append("-")
                    continue
                p, lo, hi = stats.bootstrap_iqm(a.scores[r])
                mark = " (diverged)" if a.diverged[r] else ""
                cell = f"{p:.0f} [{lo:.0f}, {hi:.0f}]{mark}"
                cells.append(f"**{cell}**" if r == a.chosen else cell)
            edge = a.chosen in (a.rates[0], a.rates[-1]) and len(a.rates) > 1
            chosen = (
                "tuning" if a.chosen is None else f"{a.chosen:g}" + (" **edge**" if edge else "")
            )
            out.append(f"| {label} | " + " | ".join(cells) + f" | {chosen} |")
        out.append("")
    return out


def plot_tuning(exp, tunings: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(exp.panels)
    fig, axes = plt.subplots(1, n, figsize=(max(4.5 * n, 6), 4), squeeze=False)
    for ax, panel in zip(axes[0], exp.panels, strict=True):
        for label, a in _arm_rows(panel, tunings):
            rates = [r for r in a.rates if r in a.scores]
            if not rates:
                continue
            est = np.array([stats.bootstrap_iqm(a.scores[r]) for r in rates])
            line = ax.errorbar(
                rates,
                est[:, 0],
                yerr=[est[:, 0] - est[:, 1], est[:, 2] - est[:, 0]],
                marker="o",
                ms=3,
                capsize=2,
                label=label,
            )
            if a.chosen is None:
                continue
            c = rates.index(a.chosen)
            ax.plot([a.chosen], [est[c, 0]], "*", ms=12, color=line[0].get_color())
        ax.set_xscale("log")
        ax.set_xlabel("learning rate")
        ax.set_ylabel(f"{exp.tune.score} (IQM over tuning seeds, 95% CI)")
        ax.set_title(panel.title, fontsize=9)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
        else:
            ax.text(0.5, 0.5, "tuning", ha="center", transform=ax.transAxes)
    fig.suptitle(
        f"{exp.title}: tuning on seeds {exp.tune.seeds[0]}-{exp.tune.seeds[-1]} (star: chosen)",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def progress_line(exp, tunings: dict) -> str:
    need = sum(len(a.rates) * len(exp.tune.seeds) for a in tunings.values())
    missing = sum(len(s) for a in tunings.values() for _, s in a.missing)
    return (
        f"Tuning in progress: {need - missing} of {need} tuning runs finished so far (grid "
        "extensions may add more); run `bcrl reproduce` on this folder again to go on."
    )
