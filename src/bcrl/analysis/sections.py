"""Report sections with logic of their own: a panel's table, where the numbers come from
(Provenance, from the run records) and the claims C1-C11 at the paper's and at tuned rates
(`claims` defines them). `report.py` assembles them with the others."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from bcrl import stats
from bcrl.analysis import claims
from bcrl.analysis.compare import fmt_ci as _fmt
from bcrl.analysis.data import StoreData
from bcrl.experiments.spec import TUNED, Experiment
from bcrl.io import files, store
from bcrl.io.provenance import kernel_of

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
            unsealed += files.SEAL not in rec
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
