"""The tuning section of a report: per panel, each arm's score at every rate tried (IQM over
the tuning seeds with a 95% bootstrap CI), the chosen rate, and a figure of score vs rate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bcrl import stats
from bcrl.experiments import tuning


def _arm_rows(panel, tunings: dict):
    """(label, ArmTuning) per arm of the panel, the reference last."""
    rows = [(r.label, tunings[r.config]) for r in panel.runs]
    rows += [("one step per episode", tunings[r.config]) for r in panel.reference]
    return rows


def _budget(t) -> str:
    return (
        "with the panel's budget"
        if t.episodes is None
        else f"for {t.episodes} episodes each (or the panel's budget where shorter)"
    )


def tuning_lines(exp, tunings: dict, png: Path | None, root: Path | None = None) -> list[str]:
    t = exp.tune
    budget = _budget(t)
    out = [
        f"### Tuning ({exp.name})",
        "",
        f"Every arm trained at each rate of {', '.join(f'{lr:g}' for lr in t.lrs)} on tuning "
        f"seeds {', '.join(map(str, t.seeds))} (never scored on), {budget}"
        + (
            f", on the {t.kernel} kernel (the evaluation runs on the arm's own; the two compute "
            "the same updates to float32 rounding). "
            if t.kernel is not None
            else ". "
        )
        + f"Score of a run: `{t.score}` "
        + (
            "(mean return over all episodes, the area under the learning curve)"
            if t.score == "mean_return"
            else ""
        )
        + "; of a rate: the IQM over the tuning seeds [95% bootstrap CI]; chosen: the best "
        "rate (ties: the smaller), a rate with a diverged tuning seed only if all diverged. A "
        f"best rate at an edge of the grid adds the next rate on the 1-3-10 ladder (at most "
        f"{t.extend} per arm); **edge** marks a choice still at an edge; *near-tie with R*: the "
        "runner-up R is not clearly apart (the 95% BCa interval of the two rates' IQM "
        "difference over the tuning seeds reaches 0, computed over every pair of the seeds' "
        "resamples, so no random seed decides it), so a verdict at the chosen rate may not "
        "hold at R"
        + (
            "; *at the full budget*: so by the stored full-budget runs on the tuning seeds (the "
            "ranking check's), the tuning budget's scores setting the two apart"
            if t.episodes is not None
            else ""
        )
        + f". {len(t.seeds)} tuning seeds"
        + (
            " (fewer than 5: the IQM is the mean, and near-ties are the rule)."
            if len(t.seeds) < 5
            else "."
        ),
        "",
    ]
    if png is not None:
        out += [f"![{exp.name} tuning]({png.name})", ""]
    frame = tuning_frame(exp, tunings)
    for panel in exp.panels:
        table = frame[frame.panel == panel.id]
        rates = sorted(set(table.lr))
        # returns within [-1, 1] (navix, DeepSea) need decimals to tell rates apart
        digits = _digits(table)
        out += [f"**{panel.title}**", ""]
        own = exp.tune_of(panel)
        if own != t:
            kernel = own.kernel or "arm's own"
            out += [
                f"This panel's own tune table: its tuning runs trained {_budget(own)}, on the "
                f"{kernel} kernel (same grid, seeds and score).",
                "",
            ]
        out += [
            "| arm | " + " | ".join(f"lr {r:g}" for r in rates) + " | chosen |",
            "|---|" + "---|" * (len(rates) + 1),
        ]
        for label, arm in table.groupby("arm", sort=False):
            cells = [_cell(arm[arm.lr == r], digits, "**") for r in rates]
            out.append(f"| {label} | " + " | ".join(cells) + f" | {_chosen(arm, '**')} |")
        out.append("")
    shorts = sorted({exp.tune_of(p).episodes for p in exp.panels} - {None})
    if root is not None:
        for short in shorts:
            out += ranking_check_lines(root, exp, short)
    return out


def tuning_frame(exp, tunings: dict):
    """One row per panel, arm and rate tried: the rate's score (IQM over the tuning seeds
    [95% CI]; NaN while its runs are missing), whether a tuning seed diverged, and the arm's
    choice (chosen rate, still at an edge of the grid, near-tie runner-up)."""
    import pandas as pd

    rows = []
    for panel in exp.panels:
        arms = _arm_rows(panel, tunings)
        for label, a in arms:
            edge = a.chosen in (a.rates[0], a.rates[-1]) and len(a.rates) > 1
            tie = tuning.near_tie(a)
            for r in sorted({r for _, b in arms for r in b.rates}):
                p, lo, hi = stats.iqm_ci(a.scores[r]) if r in a.scores else (np.nan,) * 3
                rows.append(
                    {
                        "panel": panel.id,
                        "arm": label,
                        "lr": r,
                        "tried": r in a.rates,
                        "score": p,
                        "score_lo": lo,
                        "score_hi": hi,
                        "diverged": bool(a.diverged.get(r, False)),
                        # every tuning seed's score within [-1, 1] (navix, DeepSea)
                        "within_unit": bool(np.all(np.abs(a.scores.get(r, 0.0)) <= 1)),
                        "chosen": r == a.chosen,
                        "chosen_lr": a.chosen,
                        "edge": bool(edge),
                        "near_tie_with": None if tie is None else tie[0],
                        "near_tie_full_budget": tie is not None and tie[1] == "full budget",
                    }
                )
    return pd.DataFrame(rows)


def _digits(table) -> int:
    return 3 if bool(table.within_unit.all()) else 0


def _cell(row, digits: int, bold: str) -> str:
    if row.empty or not row.tried.iloc[0] or np.isnan(row.score.iloc[0]):
        return "-"
    r = row.iloc[0]
    mark = " (diverged)" if r.diverged else ""
    cell = f"{r.score:.{digits}f} [{r.score_lo:.{digits}f}, {r.score_hi:.{digits}f}]{mark}"
    return f"{bold}{cell}{bold}" if r.chosen else cell


def _chosen(arm, bold: str) -> str:
    r = arm.iloc[0]
    if r.chosen_lr is None or (isinstance(r.chosen_lr, float) and np.isnan(r.chosen_lr)):
        return "tuning"
    tie = r.near_tie_with
    has_tie = tie is not None and not (isinstance(tie, float) and np.isnan(tie))
    return (
        f"{r.chosen_lr:g}"
        + (f" {bold}edge{bold}" if r.edge else "")
        + (f" near-tie with {tie:g}" if has_tie else "")
        + (" at the full budget" if has_tie and r.near_tie_full_budget else "")
    )


def tuning_text(exp, frame) -> list[str]:
    """The tuning table as plain text (what `bcrl compare --tune` prints)."""
    t = exp.tune
    out = [
        f"tuning: each arm at every rate on tuning seeds {', '.join(map(str, t.seeds))}; "
        f"score {t.score}, IQM over the tuning seeds [95% CI]; * chosen",
    ]
    for pid in dict.fromkeys(frame.panel):
        table = frame[frame.panel == pid]
        rates = sorted(set(table.lr))
        digits = _digits(table)
        cells = {
            label: [
                _cell(arm[arm.lr == r], digits, "")
                + ("*" if (arm[arm.lr == r].chosen).any() else "")
                for r in rates
            ]
            for label, arm in table.groupby("arm", sort=False)
        }
        w = max(len(f"lr {r:g}") for r in rates)
        w = max(w, *(len(c) for row in cells.values() for c in row)) + 2
        lw = max(len(k) for k in cells) + 2
        out.append(f"{'arm':<{lw}}" + "".join(f"{f'lr {r:g}':>{w}}" for r in rates) + "  chosen")
        for label, arm in table.groupby("arm", sort=False):
            out.append(
                f"{label:<{lw}}"
                + "".join(f"{c:>{w}}" for c in cells[label])
                + "  "
                + _chosen(arm, "")
            )
    return out


def _rate_free(cfg):
    return cfg.replace(lr=1.0, value_lr=None if cfg.value_lr is None else 1.0)


def ranking_check(root: Path, env: str, short: int, score: str) -> list[dict]:
    """Does a shorter tuning budget rank the rates as the full budget does? For every group of
    stored runs on `env` that differ only in their rate (at least 3 rates, the same seeds,
    longer than `short`), the rate scores (IQM over seeds of `score`) on the first `short`
    episodes and on all, and Kendall's tau between the two rankings. Rates that ran on
    different seed sets give one group per seed set that 3 or more of them share."""
    from bcrl.analysis.store_runs import configs_in

    groups: dict = {}
    for cfg, runs in configs_in(root).items():
        if cfg.env == env and cfg.episodes > short:
            groups.setdefault(_rate_free(cfg), []).append((cfg, runs))
    out = []
    for base, everyone in groups.items():
        # members share every field but the rate, so one episode count; rates may have run on
        # different seed sets (tuning seeds at the full budget beside evaluation seeds): each
        # seed set that 3 or more rates ran on is a group of its own
        finished = [
            frozenset(s for s, _, m in runs if len(m) == base.episodes) for _, runs in everyone
        ]
        candidates = sorted({f for f in finished if len(f) >= 3}, key=sorted)
        picked: dict[tuple, frozenset] = {}
        for cand in candidates:
            members = tuple(i for i, f in enumerate(finished) if cand <= f)
            if len(members) >= 3 and len(cand) > len(picked.get(members, ())):
                picked[members] = cand
        for idx, seeds in picked.items():
            out.append(_ranked(base, [everyone[i] for i in idx], seeds, short, score))
    return out


def _ranked(base, members, seeds, short: int, score: str) -> dict:
    """The ranking check of one group of rates on one seed set."""
    from scipy.stats import kendalltau

    from bcrl.experiments.tuning import SCORES

    rows = []
    for cfg, runs in sorted(members, key=lambda m: m[0].lr):
        ret = [m["return"].to_numpy() for s, _, m in runs if s in seeds]
        rows.append(
            (
                cfg.lr,
                stats.iqm(np.array([SCORES[score](r[:short]) for r in ret])),
                stats.iqm(np.array([SCORES[score](r) for r in ret])),
            )
        )
    lrs, at_short, at_full = map(np.array, zip(*rows, strict=True))
    tau = float(kendalltau(at_short, at_full).statistic)
    return {
        "config": base,
        "episodes": base.episodes,
        "seeds": len(seeds),
        "seed_set": tuple(sorted(seeds)),
        "lrs": lrs,
        "short": at_short,
        "full": at_full,
        "tau": tau,
        "same_best": lrs[at_short.argmax()] == lrs[at_full.argmax()],
    }


def _seed_text(seed_set, n: int) -> str:
    """'5 (100-104)': how many seeds and which, where they are a range."""
    if not seed_set:
        return str(n)
    s = list(seed_set)
    which = f"{s[0]}-{s[-1]}" if s == list(range(s[0], s[0] + len(s))) else ",".join(map(str, s))
    return f"{n} ({which})"


def ranking_check_lines(root: Path, exp, short: int) -> list[str]:
    from bcrl.analysis.store_runs import label, varying_fields

    checks = ranking_check(root, exp.env, short, exp.tune.score)
    out = [
        f"**Is {short} tuning episodes enough?** Every group of stored runs on {exp.env} that "
        f"differ only in their rate (3 or more rates, the same seeds, longer than {short} "
        f"episodes): the rates ranked by `{exp.tune.score}` on the first {short} episodes and "
        "on the full budget, with Kendall's tau between the two rankings.",
        "",
    ]
    if not checks:
        return out + [
            f"No such group in this store: **the {short}-episode tuning budget is unchecked**.",
            "",
        ]
    rate_fields = ("lr", "value_lr")  # what a group varies in, not what tells groups apart
    fields = [f for f in varying_fields([c["config"] for c in checks]) if f not in rate_fields]
    fields = fields or ["algo"]
    out += [
        f"| runs | seeds | rate scores at {short} episodes | at the full budget | best agrees "
        "| Kendall tau |",
        "|---|---|---|---|---|---|",
    ]
    for c in checks:
        cells = [
            ", ".join(f"{lr:g}: {v:.0f}" for lr, v in zip(c["lrs"], c[k], strict=True))
            for k in ("short", "full")
        ]
        out.append(
            f"| {label(c['config'], fields)}, {c['episodes']} episodes | "
            f"{_seed_text(c.get('seed_set'), c['seeds'])} | "
            f"{cells[0]} | {cells[1]} | {'yes' if c['same_best'] else '**no**'} | "
            f"{c['tau']:.2f} |"
        )
    # scipy's tau of two equal rankings can be 0.9999999999999999
    agree = sum(bool(c["same_best"]) and bool(np.isclose(c["tau"], 1.0)) for c in checks)
    best = sum(bool(c["same_best"]) for c in checks)
    out += [
        "",
        f"The ranking at {short} episodes is the full budget's on {agree} of {len(checks)} "
        f"groups; its best rate is the full budget's on {best} of {len(checks)}"
        + ("." if agree else f": **no group supports the {short}-episode tuning budget**."),
        "",
    ]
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
            est = np.array([stats.iqm_ci(a.scores[r]) for r in rates])
            line = ax.errorbar(
                rates,
                est[:, 0],
                # an interval of tied scores can round an ulp past its point
                yerr=np.maximum(0, [est[:, 0] - est[:, 1], est[:, 2] - est[:, 0]]),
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


def progress_line(exp, tunings: dict, evaluation: tuple[int, int] = (0, 0)) -> str:
    """Where a tuned spec stands; `evaluation`: (evaluation runs stored, needed) at the
    chosen rates."""
    need = sum(len(a.rates) * len(exp.tune.seeds) for a in tunings.values())
    missing = sum(len(s) for a in tunings.values() for _, s in a.missing)
    if not missing and evaluation[0]:
        return (
            f"Tuned ({need} tuning runs); the evaluation at the chosen rates is under way: "
            f"{evaluation[0]} of {evaluation[1]} evaluation runs stored (a panel's tables "
            "appear once each of its arms has one): run `bcrl reproduce` on this folder "
            "again to go on."
        )
    if not missing:
        return (
            f"Tuned ({need} tuning runs); the evaluation at the chosen rates is not run yet: "
            "run `bcrl reproduce` on this folder again to go on."
        )
    return (
        f"Tuning in progress: {need - missing} of {need} tuning runs finished so far (grid "
        "extensions may add more); run `bcrl reproduce` on this folder again to go on."
    )
