"""`bcrl report DIR`: figures in the paper's panel layout, a table per figure and the claims
table, from the run store alone.

Still one module (data access, curves, tables, claims, provenance); #10 splits it into data,
figures and report. The tuning section and sweep reports already live apart
(tuning_report.py, store_runs.py)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bcrl import store
from bcrl.analysis import claims, stats
from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments.spec import Experiment, Run
from bcrl.metrics import WINDOW, moving_average, solved_episode, window_for


@dataclass
class PanelRun:
    label: str
    config: TrainConfig
    metrics: list[pd.DataFrame]  # one per seed
    threshold: float | None
    window: int = WINDOW  # episodes averaged by the "solved" rule (1: a single episode)
    evaluations: list | None = None  # per seed, its eval rows; None: not evaluated in training

    @property
    def final_eval(self) -> np.ndarray:
        """Per seed, the deterministic policy's mean return at its last evaluation point."""
        out = []
        for ev in self.evaluations or []:
            det = ev[ev["mode"] == "deterministic"]
            out.append(det.loc[det["episode"].idxmax(), "mean"])
        return np.array(out, float)

    def _solved(self) -> list[int | None]:
        return [
            solved_episode(m["return"].to_numpy(), self.threshold, self.window)
            for m in self.metrics
        ]

    @property
    def solve(self) -> np.ndarray:
        """Episodes-to-solve per seed; an unsolved seed counts at the episode budget."""
        return np.array([self.config.episodes if e is None else e for e in self._solved()], float)

    @property
    def solved_mask(self) -> np.ndarray:
        return np.array([e is not None for e in self._solved()])

    @property
    def solved_fraction(self) -> float:
        return float(self.solved_mask.mean())

    @property
    def first(self) -> np.ndarray:
        return np.array([m["return"].to_numpy()[:WINDOW].mean() for m in self.metrics])

    @property
    def final(self) -> np.ndarray:
        return np.array([m["return"].to_numpy()[-WINDOW:].mean() for m in self.metrics])

    @property
    def mean_return(self) -> np.ndarray:
        """Mean return over all episodes trained (the area under the learning curve)."""
        return np.array([m["return"].to_numpy().mean() for m in self.metrics])

    @property
    def diverged(self) -> np.ndarray:
        return np.array([len(m) < self.config.episodes for m in self.metrics])


class StoreData:
    """The runs of some experiments, read from the store, looked up by figure, panel, label."""

    def __init__(self, root: Path, experiments: list[Experiment], seeds, solved_rule=None):
        """solved_rule(env id, stored threshold) -> (window, threshold) of "solved"; default:
        the 100-episode average reaching the env's threshold."""
        self.root, self.experiments = Path(root), {e.name: e for e in experiments}
        self.seeds = list(seeds)
        self.cache: dict = {}
        self.solved_rule = solved_rule or (lambda env, thr: (WINDOW, thr))

    def with_rule(self, solved_rule) -> StoreData:
        """The same runs (read once) under another definition of "solved"."""
        other = StoreData(self.root, list(self.experiments.values()), self.seeds, solved_rule)
        other.cache = self.cache
        return other

    def run(self, run: Run) -> PanelRun:
        if run.config not in self.cache:
            ms, evs, thr = [], [], None
            for s in self.seeds:
                got = store.read_run(self.root, run.config, s)
                if got is None:
                    continue
                thr = got[0]["env"]["solve_threshold"]
                ms.append(got[1])
                evs.append(store.read_evaluations(self.root, run.config, s))
            if not ms:
                raise KeyError(f"no finished runs of {store.config_key(run.config)}")
            evaluated = all(e is not None and len(e) for e in evs)
            self.cache[run.config] = (ms, thr, evs if evaluated else None)
        ms, thr, evs = self.cache[run.config]
        window, thr = self.solved_rule(run.config.env, thr)
        return PanelRun(run.label, run.config, ms, thr, window, evs)

    def _panel(self, figure: str, panel: str):
        for p in self.experiments[figure].panels:
            if p.id == panel:
                return p
        raise KeyError(f"{figure} panel {panel} is not finished")

    def panel_runs(self, figure: str, panel: str) -> dict[str, PanelRun]:
        p = self._panel(figure, panel)
        return {r.label: self.run(r) for r in p.runs}

    def reference(self, figure: str, panel: str) -> PanelRun | None:
        """The one-step-per-episode reference at its best rate (highest final IQM)."""
        from scipy.stats import trim_mean

        p = self._panel(figure, panel)
        best = None
        for r in p.reference:
            try:
                pr = self.run(r)
            except KeyError:
                continue
            score = trim_mean(pr.final, 0.25)
            if best is None or score > best[0]:
                best = (score, pr)
        return best[1] if best else None

    def __call__(self, figure: str, panel: str, label: str) -> PanelRun:
        return self.panel_runs(figure, panel)[label]


# ---- curves -----------------------------------------------------------------------------------


def _iqm_band(curves: np.ndarray, reps: int = 300, k: int = 0):
    """IQM across seeds (rows) at each column, with a 95% bootstrap band over seeds."""
    from scipy.stats import trim_mean

    rng = np.random.default_rng(k)
    idx = rng.integers(0, curves.shape[0], (reps, curves.shape[0]))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        point = trim_mean(curves, 0.25, axis=0)
        boot = np.stack([trim_mean(curves[i], 0.25, axis=0) for i in idx])
        lo, hi = np.nanquantile(boot, [0.025, 0.975], axis=0)
    return point, lo, hi


def episode_curves(run: PanelRun, n_points: int = 300):
    """(x, seeds x points) 100-episode moving averages on a grid of episodes. A seed that
    stopped early (diverged) holds its last value."""
    n = run.config.episodes
    w = window_for(n)
    x = np.unique(np.linspace(w, n, min(n_points, n - w + 1)).astype(int))
    rows = []
    for m in run.metrics:
        ma = moving_average(m["return"].to_numpy(), w)
        ma = np.concatenate([ma, np.full(max(0, n - len(ma)), ma[-1] if len(ma) else np.nan)])
        rows.append(ma[x - 1])
    return x, np.array(rows)


def step_curves(run: PanelRun, n_points: int = 300):
    """The same moving averages against environment steps (sample efficiency); each seed is
    interpolated onto a common grid up to the smallest total of steps among the seeds."""
    w = window_for(run.config.episodes)
    totals = [m["env_steps"].to_numpy()[-1] for m in run.metrics]
    first = max(m["env_steps"].to_numpy()[min(w, len(m)) - 1] for m in run.metrics)
    x = np.linspace(first, max(min(totals), first), n_points)
    rows = []
    for m in run.metrics:
        ma = moving_average(m["return"].to_numpy(), w)
        ok = ~np.isnan(ma)
        rows.append(
            np.interp(x, m["env_steps"].to_numpy()[ok], ma[ok])
            if ok.any()
            else np.full_like(x, np.nan)
        )
    return x, np.array(rows)


def plot_experiment(data: StoreData, exp: Experiment, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(exp.panels)
    fig, axes = plt.subplots(2, n, figsize=(max(5 * n, 8), 7.5), squeeze=False)
    for j, panel in enumerate(exp.panels):
        runs = dict(data.panel_runs(exp.name, panel.id))
        ref = data.reference(exp.name, panel.id)
        for row, curves in enumerate((episode_curves, step_curves)):
            ax = axes[row, j]
            for label, run in runs.items():
                x, c = curves(run)
                point, lo, hi = _iqm_band(c)
                tag = " (diverged)" if run.diverged.any() else ""
                ax.plot(x, point, label=f"{label}{tag}")
                ax.fill_between(x, lo, hi, alpha=0.2)
            if ref is not None:
                x, c = curves(ref)
                ax.plot(x, _iqm_band(c)[0], "k:", label=f"reference: {ref.label}")
            thr = next(iter(runs.values())).threshold
            if thr is not None:
                ax.axhline(thr, color="gray", ls="--", lw=1)
            ax.set_xlabel("episode" if row == 0 else "environment steps")
            ax.set_ylabel("100-episode average return (IQM, 95% CI)")
            if row == 0:
                ax.set_title(panel.title, fontsize=10)
            ax.legend(fontsize=7, loc="best")
    fig.suptitle(f"{exp.title} ({len(data.seeds)} seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


# ---- tables and the report ---------------------------------------------------------------------


def _fmt(p, lo, hi, digits=0):
    return f"{p:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def panel_table(data: StoreData, exp: Experiment, panel) -> list[str]:
    runs = dict(data.panel_runs(exp.name, panel.id))
    ref = data.reference(exp.name, panel.id)
    rows = list(runs.items()) + ([(f"reference: {ref.label}", ref)] if ref else [])
    # runs evaluated during training are also scored on their evaluation returns (training
    # returns mix how well an order explores with how well it learns)
    evaluated = all(r.evaluations is not None for _, r in rows)
    lines = [
        f"**{panel.title}** (episode budget {_budgets(panel)})",
        "",
        "| config | seeds | episodes-to-solve, IQM [95% CI] | solved | final 100-ep avg, "
        "IQM [95% CI] | diverged |"
        + (" final evaluation, deterministic, IQM [95% CI] |" if evaluated else ""),
        "|---|---|---|---|---|---|" + ("---|" if evaluated else ""),
    ]
    for label, r in rows:
        final = stats.iqm_ci(r.final)
        digits = 3 if max(map(abs, final)) < 1 else 1
        ev = f" {_fmt(*stats.iqm_ci(r.final_eval), digits)} |" if evaluated else ""
        lines.append(
            f"| {label} | {len(r.metrics)} | {_fmt(*stats.iqm_ci(r.solve))} | "
            f"{r.solved_fraction:.0%} | {_fmt(*final, digits)} | "
            f"{int(r.diverged.sum())} |{ev}"
        )
    if "backward" in runs and "forward" in runs:
        p = stats.probability_of_improvement(-runs["backward"].solve, -runs["forward"].solve)
        lines += ["", f"P(backward solves sooner than forward) = {_fmt(*p, 2)}"]
    return lines + [""]


COMPARISON_RULE = (
    "each run labelled '<name> backward' against every other run '<name> <other>' of its "
    "panel, on the mean return over all episodes (the area under the learning curve, which "
    "also ranks runs that never reach the threshold): **backward better** when the 95% "
    "bootstrap CI of IQM(backward) - IQM(other) lies above 0, **backward worse** when below 0, "
    "else **no clear difference**. P(backward > other) is rliable's probability of "
    "improvement on the same scores."
)


def backward_verdict(d) -> str:
    """The comparison rule on (difference, lo, hi) of backward minus the other order."""
    return (
        "backward better" if d[1] > 0 else "backward worse" if d[2] < 0 else "no clear difference"
    )


def comparison_rows(data: StoreData, exp: Experiment, panel) -> list[str]:
    """One table row per (backward, other) pair of the panel, by the rule above."""
    runs = dict(data.panel_runs(exp.name, panel.id))
    rows = []
    for label, bwd in runs.items():
        if not (label == "backward" or label.endswith(" backward")):
            continue
        prefix = label[: -len("backward")]
        for other_label, other in runs.items():
            if other_label == label or not other_label.startswith(prefix):
                continue
            d = stats.difference_ci(bwd.mean_return, other.mean_return)
            solve = stats.difference_ci(bwd.solve, other.solve)
            poi = stats.probability_of_improvement(bwd.mean_return, other.mean_return)
            verdict = backward_verdict(d)
            digits = 3 if max(map(abs, d)) < 1 else 1  # DeepSea's returns lie in [0, 1]
            rows.append(
                f"| {exp.name} {panel.title} | {label} vs {other_label[len(prefix) :]} | "
                f"{_fmt(*d, digits)} | "
                f"{_fmt(*poi, 2)} | {_fmt(*solve)} | **{verdict}** |"
            )
    return rows


def write_report(
    root: Path, experiments: list[Experiment], seeds, timings: dict | None = None
) -> Path:
    from bcrl.analysis import mechanism_report, tuning_report
    from bcrl.experiments import tuning
    from bcrl.experiments.spec import BEYOND, FIGURES, TUNED

    root = Path(root)
    tunings = {e.name: tuning.tune_experiment(root, e) for e in experiments if not e.resolved}
    resolved = {n: tuning.resolve(e, tunings[n]) for n, e in _by_name(experiments, tunings)}
    pending = [e for e in experiments if e.name in resolved and resolved[e.name] is None]
    originals = {e.name: e for e in experiments}  # a tuned spec's arms, before resolution
    order = [resolved.get(e.name) or e for e in experiments]
    experiments = [e for e in order if e.resolved]
    data = StoreData(root, experiments, seeds)
    everything = experiments + pending
    paper = any(e.name in FIGURES + TUNED for e in everything)
    if paper:
        title = "# Reproduction of Ko (2023), Backward Curriculum Reinforcement Learning"
    elif all(e.name in BEYOND for e in everything):
        title = (
            "# Beyond the paper: backward ordering for A2C, PPO and DQN, order schedules, "
            "sparse rewards"
        )
    else:  # a store of other specs (the mechanism's, a user's) is titled by them
        title = "# " + "; ".join(e.title for e in everything)
    out = [
        title,
        "",
        f"Store: `{root}`; seeds {seeds[0]}-{seeds[-1]} ({len(seeds)}). Curves: IQM across "
        "seeds of the 100-episode moving average with a 95% bootstrap band; dotted: the "
        "same algorithm with one optimizer step per episode at its best learning rate. "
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
            f"**Incomplete store**: {len(short)} configs have fewer than {len(seeds)} finished "
            "seeds (each table row gives its count; claims on them rest on fewer seeds). "
            "Run `bcrl reproduce` again on this folder to finish them.",
            "",
        ]
    out += provenance_lines(root, experiments, seeds, timings)
    present, compared = [], []
    for exp in pending:
        out += [f"## {exp.title}", "", tuning_report.progress_line(exp, tunings[exp.name]), ""]
    for name, r in resolved.items():
        if r is not None and len(r.panels) < len(originals[name].panels):
            out += [
                f"**{name}**: panels {', '.join(p.id for p in r.panels)} are tuned and "
                "evaluated; " + tuning_report.progress_line(originals[name], tunings[name]),
                "",
            ]
    for exp in experiments:
        try:
            png = root / f"{exp.name}.png"
            plot_experiment(data, exp, png)
        except KeyError as e:
            out += [f"## {exp.title}", "", f"Not run yet: {e}", ""]
            continue
        present.append(exp.name)
        out += [f"## {exp.title}", "", f"![{exp.name}]({png.name})", ""]
        if timings and exp.name in timings:
            out += [
                f"Training time of its seed batches, summed: {timings[exp.name]:.0f} s "
                f"({timings[exp.name] / 3600:.1f} h; batches ran side by side, so the elapsed "
                "time is about this over the number of workers).",
                "",
            ]
        for panel in exp.panels:
            out += panel_table(data, exp, panel)
            compared += comparison_rows(data, exp, panel)
        out += mechanism_report.diagnostics_lines(data, exp, root)
        if exp.name in tunings:
            png = root / f"{exp.name}-tuning.png"
            tuning_report.plot_tuning(originals[exp.name], tunings[exp.name], png)
            out += tuning_report.tuning_lines(originals[exp.name], tunings[exp.name], png, root)
    if compared:
        out += [
            "## Backward against the other orders",
            "",
            f"Rule: {COMPARISON_RULE}",
            "",
            "| panel | comparison | mean-return difference, IQM [95% CI] | "
            "P(backward > other) | episodes-to-solve difference | verdict |",
            "|---|---|---|---|---|---|",
            *compared,
            "",
        ]
    for exp in experiments:
        if exp.switches_from and exp.name in present:
            out += mechanism_report.what_helps_lines(data, exp)
    if not paper:
        path = root / "report.md"
        store.write_text(path, "\n".join(out) + "\n")
        return path
    out += claims_lines(data, experiments, present, seeds)
    path = root / "report.md"
    store.write_text(path, "\n".join(out) + "\n")
    return path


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
            right = (
                _claim_cells(c, claims.Retargeted(view, tuned), view, seeds)
                if fig in tuned
                else ("not tuned yet", "-")
            )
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


def _by_name(experiments, tunings):
    return [(e.name, e) for e in experiments if e.name in tunings]


def _budgets(panel) -> str:
    """'3000', or each run's own budget where they differ (Figure 5(b))."""
    budgets = {r.label: r.config.episodes for r in panel.runs}
    if len(set(budgets.values())) == 1:
        return str(next(iter(budgets.values())))
    return ", ".join(f"{label} {b}" for label, b in budgets.items())


def provenance_lines(root: Path, experiments, seeds, timings: dict | None) -> list[str]:
    """Where the numbers come from, read from the run records: code commits, library
    versions, machines, and the summed training time."""
    from collections import Counter

    commits: Counter[str] = Counter()
    libs: Counter[str] = Counter()
    machines: Counter[str] = Counter()
    n = 0
    configs = {store.config_key(c): c for exp in experiments for c in exp.configs()}
    for cfg in configs.values():  # figures share runs: each once
        for seed in seeds:
            rec = store.run_status(root, cfg, seed)
            if rec is None:
                continue
            n += 1
            v = rec.get("versions", {})
            commits[(v.get("git_commit") or "unknown")[:7] + _dirty(v)] += 1
            libs[", ".join(f"{k} {v.get(k)}" for k in ("jax", "gymnax", "gymnasium"))] += 1
            m = rec.get("machine")
            machines[
                f"{m['cpu']}, {m['cores']} cores, {m['memory_gib']} GiB" if m else "not recorded"
            ] += 1

    def counted(c: Counter) -> str:
        return "; ".join(f"{k} ({v} runs)" for k, v in c.most_common())

    out = [
        "## Provenance",
        "",
        f"- {n} finished runs (config x seed), from their records in `runs/*/seed_*/run.json`.",
        f"- Code: commit {counted(commits)}. (-dirty: the code differed from the commit; see "
        "CHANGELOG.md for records older than that rule.)",
        f"- Libraries: {counted(libs)}.",
        f"- Machine: {counted(machines)}.",
    ]
    if timings:
        total = sum(timings.values())
        out.append(
            f"- Training time of all seed batches, summed: {total:.0f} s ({total / 3600:.1f} h); "
            "with W workers side by side the elapsed time is about this over W."
        )
    return [*out, ""]


def _dirty(v: dict) -> str:
    return "-dirty" if str(v.get("git_commit", "")).endswith("-dirty") else ""


def seeds_in_store(root: Path, experiments: list[Experiment]) -> list[int]:
    """The evaluation seeds with a finished run (tuning seeds are not evaluation seeds)."""
    from bcrl.experiments.tuning import stored_configs

    found = set()
    for exp in experiments:
        for cfg in stored_configs(root, exp):
            d = Path(root) / store.RUNS / store.config_key(cfg)
            found |= {
                int(p.name.split("_")[1]) for p in d.glob("seed_*") if (p / "run.json").is_file()
            }
    found -= {s for e in experiments if e.tune for s in e.tune.seeds}
    if not found:
        raise ConfigError(f"no finished runs in {root}; run `bcrl reproduce ... --out {root}`")
    return sorted(found)
