"""`bcrl report DIR`: a table per panel, the claims table and the provenance of the numbers,
from the run store alone, in the order a reader meets them. The comparison tables (which runs
pair, the headline, near-ties) are `comparisons.py`'s, the verdict rule `compare.py`'s, the
figures `figures.py`'s, the data access `data.py`'s, the tuning section `tuning_report.py`'s,
sweep reports `store_runs.py`'s. One job: assembling the report's text (~470 lines). It stays
one module because what is left is one sequence: the sections in reading order over the same
loaded store; each part with logic of its own already lives in the modules above."""

from __future__ import annotations

import dataclasses
from collections import Counter
from dataclasses import replace
from pathlib import Path

from bcrl import stats
from bcrl.analysis import claims, compare, effect_by_rate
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
from bcrl.experiments.spec import TUNED, Experiment
from bcrl.io import store
from bcrl.io.provenance import kernel_of

__all__ = ["PanelRun", "StoreData", "order_pair", "seeds_in_store", "write_report"]


_fmt = compare.fmt_ci


def panel_table(data: StoreData, exp: Experiment, panel) -> list[str]:
    runs = dict(data.panel_runs(exp.name, panel.id))
    ref = data.reference(exp.name, panel.id)
    rows = list(runs.items()) + ([(f"reference: {ref.label}", ref)] if ref else [])
    # runs evaluated during training are also scored on their evaluation returns (training
    # returns mix how well an order explores with how well it learns)
    evaluated = all(r.evaluations is not None for _, r in rows)
    lines = [
        f"**{panel.title}** ({_budgets(panel)})",
        "",
        f"| config | seeds | {_solve_unit(rows)}-to-solve, IQM [95% CI] | solved | "
        "mean return, IQM [95% CI] "
        "| final 100-ep avg, IQM [95% CI] | diverged |"
        + (" final evaluation, deterministic, IQM [95% CI] |" if evaluated else ""),
        "|---|---|---|---|---|---|---|" + ("---|" if evaluated else ""),
    ]
    for label, r in rows:
        final = stats.iqm_ci(r.final)
        digits = 3 if max(map(abs, final)) < 1 else 1
        ev = f" {_fmt(*stats.iqm_ci(r.final_eval), digits)} |" if evaluated else ""
        solve = (
            f"{_fmt(*stats.iqm_ci(r.solve))} | {r.solved_fraction:.0%}"
            if r.threshold is not None
            else "n/a | n/a"  # the env has no threshold (Pendulum)
        )
        mean = stats.iqm_ci(r.mean_return)
        lines.append(
            f"| {label} | {len(r.metrics)} | {solve} | {_fmt(*mean, digits)} | "
            f"{_fmt(*final, digits)} | "
            f"{int(r.diverged.sum())} |{ev}"
        )
    if "backward" in runs and "forward" in runs and runs["backward"].threshold is not None:
        p = stats.probability_of_improvement(-runs["backward"].solve, -runs["forward"].solve)
        lines += ["", f"P(backward solves sooner than forward) = {_fmt(*p, 2)}"]
    return lines + [""]


def write_report(
    root: Path,
    experiments: list[Experiment],
    seeds,
    timings: dict | None = None,
    dest: Path | None = None,
) -> Path:
    """DEST/report.md and its figures (DEST: the store, or another folder for a store that
    cannot be written) from the store ROOT."""
    from bcrl.analysis import mechanism_report, tuning_report
    from bcrl.experiments import tuning

    root = Path(root)
    out_dir = Path(dest) if dest is not None else root
    tunings = {e.name: tuning.tune_experiment(root, e) for e in experiments if not e.resolved}
    resolved = {
        n: _evaluated(root, tuning.resolve(e, tunings[n]), seeds)
        for n, e in _by_name(experiments, tunings)
    }
    pending = [e for e in experiments if e.name in resolved and resolved[e.name] is None]
    originals = {e.name: e for e in experiments}  # a tuned spec's arms, before resolution
    order = [resolved.get(e.name) or e for e in experiments]
    experiments = [e for e in order if e.resolved]
    data = StoreData(root, experiments, seeds)
    everything = experiments + pending
    paper = any(e.section == "paper" for e in everything)
    if paper:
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
    chosen = tunings or any(len(p.reference) > 1 for e in everything for p in e.panels)
    where = "at its best learning rate" if chosen else "at the learning rate given"
    out = [
        title,
        "",
        f"Store: `{root}`; seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}). Curves: IQM across "
        "seeds of the 100-episode moving average with a 95% bootstrap band (by environment "
        "steps up to the median seed's total, a seed past its end holding its last value); "
        "dotted: the "
        f"same algorithm with one optimizer step per episode {where}. "
        "Episodes-to-solve counts an unsolved seed at the budget.",
        "",
    ]
    short = sorted(
        {
            store.config_key(c)
            for e in experiments
            for c in e.configs()
            if sum(store.run_status(root, c, s) is not None for s in seeds) < len(seeds)
        }
    )
    if short:
        out += [
            f"**Incomplete store**: {len(short)} "
            + ("config has" if len(short) == 1 else "configs have")
            + f" fewer than {len(seeds)} finished "
            "seeds (each table row gives its count; claims on them rest on fewer seeds). "
            "Run `bcrl reproduce` again on this folder to finish them.",
            "",
        ]
    read = [c for e in originals.values() for c in tuning.stored_configs(root, e)]
    out += provenance_lines(root, read, seeds, timings)
    compared: list[Comparison] = []
    for exp in pending:  # no panel evaluated yet: its tuning so far
        chosen = tuning.resolve(exp, tunings[exp.name])
        configs = chosen.configs() if chosen is not None else []
        stored = sum(store.run_status(root, c, s) is not None for c in configs for s in seeds)
        evaluation = (stored, len(configs) * len(seeds))
        line = tuning_report.progress_line(exp, tunings[exp.name], evaluation)
        out += [f"## {exp.title}", "", line, ""]
        png = out_dir / f"{exp.name}-tuning.png"
        tuning_report.plot_tuning(exp, tunings[exp.name], png)
        out += tuning_report.tuning_lines(exp, tunings[exp.name], png, root)
    for name, r in resolved.items():
        if r is not None and len(r.panels) < len(originals[name].panels):
            out += [
                f"**{name}**: "
                + ("panels " if len(r.panels) > 1 else "panel ")
                + ", ".join(p.id for p in r.panels)
                + (" are" if len(r.panels) > 1 else " is")
                + " tuned and "
                "evaluated; " + tuning_report.progress_line(originals[name], tunings[name]),
                "",
            ]
    shown: dict[str, Experiment] = {}
    for exp in experiments:
        done, missing = _finished_panels(data, exp)
        if not done:
            out += [f"## {exp.title}", "", f"Not run yet: {missing[0][1]}", ""]
            continue
        exp = shown[exp.name] = dataclasses.replace(exp, panels=tuple(done))
        png = out_dir / f"{exp.name}.png"
        plot_experiment(data, exp, png)
        out += [f"## {exp.title}", "", f"![{exp.name}]({png.name})", ""]
        out += [f"Panel {pid} not run yet: {e}" for pid, e in missing] + ([""] if missing else [])
        if timings and exp.name in timings:
            out += [
                f"Training time of its seed batches, summed: {timings[exp.name]:.0f} s "
                f"({timings[exp.name] / 3600:.1f} h; batches ran side by side, so the elapsed "
                "time is about this over the number of workers).",
                "",
            ]
        for panel in exp.panels:
            out += panel_table(data, exp, panel)
            if effect_by_rate.panel_grid(data.panel_runs(exp.name, panel.id)) is not None:
                continue  # one arm at orders x rates: compared rate by rate (Effect by rate),
                # not pair by pair across rates, and outside the family (its same-rate pairs
                # repeat other panels' configs)
            compared += comparisons(
                data,
                exp,
                panel,
                with_reference=exp.name in tunings or panel.compared_reference,
                runner_up=tuning.runner_ups(tunings[exp.name]) if exp.name in tunings else None,
            )
        profiles = out_dir / f"{exp.name}-profiles.png"
        plot_profiles(data, exp, profiles)
        out += [f"![{exp.name} profiles]({profiles.name})", "", PROFILE_CAPTION, ""]
        out += mechanism_report.diagnostics_lines(data, exp, root)
        out += _effect_by_rate(data, originals[exp.name], exp, tunings.get(exp.name), out_dir)
        if exp.name in tunings:
            png = out_dir / f"{exp.name}-tuning.png"
            tuning_report.plot_tuning(originals[exp.name], tunings[exp.name], png)
            out += tuning_report.tuning_lines(originals[exp.name], tunings[exp.name], png, root)
    words = compare.holm([r.diff for r in compared])
    if compared:
        out += comparison_lines(compared, words)
        top = 3  # after the title and the store line
        out[top:top] = headline_lines(compared, words, set(tunings))
    verdicts = {
        (r.exp, r.panel, r.label, r.other): (r.diff, w)
        for r, w in zip(compared, words, strict=True)
    }
    for exp in shown.values():
        if exp.switches_from in {p.id for p in exp.panels}:
            out += mechanism_report.what_helps_lines(data, exp, verdicts)
    if not paper:
        path = out_dir / "report.md"
        store.write_text(path, "\n".join(out) + "\n")
        return path
    out += claims_lines(data, experiments, list(shown), seeds)
    path = out_dir / "report.md"
    store.write_text(path, "\n".join(out) + "\n")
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


_TUNABLE = {name.removesuffix("-tuned") for name in TUNED}


def claims_lines(data: StoreData, experiments, present: list[str], seeds) -> list[str]:
    """The claims C1-C11: one table per definition of "solved", each with the verdict at the
    paper's rate (the figure specs) and at tuned rates (the tuned spec of that figure)."""
    tuned = {e.tunes: e.name for e in experiments if e.tunes and e.name in present}
    out = [
        "## Claims",
        "",
        f"Verdict rule: {claims.RULES}",
        "",
        "At the paper's rate: the figure specs as the paper ran them (per-step arms at lr "
        "1e-4, or the rates a panel compares). At tuned rates: the tuned spec of the same "
        "figure, every arm at its own best rate (see its Tuning section); "
        + (f"tuned so far: {', '.join(sorted(tuned))}." if tuned else "none tuned yet."),
        "",
    ]
    for rule, solved_rule in (("ma100", None), ("paper", claims.paper_solved)):
        view = data.with_rule(solved_rule) if solved_rule else data
        out += [
            f"### Solved = {claims.SOLVED_RULES[rule]}",
            "",
            "| claim | figure | the paper says | at the paper's rate: measured | verdict | "
            "at tuned rates: measured | verdict |",
            "|---|---|---|---|---|---|---|",
        ]
        for c in claims.CLAIMS:
            fig = c.checks[0].figure
            if fig not in data.experiments or fig not in present:
                left = ("not run", "-")
            else:
                left = _claim_cells(c, view, view, seeds)
            if fig in tuned:
                right = _claim_cells(c, claims.Retargeted(view, tuned), view, seeds)
            elif fig in _TUNABLE:
                right = ("not tuned yet", "-")
            else:  # Figure 4's claims are about the rates it sweeps
                right = ("none: the claim names its rates", "-")
            out.append(
                f"| {c.id} | {c.figure} | {c.statement} | {left[0]} | **{left[1]}** | "
                f"{right[0]} | **{right[1]}** |"
            )
        out.append("")
    return out


def _claim_cells(claim, view, data, seeds) -> tuple[str, str]:
    verdict, measured = claims.evaluate(claim, view)
    try:
        fewest = min(
            len(r.metrics)
            for ch in claim.checks
            for r in view.panel_runs(ch.figure, ch.panel).values()
        )
    except KeyError:
        fewest = 0
    if fewest < len(seeds):  # no verdict from an unfinished config
        verdict = f"pending ({fewest} of {len(seeds)} seeds)"
    return "; ".join(measured), verdict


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


def _budgets(panel) -> str:
    """'episode budget 3000', each run's own where they differ (Figure 5(b)), or a step
    budget with its episode cap."""
    steps = {r.config.total_steps for r in panel.runs}
    if steps != {None} and len(steps) == 1:
        caps = {r.config.episodes for r in panel.runs}
        cap = f", at most {caps.pop()} episodes" if len(caps) == 1 else ""
        return f"budget {next(iter(steps)):,} env steps{cap}"
    budgets = {r.label: r.config.episodes for r in panel.runs}
    if len(set(budgets.values())) == 1:
        return f"episode budget {next(iter(budgets.values()))}"
    return "episode budget " + ", ".join(f"{label} {b}" for label, b in budgets.items())


def _solve_unit(rows) -> str:
    """'episodes' or 'env-steps' (under a step budget): what the table's to-solve counts."""
    units = {r.solve_unit for _, r in rows}
    return units.pop().replace(" ", "-") if len(units) == 1 else "episodes or env-steps"


def provenance_lines(root: Path, configs, seeds, timings: dict | None) -> list[str]:
    """Where the numbers come from, read from the run records of every run of `configs` (the
    report's: tuning runs, chosen rates, runner-ups) in the store: code commits, library
    versions, machines, and the summed training time."""

    commits: Counter[str] = Counter()
    libs: Counter[str] = Counter()
    machines: Counter[str] = Counter()
    kernels: Counter[str] = Counter()
    n = unsealed = on_eval_seeds = 0
    by_key = {store.config_key(c): c for c in configs}  # figures share runs: each once
    for key, cfg in by_key.items():
        stored = sorted(
            int(p.parent.name.removeprefix("seed_"))
            for p in (Path(root) / store.RUNS / key).glob("seed_*/run.json")
            if p.parent.name.removeprefix("seed_").isdigit()
        )
        for seed in stored:
            rec = store.run_status(root, cfg, seed)
            if rec is None:
                continue
            n += 1
            on_eval_seeds += seed in seeds
            unsealed += store.SEAL not in rec
            v = rec.get("versions", {})
            commits[(v.get("git_commit") or "unknown")[:7] + _dirty(v)] += 1
            libs[", ".join(f"{k} {v.get(k)}" for k in ("jax", "gymnax", "gymnasium"))] += 1
            kernels[kernel_of(rec)] += 1
            m = rec.get("machine")
            machines[
                f"{m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB" if m else "not recorded"
            ] += 1

    def counted(c: Counter) -> str:
        return "; ".join(f"{k} ({v} runs)" for k, v in c.most_common())

    out = [
        "## Provenance",
        "",
        f"- {n} finished runs (config x seed), from their records in `runs/*/seed_*/run.json`"
        + (
            f": {on_eval_seeds} on the evaluation seeds, {n - on_eval_seeds} on others (tuning)."
            if n > on_eval_seeds
            else "."
        ),
        f"- Code: commit {counted(commits)}."
        + (
            " (-dirty: the code differed from the commit; see CHANGELOG.md for records older "
            "than that rule.)"
            if any(c.endswith("-dirty") for c in commits)
            else ""
        ),
        f"- Libraries: {counted(libs)}.",
        f"- Machine: {counted(machines)}.",
        f"- Updates computed by: {counted(kernels)}.",
    ]
    if unsealed:
        out.append(
            f"- {unsealed} records predate sealed run records: their files are verified by "
            "hash, their own content is not (`bcrl.io.store.reseal(DIR)` seals them)."
        )
    if timings:
        total = sum(timings.values())
        out.append(
            f"- Training time of all seed batches, summed: {total:.0f} s ({total / 3600:.1f} h); "
            "with W workers side by side the elapsed time is about this over W."
        )
    return [*out, ""]


def _dirty(v: dict) -> str:
    return "-dirty" if str(v.get("git_commit", "")).endswith("-dirty") else ""


def write_store_report(root: Path, dest: Path | None = None) -> Path:
    """report.md of a store `bcrl reproduce` or `bcrl compare` wrote, from its manifest (the
    experiments it holds) and, for spec files, the copies it keeps of them."""
    manifest = root / runner.MANIFEST
    try:
        m = store.read_json(manifest)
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
