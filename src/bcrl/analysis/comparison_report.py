"""A comparison's store read back (`bcrl compare`'s printed tables and `bcrl.compare`'s
result): the tuning table and its effect-by-rate headlines, the solve table, the summary of
`bcrl train`, the verdicts by the reports' rule, each arm's training time. The comparison is
planned in `experiments.comparison` and trained by `bcrl.workflows.compare`."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import pandas as pd

from bcrl import stats
from bcrl.analysis import compare as rule
from bcrl.analysis import comparisons, effect_by_rate, summary, tuning_report
from bcrl.analysis.data import StoreData
from bcrl.experiments import comparison as cmp
from bcrl.experiments import tuning
from bcrl.io import files, store


@dataclass(frozen=True)
class CompareResult:
    """What a comparison found, as data (the printed tables are `lines`)."""

    store: Path
    report: Path  # STORE/report.md, with the figures beside it
    figure: Path  # STORE/compare.png: the curves at the compared (tuned) rates
    arms: pd.DataFrame  # per arm: rate, seeds, solved, IQM [95% CI] of the scores
    verdicts: pd.DataFrame  # backward against each other arm, by the reports' rule
    tuning: pd.DataFrame | None  # per arm and rate tried: score IQM [95% CI], chosen, flags
    lines: list[str]
    runs_trained: int
    failures: dict  # config key -> error, for configs that raised (their arms are missing)


def read(out: Path, exp, seeds, summary: dict | None = None) -> CompareResult:
    """The comparison `exp` (from `plan`) as its store `out` holds it, on `seeds`; `summary`:
    the runner's, for the runs trained and the failures."""
    out = Path(out)
    report = out / "report.md"
    summary = summary or {"runs": 0, "failures": {}}
    tunings = tuning.tune_experiment(out, exp) if exp.tune is not None else None
    resolved = tuning.resolve(exp, tunings) if tunings is not None else exp
    lines: list[str] = []
    tuning_frame = None
    if tunings is not None:
        tuning_frame = tuning_report.tuning_frame(exp, tunings)
        lines += tuning_report.tuning_text(exp, tuning_frame)
        lines += _effect_by_rate_lines(out, exp, tunings) + [""]
    empty = pd.DataFrame()
    if resolved is None:
        lines.append("tuning unfinished (a config failed); no arm evaluated")
        return CompareResult(
            out, report, out / f"{cmp.NAME}.png", empty, empty, tuning_frame, lines,
            summary["runs"], summary["failures"],
        )  # fmt: skip
    data = StoreData(out, [resolved], seeds)
    panel = resolved.panels[0]
    try:
        runs = data.panel_runs(cmp.NAME, panel.id)
    except KeyError as e:
        lines.append(f"an arm has no finished run ({e.args[0]}); see the failed.json beside it")
        return CompareResult(
            out, report, out / f"{cmp.NAME}.png", empty, empty, tuning_frame, lines,
            summary["runs"], summary["failures"],
        )  # fmt: skip
    ref = data.reference(cmp.NAME, panel.id)
    arms = dict(runs) | ({cmp.REFERENCE: ref} if ref is not None else {})
    runner_up = tuning.runner_ups(tunings) if tunings is not None else None
    rows = comparisons.comparisons(data, resolved, panel, ref is not None, runner_up)
    words = rule.holm([r.diff for r in rows])
    lines += _header(resolved, arms, seeds)
    lines += _solve_table(arms, seeds)
    lines += _summary_lines(arms)
    lines += [
        f"{r.label} vs {r.other}: {r.fragile().removeprefix('; ').replace('**', '')}"
        for r in rows
        if r.fragile()
    ]
    lines.append("wall: " + ", ".join(f"{k} {_wall(out, a):.0f} s" for k, a in arms.items()))
    return CompareResult(
        out,
        report,
        out / f"{cmp.NAME}.png",
        _arms_frame(arms),
        comparisons.verdict_frame(rows, words),
        tuning_frame,
        lines,
        summary["runs"],
        summary["failures"],
    )


def _effect_by_rate_lines(out: Path, exp, tunings) -> list[str]:
    """The report's effect-by-rate headlines, on the tuning seeds (every grid rate is trained
    there): backward - each other order at every common rate."""
    seeds = next(iter(tunings.values())).tune.seeds
    where = f"tuning seeds {', '.join(map(str, seeds))}"
    return [
        f"effect by rate ({where}), backward - {c.other}: {effect_by_rate.headline(c)}"
        for panel in exp.panels
        for c in effect_by_rate.curves(
            effect_by_rate.tuning_grids(out, panel, tunings), panel.title, where
        )
    ]


def _header(exp, arms: dict, seeds) -> list[str]:
    first = next(iter(arms.values())).config
    rates = ", ".join(f"{k} {a.config.lr:g}" for k, a in arms.items())
    return [
        "",
        f"{first.env} {first.algo}, granularity={first.granularity}, lr: {rates}, "
        f"{first.episodes:,} episodes x {len(seeds)} seed{'s' if len(seeds) != 1 else ''}",
    ]


def _solve_table(arms: dict, seeds) -> list[str]:
    first = next(iter(arms.values()))
    if first.threshold is None:
        return []
    w = max(22, *(len(k) + 2 for k in arms))
    out = [
        f"episodes until the 100-episode average reached {first.threshold:g}, per seed:",
        "seed  " + "".join(f"{k:>{w}}" for k in arms),
    ]
    solved = {k: a._solved() for k, a in arms.items()}
    n = min(len(v) for v in solved.values())
    names = seeds if n == len(seeds) else range(n)  # an arm short of seeds: by position
    for i, seed in zip(range(n), names, strict=True):
        cells = ["not solved" if solved[k][i] is None else f"{solved[k][i]}" for k in arms]
        out.append(f"{seed:<6}" + "".join(f"{c:>{w}}" for c in cells))
    return [*out, ""]


def _summary_lines(arms: dict) -> list[str]:
    """`analysis.summary`'s table and differences (what `bcrl train` prints), from the store."""
    results = {
        k: SimpleNamespace(
            metrics=pd.concat([m.assign(seed=i) for i, m in enumerate(a.metrics)]),
            spec=SimpleNamespace(solve_threshold=a.threshold),
            config=a.config,
        )
        for k, a in arms.items()
    }
    return summary.lines(results)


def _arms_frame(arms: dict) -> pd.DataFrame:
    rows = []
    for k, a in arms.items():
        row = {"arm": k, "lr": a.config.lr, "seeds": len(a.metrics)}
        if a.threshold is not None:
            row["solved"] = int(a.solved_mask.sum())
        scores = {"mean_return": a.mean_return, "final_return": a.final}
        if a.threshold is not None:
            scores["episodes_to_solve"] = a.solve
        for name, x in scores.items():
            p, lo, hi = stats.iqm_ci(x) if len(x) > 1 else (float(x[0]),) * 3
            row |= {name: p, f"{name}_lo": lo, f"{name}_hi": hi}
        rows.append(row)
    return pd.DataFrame(rows)


def _wall(out: Path, run) -> float:
    """Training seconds of an arm's seed batches, from their records."""
    batches = {}
    for path in sorted((out / store.RUNS / store.config_key(run.config)).glob("seed_*/run.json")):
        rec = files.read_json(path)
        batches[tuple(rec.get("batch_seeds", [rec["seed"]]))] = rec.get("batch_wall_time_s", 0.0)
    return sum(batches.values())
