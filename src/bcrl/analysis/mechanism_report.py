"""The mechanism sections of a report (#13): the order diagnostics of panels trained with
`diagnostics = true` (a figure over training and a table), and, for a spec naming the panel
its switches start from (`switches_from`), "what makes backward better here": backward's
mean-return lead over forward in that panel and under each switch, with CIs."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from bcrl import stats
from bcrl.analysis import compare
from bcrl.metrics import moving_average, window_for

TABLE = (  # (column, what the table calls it)
    ("value_error_s0_before", "|G_0 - V(s_0)| before"),
    ("value_error_drop", "drop within the episode"),
    ("policy_kl", "KL(before, after) x 1e3"),
    ("policy_grad_norm_third_1", "grad norm, 1st third"),
    ("policy_grad_norm_third_2", "2nd third"),
    ("policy_grad_norm_third_3", "3rd third"),
)


def _per_seed(metrics: list, column: str) -> np.ndarray:
    """Mean over each seed's episodes of a diagnostic (finite values only)."""
    out = []
    for m in metrics:
        if column == "value_error_drop":
            x = (m["value_error_s0_before"] - m["value_error_s0_after"]).to_numpy()
        else:
            x = m[column].to_numpy() * (1e3 if column == "policy_kl" else 1.0)
        out.append(np.nanmean(x) if np.isfinite(x).any() else np.nan)
    return np.array(out)


def diagnosed_panels(data, exp) -> list:
    return [p for p in exp.panels if p.runs and all(r.config.diagnostics for r in p.runs)]


def diagnostics_lines(data, exp, root: Path) -> list[str]:
    out = []
    for panel in diagnosed_panels(data, exp):
        runs = data.panel_runs(exp.name, panel.id)
        png = Path(root) / f"{exp.name}-{panel.id}-diagnostics.png"
        plot_diagnostics(runs, panel.title, png)
        out += [
            f"**Order diagnostics, {panel.title}**: per episode, the value error at the first "
            "state before the episode's updates and how much they reduce it, the KL divergence "
            "between the policy before and after them on the episode's states, and the policy "
            "gradient norm on each third of the episode in time (whatever the order). Means "
            "over each seed's episodes, IQM across seeds [95% bootstrap CI].",
            "",
            f"![{panel.title} diagnostics]({png.name})",
            "",
            "| run | seeds | " + " | ".join(name for _, name in TABLE) + " |",
            "|---|---|" + "---|" * len(TABLE),
        ]
        for label, r in runs.items():
            cells = []
            for column, _ in TABLE:
                x = _per_seed(r.metrics, column)
                x = x[np.isfinite(x)]
                if not len(x):
                    cells.append("-")
                    continue
                p, lo, hi = stats.iqm_ci(x)
                cells.append(f"{p:.3g} [{lo:.3g}, {hi:.3g}]")
            out.append(f"| {label} | {len(r.metrics)} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def plot_diagnostics(runs: dict, title: str, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = (
        ("value_error_s0_before", "|G_0 - V(s_0)| before the episode's updates", False),
        ("policy_kl", "KL(policy before || after) on the episode's states", True),
    )
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # NaN before the first full window
        for ax, (column, label, log) in zip(axes[:2], panels, strict=True):
            shown = []
            for name, r in runs.items():
                window = window_for(min(len(m) for m in r.metrics))
                c = np.stack(
                    [
                        moving_average(m[column].to_numpy()[: len(r.metrics[0])], window)
                        for m in r.metrics
                        if len(m) == len(r.metrics[0])
                    ]
                )
                x = np.arange(1, c.shape[1] + 1)
                ax.plot(x, np.nanmedian(c, axis=0), label=name)
                lo, hi = np.nanpercentile(c, [25, 75], axis=0)
                ax.fill_between(x, lo, hi, alpha=0.2)
                shown.append(c[np.isfinite(c)])
            ax.set_xlabel("episode")
            ax.set_ylabel(f"{window}-episode moving average")
            ax.set_title(label, fontsize=9)
            if log and any((v > 0).any() for v in shown):
                ax.set_yscale("log")
            ax.legend(fontsize=8)
    width = 0.8 / max(len(runs), 1)
    for i, (name, r) in enumerate(runs.items()):
        iqm = [stats.iqm(_per_seed(r.metrics, f"policy_grad_norm_third_{k}")) for k in (1, 2, 3)]
        axes[2].bar(np.arange(3) + i * width, iqm, width, label=name)
    axes[2].set_xticks(np.arange(3) + width * (len(runs) - 1) / 2, ["1st", "2nd", "3rd"])
    axes[2].set_xlabel("third of the episode (in time)")
    axes[2].set_ylabel("policy gradient norm, IQM across seeds")
    axes[2].legend(fontsize=8)
    fig.suptitle(f"{title}: median and 25th-75th percentile across seeds", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def lead_change(base: tuple, d: tuple) -> str:
    """What one switch does to backward's as-trained lead, from the (point, lo, hi) CIs of
    backward - forward as trained (`base`) and under the switch (`d`). Only a clear lead can
    be kept, removed or reversed; without one, say where backward stands under the switch."""
    if base[1] > 0:
        return "keeps" if d[1] > 0 else "reverses" if d[2] < 0 else "removes"
    return (
        "backward ahead" if d[1] > 0 else "backward behind" if d[2] < 0 else "no clear difference"
    )


def what_helps_lines(data, exp, verdicts: dict) -> list[str]:
    """Backward minus forward mean return in the `switches_from` panel and in each other
    panel (one switch each), and what each switch does to that lead. `verdicts`: the report's
    family, (experiment, panel id, label, other) -> (Difference, strength)."""
    base = exp.switches_from
    start = {r.label: r.config for p in exp.panels if p.id == base for r in p.runs}
    rows, lead = [], None
    for panel in exp.panels:
        runs = data.panel_runs(exp.name, panel.id)
        if "backward" not in runs or "forward" not in runs:
            continue
        same = {r.label: r.config.replace(diagnostics=False) for r in panel.runs} == start
        if panel.id != base and same:
            continue  # the base panel again (with diagnostics logged): no switch
        key = (exp.name, panel.id, "backward", "forward")
        if key in verdicts:
            diff, strength = verdicts[key]
        else:
            diff = compare.difference(runs["backward"].mean_return, runs["forward"].mean_return)
            strength = compare.holm([diff])[0]
        d = diff.ci()
        if panel.id == base:
            lead, what = d, "as trained"
        else:
            what = f"**{lead_change(lead, d)}**" if lead is not None else "-"
        rows.append(
            f"| {panel.title} | {compare.interval_text(diff, 1)} | {what} | "
            f"{compare.verdict(diff, strength)} |"
        )
    out = [
        f"## What makes backward better here: {exp.title}",
        "",
        f"Backward's lead over forward (mean return over all episodes, IQM difference [95% BCa CI] "
        f"across seeds) in panel ({base}), as trained, and in each panel that changes one thing "
        "from it (a switch of the per-step mechanism, or the network). A change **removes** "
        "the lead when the CI of the difference includes 0, **reverses** it when the CI lies "
        "below 0, **keeps** it when the CI stays above 0.",
    ]
    if lead is not None and not lead[1] > 0:
        out[-1] += (
            " Here backward has no clear lead as trained (its CI reaches 0), so no switch can "
            "remove one: the table says where backward stands under each switch instead."
        )
    out[-1] += (
        " The last column is the verdict of the same comparison in the report's family "
        "(Holm-adjusted; see Backward against the other orders)."
    )
    return [
        *out,
        "",
        "| panel | backward - forward | the lead | verdict |",
        "|---|---|---|---|",
        *rows,
        "",
    ]
