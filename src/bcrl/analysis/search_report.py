"""DIR/report.md of a `bcrl search` store: its trials, the best one, the pruned ones, and the
best trial's score on the evaluation seeds (`experiments.search` plans and runs them). The
report is `SECTIONS`, functions of one `SearchContext`, as the reproduce report's."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bcrl import stats
from bcrl.analysis.compare import fmt_ci
from bcrl.config import parse_seeds
from bcrl.errors import ConfigError
from bcrl.experiments import search as searches
from bcrl.experiments import search_spec
from bcrl.experiments.search_spec import Search
from bcrl.io import files, store


@dataclass(frozen=True)
class SearchContext:
    """What every section reads, worked out once: the search, its finished trials, the best
    one (or why there is none) and the evaluation seeds."""

    root: Path
    search: Search
    eval_seeds: tuple[int, ...] | None
    rows: list
    top: dict | None
    no_best: str | None  # why no trial is the best, where none is

    @classmethod
    def read(cls, root: Path, search: Search, eval_seeds=None) -> SearchContext:
        rows = searches.trials(root, search)
        top, why = None, None
        if rows:
            try:
                top = searches.best(rows)
            except ConfigError as e:
                why = str(e)
        return cls(root, search, eval_seeds, rows, top, why)


def setup_section(ctx: SearchContext) -> list[str]:
    search = ctx.search
    return [
        f"# Search: {search.name}",
        "",
        f"Sampler **{search.sampler}** (seed {search.seed}), {search.trials} trials, pruner "
        f"**{search.pruner}**, score `{search.score}` (IQM over the tuning seeds "
        f"{searches.seed_span(search.seeds)}, trained one at a time; a pruned trial stops "
        "early). Fields: "
        + "; ".join(
            f"`{k}` in {list(v)}"
            if isinstance(v, tuple)
            else f"`{k}` in [{v.low:g}, {v.high:g}]{' (log)' if v.log else ''}"
            for k, v in search.fields.items()
        )
        + ". Shared: "
        + ", ".join(f"{k} = {v}" for k, v in search.base.items())
        + ".",
        "",
    ]


def trials_section(ctx: SearchContext) -> list[str]:
    """Every finished trial: its parameters, state and score over the tuning seeds it ran."""
    if not ctx.rows:
        return ["No trial has finished yet.", ""]
    names = list(ctx.search.fields)
    lines = [
        "| trial | " + " | ".join(names) + " | state | seeds | score IQM [95% CI] |",
        "|---|" + "---|" * (len(names) + 3),
    ]
    for r in sorted(ctx.rows, key=lambda r: r["number"]):
        sc = np.array(r["scores"])
        cell = (
            fmt_ci(*stats.iqm_ci(sc))
            if len(sc) > 1 and np.isfinite(sc).all()
            else (f"{sc[0]:.0f}" if len(sc) == 1 and np.isfinite(sc[0]) else "diverged")
        )
        lines.append(
            f"| {r['number']} | "
            + " | ".join(searches.param_text(r["params"][k]) for k in names)
            + f" | {r['state']} | {len(sc)} | {cell} |"
        )
    return [*lines, ""]


def best_section(ctx: SearchContext) -> list[str]:
    """The best trial and the pruned ones (or why no trial is the best)."""
    if ctx.no_best is not None:
        return [ctx.no_best, ""]
    if ctx.top is None:
        return []
    top, rows = ctx.top, ctx.rows
    pruned = [r["number"] for r in rows if r["state"] == "pruned"]
    label = ", ".join(f"{k} = {searches.param_text(v)}" for k, v in top["params"].items())
    return [
        f"**Best trial: {top['number']}** ({label}), {top['value']:.1f} on the tuning seeds. "
        + (
            f"Pruned: {', '.join(map(str, pruned))} ({len(pruned)} of {len(rows)})."
            if pruned
            else "No trial was pruned."
        ),
        "",
    ]


def evaluation_section(ctx: SearchContext) -> list[str]:
    """The best trial's score on the evaluation seeds, where it was trained there."""
    if ctx.top is None or not ctx.eval_seeds:
        return []
    search, top, seeds = ctx.search, ctx.top, ctx.eval_seeds
    got = [searches.seed_score(ctx.root, top["config"], s, search.score) for s in seeds]
    if not all(g is not None for g in got):
        return []
    sc = np.array(got, dtype=float)
    records = [store.run_status(ctx.root, top["config"], s) or {} for s in seeds]
    solved = [r.get("solved_episode") is not None for r in records]
    return [
        f"On the evaluation seeds {searches.seed_span(seeds)} (never used to choose): "
        f"`{search.score}` {fmt_ci(*stats.iqm_ci(sc))} (IQM [95% CI]), solved "
        f"{sum(solved)}/{len(solved)}. The best of several trials on the tuning seeds "
        "is optimistic there; this number is not.",
        "",
    ]


SECTIONS = (setup_section, trials_section, best_section, evaluation_section)


def text(root: Path, search: Search, eval_seeds=None) -> str:
    """DIR/report.md's text of a search: `SECTIONS` of one `SearchContext`."""
    ctx = SearchContext.read(root, search, eval_seeds)
    return "\n".join(line for section in SECTIONS for line in section(ctx))


def write(directory: Path, dest: Path | None = None) -> Path:
    """report.md of a search store, from its recorded spec, study and runs."""
    try:
        manifest = files.read_json(directory / searches.MANIFEST)
        s = search_spec.parse(tomllib.loads(manifest["spec"]), f"{directory.name}/search.json")
        seeds = manifest.get("eval_seeds")
        seeds = None if seeds is None else parse_seeds(seeds)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(
            f"{directory / searches.MANIFEST} is damaged ({type(e).__name__}); it holds the "
            "search's spec: restore it"
        ) from None
    searches.check_available()
    path = (dest or directory) / "report.md"
    files.write_text(path, text(directory, s, seeds))
    return path
