"""`bcrl report DIR` for a reproduce or compare store: the report is `SECTIONS`, functions of
one `ReportContext` (the store, its experiments as tuned so far, the loaded runs, the family
of comparisons and its verdicts, computed once), each returning its lines, in the order a
reader meets them. Adding a section is one function and one entry in `SECTIONS`. What has
logic of its own lives beside it: the panel tables, provenance and claims in `sections.py`,
the comparison tables and headline in `comparisons.py`, the verdict rule in `compare.py`, the
figures in `figures.py`, the tuning section in `tuning_report.py`."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field, replace
from pathlib import Path

from bcrl.analysis import compare, effect_by_rate, sections
from bcrl.analysis.compare import order_pair
from bcrl.analysis.comparisons import (
    Comparison,
    comparison_lines,
    comparisons,
    headline_lines,
)
from bcrl.analysis.data import PanelRun, StoreData, seeds_in_store
from bcrl.analysis.figures import PROFILE_CAPTION, plot_experiment, plot_profiles
from bcrl.errors import ConfigError
from bcrl.experiments import runner, spec
from bcrl.experiments.spec import Experiment
from bcrl.io import files, store

__all__ = ["PanelRun", "StoreData", "order_pair", "seeds_in_store", "write_report"]


@dataclass
class ReportContext:
    """Everything a section reads: the store, its experiments as tuned so far, the loaded runs,
    and what follows from them once (the finished panels shown, the comparisons of the family
    and their verdicts), computed before any section is written."""

    root: Path
    out_dir: Path
    seeds: list
    timings: dict | None
    tunings: dict  # name -> the tuning of a tuned experiment
    originals: dict[str, Experiment]  # a tuned spec's arms, before resolution
    resolved: dict  # name -> the tuned experiment at its chosen rates (None: not yet)
    pending: list[Experiment]  # tuned, no panel evaluated yet
    experiments: list[Experiment]  # resolved, in the manifest's order
    data: StoreData
    shown: dict[str, Experiment] = field(default_factory=dict)  # their finished panels
    missing: dict[str, list] = field(default_factory=dict)  # name -> (panel id, why)
    compared: list[Comparison] = field(default_factory=list)  # the family, in table order
    words: list[str] = field(default_factory=list)  # the family's verdicts

    @property
    def paper(self) -> bool:
        return any(e.section == "paper" for e in self.experiments + self.pending)


def report_context(root: Path, experiments: list[Experiment], seeds, timings, out_dir: Path):
    from bcrl.experiments import tuning

    tunings = {e.name: tuning.tune_experiment(root, e) for e in experiments if not e.resolved}
    resolved = {
        n: _evaluated(root, tuning.resolve(e, tunings[n]), seeds)
        for n, e in _by_name(experiments, tunings)
    }
    pending = [e for e in experiments if e.name in resolved and resolved[e.name] is None]
    order = [resolved.get(e.name) or e for e in experiments]
    shown = [e for e in order if e.resolved]
    ctx = ReportContext(
        root, out_dir, list(seeds), timings, tunings, {e.name: e for e in experiments},
        resolved, pending, shown, StoreData(root, shown, seeds),
    )  # fmt: skip
    for exp in ctx.experiments:
        done, ctx.missing[exp.name] = _finished_panels(ctx.data, exp)
        if not done:
            continue
        exp = ctx.shown[exp.name] = dataclasses.replace(exp, panels=tuple(done))
        for panel in exp.panels:
            if effect_by_rate.panel_grid(ctx.data.panel_runs(exp.name, panel.id)) is not None:
                continue  # one arm at orders x rates: compared rate by rate (Effect by rate),
                # not pair by pair across rates, and outside the family (its same-rate pairs
                # repeat other panels' configs)
            ctx.compared += comparisons(
                ctx.data,
                exp,
                panel,
                with_reference=exp.name in tunings or panel.compared_reference,
                runner_up=tuning.runner_ups(tunings[exp.name]) if exp.name in tunings else None,
            )
    ctx.words = compare.holm([r.diff for r in ctx.compared])
    return ctx


def title_section(ctx: ReportContext) -> list[str]:
    everything = ctx.experiments + ctx.pending
    if ctx.paper:
        title = "# Reproduction of Ko (2023), Backward Curriculum Reinforcement Learning"
    elif all(e.section == "beyond" for e in everything):
        title = (
            "# Beyond the paper: backward ordering for A2C, PPO, DQN and SAC, order schedules, "
            "sparse rewards"
        )
    elif all(e.section == "mechanism" for e in everything):
        title = "# Why backward helps where it does: the per-step mechanism, one switch per panel"
    else:  # a store of other specs (the mechanism's, a user's) is titled by them
        title = "# " + "; ".join(e.title for e in everything)
    # the reference's rate: the best of several, tuned, or the one rate a panel gives it
    chosen = ctx.tunings or any(len(p.reference) > 1 for e in everything for p in e.panels)
    where = "at its best learning rate" if chosen else "at the learning rate given"
    seeds = ctx.seeds
    return [
        title,
        "",
        f"Store: `{ctx.root}`; seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}). Curves: IQM across "
        "seeds of the 100-episode moving average with a 95% bootstrap band (by environment "
        "steps up to the median seed's total, a seed past its end holding its last value); "
        "dotted: the "
        f"same algorithm with one optimizer step per episode {where}. "
        "Episodes-to-solve counts an unsolved seed at the budget.",
    ]


def headline_section(ctx: ReportContext) -> list[str]:
    """In short: backward at its tuned rate against the others (the family's tuned rows)."""
    lines = headline_lines(ctx.compared, ctx.words, set(ctx.tunings)) if ctx.compared else []
    return [*lines, ""]


def incomplete_section(ctx: ReportContext) -> list[str]:
    root, seeds = ctx.root, ctx.seeds
    short = sorted(
        {
            store.config_key(c)
            for e in ctx.experiments
            for c in e.configs()
            if sum(store.run_status(root, c, s) is not None for s in seeds) < len(seeds)
        }
    )
    if not short:
        return []
    return [
        f"**Incomplete store**: {len(short)} "
        + ("config has" if len(short) == 1 else "configs have")
        + f" fewer than {len(seeds)} finished "
        "seeds (each table row gives its count; claims on them rest on fewer seeds). "
        "Run `bcrl reproduce` again on this folder to finish them.",
        "",
    ]


def provenance_section(ctx: ReportContext) -> list[str]:
    from bcrl.experiments import tuning

    read = [c for e in ctx.originals.values() for c in tuning.stored_configs(ctx.root, e)]
    return sections.provenance_lines(ctx.root, read, ctx.seeds, ctx.timings)


def tuning_progress_section(ctx: ReportContext) -> list[str]:
    """Tuned experiments not evaluated yet (their tuning so far), and those evaluated in part."""
    from bcrl.analysis import tuning_report
    from bcrl.experiments import tuning

    out: list[str] = []
    root, seeds, tunings = ctx.root, ctx.seeds, ctx.tunings
    for exp in ctx.pending:
        chosen = tuning.resolve(exp, tunings[exp.name])
        configs = chosen.configs() if chosen is not None else []
        stored = sum(store.run_status(root, c, s) is not None for c in configs for s in seeds)
        evaluation = (stored, len(configs) * len(seeds))
        line = tuning_report.progress_line(exp, tunings[exp.name], evaluation)
        out += [f"## {exp.title}", "", line, ""]
        png = ctx.out_dir / f"{exp.name}-tuning.png"
        tuning_report.plot_tuning(exp, tunings[exp.name], png)
        out += tuning_report.tuning_lines(exp, tunings[exp.name], png, root)
    for name, r in ctx.resolved.items():
        if r is not None and len(r.panels) < len(ctx.originals[name].panels):
            out += [
                f"**{name}**: "
                + ("panels " if len(r.panels) > 1 else "panel ")
                + ", ".join(p.id for p in r.panels)
                + (" are" if len(r.panels) > 1 else " is")
                + " tuned and "
                "evaluated; " + tuning_report.progress_line(ctx.originals[name], tunings[name]),
                "",
            ]
    return out


def experiments_section(ctx: ReportContext) -> list[str]:
    """Per experiment: its figure, training time, panel tables, profiles, diagnostics, effect
    by rate and tuning."""
    from bcrl.analysis import mechanism_report, tuning_report

    out: list[str] = []
    data, out_dir, tunings = ctx.data, ctx.out_dir, ctx.tunings
    for name in (e.name for e in ctx.experiments):
        missing = ctx.missing[name]
        if name not in ctx.shown:
            exp = next(e for e in ctx.experiments if e.name == name)
            out += [f"## {exp.title}", "", f"Not run yet: {missing[0][1]}", ""]
            continue
        exp = ctx.shown[name]
        png = out_dir / f"{exp.name}.png"
        plot_experiment(data, exp, png)
        out += [f"## {exp.title}", "", f"![{exp.name}]({png.name})", ""]
        out += [f"Panel {pid} not run yet: {e}" for pid, e in missing] + ([""] if missing else [])
        if ctx.timings and exp.name in ctx.timings:
            t = ctx.timings[exp.name]
            out += [
                f"Training time of its seed batches, summed: {t:.0f} s "
                f"({t / 3600:.1f} h; batches ran side by side, so the elapsed "
                "time is about this over the number of workers).",
                "",
            ]
        for panel in exp.panels:
            out += sections.panel_table(data, exp, panel)
        profiles = out_dir / f"{exp.name}-profiles.png"
        plot_profiles(data, exp, profiles)
        out += [f"![{exp.name} profiles]({profiles.name})", "", PROFILE_CAPTION, ""]
        out += mechanism_report.diagnostics_lines(data, exp, ctx.root)
        original = ctx.originals[exp.name]
        out += _effect_by_rate(data, original, exp, tunings.get(exp.name), out_dir)
        if exp.name in tunings:
            png = out_dir / f"{exp.name}-tuning.png"
            tuning_report.plot_tuning(original, tunings[exp.name], png)
            out += tuning_report.tuning_lines(original, tunings[exp.name], png, ctx.root)
    return out


def comparisons_section(ctx: ReportContext) -> list[str]:
    return comparison_lines(ctx.compared, ctx.words) if ctx.compared else []


def what_helps_section(ctx: ReportContext) -> list[str]:
    from bcrl.analysis import mechanism_report

    verdicts = {
        (r.exp, r.panel, r.label, r.other): (r.diff, w)
        for r, w in zip(ctx.compared, ctx.words, strict=True)
    }
    out: list[str] = []
    for exp in ctx.shown.values():
        if exp.switches_from in {p.id for p in exp.panels}:
            out += mechanism_report.what_helps_lines(ctx.data, exp, verdicts)
    return out


def claims_section(ctx: ReportContext) -> list[str]:
    if not ctx.paper:
        return []
    return sections.claims_lines(ctx.data, ctx.experiments, list(ctx.shown), ctx.seeds)


# A report, in reading order: a new section is one function of the context and one entry here.
SECTIONS = (
    title_section,
    headline_section,
    incomplete_section,
    provenance_section,
    tuning_progress_section,
    experiments_section,
    comparisons_section,
    what_helps_section,
    claims_section,
)


def write_report(
    root: Path,
    experiments: list[Experiment],
    seeds,
    timings: dict | None = None,
    dest: Path | None = None,
) -> Path:
    """DEST/report.md and its figures (DEST: the store, or another folder for a store that
    cannot be written) from the store ROOT: the SECTIONS of its context, in order."""
    root = Path(root)
    out_dir = Path(dest) if dest is not None else root
    ctx = report_context(root, experiments, seeds, timings, out_dir)
    out = [line for section in SECTIONS for line in section(ctx)]
    path = out_dir / "report.md"
    files.write_text(path, "\n".join(out) + "\n")
    return path


def _effect_by_rate(data: StoreData, original, exp, tunings, out_dir: Path) -> list[str]:
    """The effect-by-rate section of one experiment: a tuned one's panels on their tuning seeds,
    a panel of orders x rates on the evaluation seeds; nothing where no panel has a grid."""
    cs = []
    if tunings is not None:
        for panel in original.panels:
            grid = effect_by_rate.tuning_grids(data.root, panel, tunings)
            seeds = next(iter(tunings.values())).tune.seeds
            cs += effect_by_rate.curves(grid, panel.title, f"tuning seeds {_span(seeds)}")
    else:
        for panel in exp.panels:
            found = effect_by_rate.panel_grid(data.panel_runs(exp.name, panel.id))
            if found is not None:
                where = f"evaluation seeds {_span(data.seeds)}"
                cs += effect_by_rate.curves(found, panel.title, where)
    if not cs:
        return []
    png = out_dir / f"{exp.name}-effect-by-rate.png"
    effect_by_rate.plot(cs, png)
    return effect_by_rate.lines(cs, png)


def _span(seeds) -> str:
    seeds = sorted(seeds)
    contiguous = seeds == list(range(seeds[0], seeds[-1] + 1))
    return f"{seeds[0]}-{seeds[-1]}" if contiguous else ", ".join(map(str, seeds))


def _finished_panels(data: StoreData, exp: Experiment):
    """The panels of `exp` each of whose runs has a finished seed, and (panel id, why) of the
    others: a long experiment's report shows what has finished."""
    done, missing = [], []
    for panel in exp.panels:
        try:
            data.panel_runs(exp.name, panel.id)
            done.append(panel)
        except KeyError as e:
            missing.append((panel.id, e.args[0]))
    return done, missing


def _evaluated(root: Path, exp: Experiment | None, seeds) -> Experiment | None:
    """A resolved tuned experiment cut to the panels whose every run has an evaluation seed
    stored (a panel tuned but not yet evaluated waits), or None when no panel has."""

    if exp is None:
        return None
    panels = tuple(
        p
        for p in exp.panels
        if all(
            any(store.run_status(root, r.config, s) is not None for s in seeds)
            for r in p.runs + p.reference
        )
    )
    return replace(exp, panels=panels) if panels else None


def _by_name(experiments, tunings):
    return [(e.name, e) for e in experiments if e.name in tunings]


def write_store_report(root: Path, dest: Path | None = None) -> Path:
    """report.md of a store `bcrl reproduce` or `bcrl compare` wrote, from its manifest (the
    experiments it holds) and, for spec files, the copies it keeps of them."""
    manifest = root / runner.MANIFEST
    try:
        m = files.read_json(manifest)
        names, quick = list(m["experiments"]), m.get("quick", False)
        if not isinstance(quick, bool) or not all(isinstance(n, str) for n in names):
            raise TypeError("wrong types")
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(
            f"{manifest} is damaged ({type(e).__name__}); it lists the experiments of the store: "
            "restore it, or rerun `bcrl reproduce NAME --out DIR` to write it again"
        ) from None
    exps = []
    for n in names:
        if not spec.packaged(n) and not (root / runner.SPECS / f"{n}.toml").is_file():
            raise ConfigError(
                f"{root}: experiment {n!r} came from a spec file the store does not keep "
                f"(older stores did not keep specs); rerun `bcrl reproduce SPEC --out {root}` "
                "(it trains nothing already stored) to keep it"
            )
        source = n if spec.packaged(n) else str(root / runner.SPECS / f"{n}.toml")
        exps.append(spec.load(source, quick=quick))
    seeds = seeds_in_store(root, exps)
    return write_report(root, exps, seeds, runner.figure_timings(root, exps, seeds), dest)
