"""DIR/report.md of a `bcrl search` store: its trials, the best one, the pruned ones, and the
best trial's score on the evaluation seeds (`experiments.search` plans and runs them)."""

from __future__ import annotations

import tomllib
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


def text(root: Path, search: Search, eval_seeds=None) -> str:
    """DIR/report.md's text of a search: every finished trial (parameters, state, score over the
    tuning seeds it ran), the best one, the pruned ones, and the best trial's evaluation on the
    evaluation seeds where it was trained there."""
    rows = searches.trials(root, search)
    lines = [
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
    if not rows:
        return "\n".join(lines + ["No trial has finished yet.", ""])
    names = list(search.fields)
    lines += [
        "| trial | " + " | ".join(names) + " | state | seeds | score IQM [95% CI] |",
        "|---|" + "---|" * (len(names) + 3),
    ]
    for r in sorted(rows, key=lambda r: r["number"]):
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
    pruned = [r["number"] for r in rows if r["state"] == "pruned"]
    lines += [""]
    try:
        top = searches.best(rows)
    except ConfigError as e:
        return "\n".join(lines + [str(e), ""])
    label = ", ".join(f"{k} = {searches.param_text(v)}" for k, v in top["params"].items())
    lines += [
        f"**Best trial: {top['number']}** ({label}), {top['value']:.1f} on the tuning seeds. "
        + (
            f"Pruned: {', '.join(map(str, pruned))} ({len(pruned)} of {len(rows)})."
            if pruned
            else "No trial was pruned."
        ),
        "",
    ]
    if eval_seeds:
        got = [searches.seed_score(root, top["config"], s, search.score) for s in eval_seeds]
        if all(g is not None for g in got):
            sc = np.array(got, dtype=float)
            records = [store.run_status(root, top["config"], s) or {} for s in eval_seeds]
            solved = [r.get("solved_episode") is not None for r in records]
            lines += [
                f"On the evaluation seeds {searches.seed_span(eval_seeds)} (never used to choose): "
                f"`{search.score}` {fmt_ci(*stats.iqm_ci(sc))} (IQM [95% CI]), solved "
                f"{sum(solved)}/{len(solved)}. The best of several trials on the tuning seeds "
                "is optimistic there; this number is not.",
                "",
            ]
    return "\n".join(lines)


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
