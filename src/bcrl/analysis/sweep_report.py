"""DIR/report.md and report.png of a sweep (a store without a figure spec): a row per config,
a table per varying field, and backward against the other orders where order varies, by the
rule of the other reports. The report is `SECTIONS`, functions of one `SweepContext`, as the
reproduce report's (`analysis.report`)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bcrl import stats
from bcrl.analysis import compare
from bcrl.analysis.data import PanelRun
from bcrl.analysis.store_runs import configs_in, label, value_text, varying_fields
from bcrl.io import files
from bcrl.tools.plots import plot_learning_curves

ORDER_RULE = (
    "each backward config against each config of another order with the same values of the "
    "other varying fields. " + compare.RULE
)
fmt = compare.fmt_ci


@dataclass(frozen=True)
class SweepContext:
    """What every section reads, worked out once: the store's finished runs by config, the
    fields that vary, and each config's runs as a report panel's."""

    root: Path
    title: str
    runs: dict
    fields: list[str]
    panels: dict  # config -> PanelRun

    @classmethod
    def read(cls, root: Path, title: str) -> SweepContext:
        runs = configs_in(root)
        fields = varying_fields(runs)
        panels = {}
        for cfg, seeds in runs.items():
            thr = seeds[0][1].get("env", {}).get("solve_threshold")
            panels[cfg] = PanelRun(label(cfg, fields), cfg, [m for _, _, m in seeds], thr)
        return cls(root, title, runs, fields, panels)


def title_section(ctx: SweepContext) -> list[str]:
    return [
        f"# Sweep report: {ctx.title}",
        "",
        f"Store: `{ctx.root}`; {sum(len(s) for s in ctx.runs.values())} finished runs of "
        f"{len(ctx.runs)} configs; varying: {', '.join(ctx.fields) or 'nothing'}. Scores are "
        "IQMs over seeds with 95% bootstrap CIs; episodes-to-solve counts an unsolved seed at "
        "its budget.",
        "",
        "![curves](report.png)",
        "",
    ]


def configs_section(ctx: SweepContext) -> list[str]:
    out = [
        "| config | seeds | episodes-to-solve | solved | mean return | final avg (last <=100 ep) |",
        "|---|---|---|---|---|---|",
    ]
    for r in ctx.panels.values():
        out.append(
            f"| {r.label} | {len(r.metrics)} | {fmt(*stats.iqm_ci(r.solve))} | "
            f"{r.solved_fraction:.0%} | {fmt(*stats.iqm_ci(r.mean_return), 1)} | "
            f"{fmt(*stats.iqm_ci(r.final), 1)} |"
        )
    return [*out, ""]


def by_field_section(ctx: SweepContext) -> list[str]:
    """A main-effect table per varying field: every run with that value, pooled."""
    out = []
    for f in ctx.fields:
        out += [
            f"**By {f}** (runs pooled over the other fields)",
            "",
            "| value | runs | mean return |",
            "|---|---|---|",
        ]
        for v in sorted({value_text(getattr(c, f)) for c in ctx.panels}, key=str):
            scores = np.concatenate(
                [r.mean_return for c, r in ctx.panels.items() if value_text(getattr(c, f)) == v]
            )
            out.append(f"| {v} | {len(scores)} | {fmt(*stats.iqm_ci(scores), 1)} |")
        out.append("")
    return out


def orders_section(ctx: SweepContext) -> list[str]:
    """Backward against every other order at equal values of the other varying fields."""
    prs, fields = ctx.panels, ctx.fields
    if "order" not in fields:
        return []
    pairs = [
        (
            cfg,
            other_cfg,
            compare.difference(bwd.mean_return, other.mean_return, (bwd.learned, other.learned)),
        )
        for cfg, bwd in prs.items()
        if cfg.order == "backward"
        for other_cfg, other in prs.items()
        if compare.order_pair(cfg, other_cfg, rates_may_differ=False)
    ]
    if not pairs:
        return []
    rest = [f for f in fields if f != "order"]
    words = compare.holm([d for _, _, d in pairs])
    rows = [
        f"| {label(cfg, rest)} | backward vs {other_cfg.order} | {compare.interval_text(d, 1)} | "
        f"{fmt(*d.improvement, 2)} | **{compare.verdict(d, w)}** |"
        for (cfg, other_cfg, d), w in zip(pairs, words, strict=True)
    ]
    return [
        "## Backward against the other orders",
        "",
        f"Rule: {ORDER_RULE}",
        "",
        compare.family_line([d for _, _, d in pairs]),
        "",
        "| at | comparison | mean-return difference, IQM [95% BCa CI] | P(backward > other) "
        "| verdict |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]


SECTIONS = (title_section, configs_section, by_field_section, orders_section)


def write(root: Path, title: str, dest: Path | None = None) -> Path:
    ctx = SweepContext.read(root, title)
    lines = [line for section in SECTIONS for line in section(ctx)]
    plot_learning_curves(
        {
            r.label: pd.concat([m.assign(seed=i) for i, m in enumerate(r.metrics)])
            for r in ctx.panels.values()
        },
        Path(dest or root) / "report.png",
        title=title,
    )
    path = Path(dest or root) / "report.md"
    files.write_text(path, "\n".join(lines) + "\n")
    return path
