"""`bcrl compare` / `bcrl.compare`: the orders of one env and algorithm side by side, each at
the rate you give it or, with `tune=True`, at its own tuned rate.

A comparison is a generated one-panel spec (`spec_doc`), trained by the runner into a run
store and read back by the reports' own code: the same tuning protocol (`experiments/tuning`,
grid extension and the near-tie rule included), the same verdict rule (`analysis/compare`),
the same report (`bcrl report DIR` works on the folder). So a comparison resumes after a kill,
trains nothing twice, runs its seed batches on `workers` processes, and its verdicts are the
reports' verdicts. The spec is kept in the store (DIR/specs/compare.toml); a folder holds one
comparison.

One module (~450 lines) for one job, a comparison: `plan` (the options checked, the spec
generated), `compare` (the store claimed and trained) and `read` (the store read back as the
tables and the printed lines) share the spec's names (NAME, REFERENCE) and its one panel;
what it computes lives elsewhere (tuning, the verdict rule, the report, `summary`).
"""

from __future__ import annotations

import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import SimpleNamespace

import pandas as pd
import tomli_w

from bcrl import stats
from bcrl.analysis import compare as rule
from bcrl.analysis import comparisons, effect_by_rate, summary, tuning_report
from bcrl.analysis.data import StoreData
from bcrl.analysis.report import write_store_report
from bcrl.config import ExecOptions, TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import runner, spec, tuning
from bcrl.io import paths, store
from bcrl.training import preflight, with_own_env

NAME = "compare"  # the spec's name: the report draws NAME.png and NAME-tuning.png
REFERENCE = "one step per episode"  # the standard update: one summed optimizer step
TUNED_ORDERS = ("forward", "backward", "random")
PLAIN_ORDERS = ("forward", "backward")
EXTEND = 3  # grid steps an arm may add at an edge (the [tune] table's rule)
# algorithms whose one-step-per-episode form is the standard algorithm the paper starts from
WITH_REFERENCE = ("reinforce", "reinforce-baseline")
# fields the generated spec sets per arm, or that cannot change a result
_PER_ARM = ("env", "order", "lr", "value_lr", "seeds", "episodes", "seed_batch")


def default_grid(lr: float) -> tuple[float, float, float]:
    """The 1-3-10 grid around a rate: 1e-4 -> (3e-5, 1e-4, 3e-4)."""
    return tuning.ladder_step(lr, up=False), lr, tuning.ladder_step(lr, up=True)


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


def _per_order(name: str, value, orders: Sequence[str]):
    if isinstance(value, Mapping):
        if set(value) != set(orders):
            flag = "--" + name.replace("_", "-")
            raise ConfigError(
                f"{flag} names the orders {', '.join(value)}; give one rate for each of "
                f"{', '.join(orders)} (or one rate for all)"
            )
        return dict(value)
    return dict.fromkeys(orders, value)


def _check_orders(orders) -> tuple[str, ...]:
    out = tuple(o.strip() for o in orders if o.strip())
    if not out:
        raise ConfigError(
            f"--orders names no order, got {','.join(orders)!r}; e.g. forward,backward"
        )
    if len(set(out)) != len(out):
        raise ConfigError(f"--orders names an order twice: {','.join(out)}")
    return out


def spec_doc(
    cfg: TrainConfig,
    orders: Sequence[str],
    lr,
    value_lr,
    tune: dict | None,
    reference: bool,
    reference_lr: float | None,
) -> dict:
    """The comparison as a spec (the TOML table `spec.parse` reads)."""
    defaults = TrainConfig()
    base = {
        k: v
        for k, v in cfg.to_dict().items()
        if k not in _PER_ARM and v != getattr(defaults, k) and v != list(getattr(defaults, k, ()))
    }
    lrs, value_lrs = _per_order("lr", lr, orders), _per_order("value_lr", value_lr, orders)
    runs = []
    for o in orders:
        run = {"label": o, "order": o}
        if tune is None:
            run["lr"] = lrs[o]
            if value_lrs[o] is not None:
                run["value_lr"] = value_lrs[o]
        runs.append(run)
    if tune is not None:
        how = "each order at its own tuned rate"
    elif len(set(lrs.values())) == 1:
        how = f"lr {next(iter(lrs.values())):g}"
    else:
        how = "lr " + ", ".join(f"{o} {v:g}" for o, v in lrs.items())
    if reference and tune is None:
        how += f", one step per episode at lr {reference_lr:g}"
    short_env = cfg.env.removeprefix("gymnax:")
    title = f"{short_env} {cfg.algo}, {how}, {cfg.episodes:,} episodes"
    panel: dict = {"id": "a", "title": title, "episodes": cfg.episodes, "runs": runs}
    if reference:
        panel["reference"] = {"algo": cfg.algo}
        if tune is None:
            panel["reference"]["lr"] = reference_lr
    doc: dict = {"name": NAME, "title": title, "env": cfg.env, "defaults": base}
    if tune is not None:
        doc["tune"] = tune
    doc["panels"] = [panel]
    return doc


def _claim(out: Path, text: str) -> None:
    """A folder holds one comparison: refuse one whose kept spec differs, or another store."""

    kept = out / runner.SPECS / f"{NAME}.toml"
    if kept.is_file() and kept.read_text() != text:
        raise ConfigError(
            f"{out} holds another comparison (its options differ; see {kept}); use another "
            "--out, or the same options to go on with it"
        )
    manifest = out / runner.MANIFEST
    if manifest.is_file():
        try:
            names = store.read_json(manifest)["experiments"]
        except (OSError, ValueError, KeyError, TypeError):
            names = ["?"]
        if names != [NAME]:
            raise ConfigError(f"{out} is another run store ({manifest.name}); use another --out")
    if (out / "sweep.json").is_file():
        raise ConfigError(f"{out} holds a sweep; use another --out")
    paths.refuse_train_folder(out)


def compare(
    cfg: TrainConfig,
    out: str | Path,
    orders: Sequence[str] | None = None,
    *,
    lr: float | Mapping[str, float] | None = None,
    value_lr: float | Mapping[str, float] | None = None,
    tune: bool = False,
    tune_lrs: Sequence[float] | None = None,
    tune_seeds: Sequence[int] = tuning.DEFAULT_SEEDS,
    tune_extend: int = EXTEND,
    reference: bool | None = None,
    reference_lr: float | None = None,
    workers: int = 1,
    make_progress: Callable | None = None,
    log: Callable[[str], None] | None = None,
    env=None,
) -> CompareResult:
    """Train `orders` of `cfg` (its env, algorithm, budget and options; its order and rates
    are replaced per arm) on `cfg.seeds` into the store `out`, and read the comparison back.

    Without `tune`: each order at `lr` (one rate, or a mapping order -> rate; default
    cfg.lr). With `tune`: every arm, the one-step-per-episode reference included, is tuned on
    its own over `tune_lrs` (default: the 1-3-10 grid around cfg.lr, extended at an edge up
    to `tune_extend` times) on `tune_seeds` (disjoint from cfg.seeds), then evaluated at its
    chosen rate. `reference`: add the one-step-per-episode arm (default: with `tune`, for
    REINFORCE with or without baseline; without `tune` it needs `reference_lr`). `env`: your
    own env, as `bcrl.train` takes it (a Gymnasium Env instance, a factory, a gymnax
    Environment), registered under cfg.env (or a name derived from it). Bad input raises
    ConfigError before any file is written."""

    if env is not None:
        if workers != 1:
            raise ConfigError(
                "your own env object lives in this process, and workers > 1 train in others: "
                "use workers=1, or register it in a module the workers import"
            )
        cfg = with_own_env(cfg, env)

    exp, text = plan(
        cfg,
        orders,
        lr=lr,
        value_lr=value_lr,
        tune=tune,
        tune_lrs=tune_lrs,
        tune_seeds=tune_seeds,
        tune_extend=tune_extend,
        reference=reference,
        reference_lr=reference_lr,
    )
    out = Path(out)
    seeds = list(cfg.seeds)
    options = ExecOptions(workers=workers, seed_batch=cfg.seed_batch).check()
    paths.check_out_dir(out)
    if out.is_dir():
        _claim(out, text)
    preflight(exp.arms(), seeds)  # no store is left by an arm that cannot train
    say = log or runner.log_as("bcrl compare")
    with store.StoreLock(out):
        _claim(out, text)
        runner.write_manifest(out, [NAME], seeds, quick=False)
        store.write_text(out / runner.SPECS / f"{NAME}.toml", text)
        say(_plan_line(out, exp, seeds))
        summary = runner.reproduce(
            [exp],
            out,
            seeds,
            log=say,
            make_progress=make_progress,
            options=options,
            lock=False,
        )
    write_store_report(out)
    return read(out, exp, seeds, summary)


def plan(
    cfg: TrainConfig,
    orders: Sequence[str] | None = None,
    *,
    lr: float | Mapping[str, float] | None = None,
    value_lr: float | Mapping[str, float] | None = None,
    tune: bool = False,
    tune_lrs: Sequence[float] | None = None,
    tune_seeds: Sequence[int] = tuning.DEFAULT_SEEDS,
    tune_extend: int = EXTEND,
    reference: bool | None = None,
    reference_lr: float | None = None,
):
    """The comparison `compare` trains, checked: (the Experiment, its spec's TOML text)."""
    orders = _check_orders(orders if orders is not None else TUNED_ORDERS if tune else PLAIN_ORDERS)
    tune_table = None
    if tune:
        if isinstance(lr, Mapping) or isinstance(value_lr, Mapping):
            raise ConfigError(
                "--tune chooses each order's rate; drop the per-order --lr/--value-lr"
            )
        if value_lr is not None or cfg.value_lr is not None:
            raise ConfigError(
                "--tune tunes one rate for the policy and the value network (value-lr = lr); "
                "drop --value-lr"
            )
        if reference_lr is not None:
            raise ConfigError("--tune tunes the reference's rate too; drop --reference-lr")
        grid = list(tune_lrs) if tune_lrs else list(default_grid(lr if lr is not None else cfg.lr))
        tune_table = {
            "lrs": grid,
            "seeds": list(tune_seeds),
            "score": "mean_return",
            "extend": tune_extend,
        }
        if reference is None:
            reference = cfg.algo in WITH_REFERENCE
    else:
        if tune_lrs:
            raise ConfigError("--tune-lrs is the grid of --tune; add --tune, or give --lr")
        if reference and reference_lr is None:
            raise ConfigError(
                "the one-step-per-episode reference needs its rate without --tune: give "
                "--reference-lr R (or --tune to tune it)"
            )
        reference = reference_lr is not None if reference is None else reference
        lr = cfg.lr if lr is None else lr
        value_lr = cfg.value_lr if value_lr is None else value_lr
    doc = spec_doc(cfg, orders, lr, value_lr, tune_table, bool(reference), reference_lr)
    text = tomli_w.dumps(doc)
    exp = spec.parse(tomllib.loads(text), f"{NAME}.toml")  # every arm's config checked here
    if exp.tune is not None:
        exp.tune.check_disjoint(cfg.seeds)
    return exp, text


def _plan_line(out: Path, exp, seeds) -> str:
    """How many runs the comparison will train (before any does)."""
    panel = exp.panels[0]
    arms = list(dict.fromkeys(r.config for r in panel.runs + panel.reference))
    if exp.tune is None:
        todo = sum(len(runner.missing_seeds(out, c, seeds)) for c in arms)
        return f"bcrl compare: {todo} runs to train ({len(arms)} arms x {len(seeds)} seeds)"
    t = exp.tune
    tuning_runs = sum(
        len(runner.missing_seeds(out, t.run_config(a, lr), t.seeds)) for a in arms for lr in t.lrs
    )
    most = len(arms) * t.extend * len(t.seeds)
    return (
        f"bcrl compare: {tuning_runs} tuning runs ({len(arms)} arms x {len(t.lrs)} rates x "
        f"{len(t.seeds)} tuning seeds, less those stored), up to {most} more where a best "
        f"rate sits at an edge of the grid, then up to {len(arms) * len(seeds)} evaluation "
        f"runs ({len(seeds)} seeds per arm; more for a near-tie); each batch's time and an "
        "estimate of the time left follow"
    )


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
            out, report, out / f"{NAME}.png", empty, empty, tuning_frame, lines,
            summary["runs"], summary["failures"],
        )  # fmt: skip
    data = StoreData(out, [resolved], seeds)
    panel = resolved.panels[0]
    try:
        runs = data.panel_runs(NAME, panel.id)
    except KeyError as e:
        lines.append(f"an arm has no finished run ({e.args[0]}); see the failed.json beside it")
        return CompareResult(
            out, report, out / f"{NAME}.png", empty, empty, tuning_frame, lines,
            summary["runs"], summary["failures"],
        )  # fmt: skip
    ref = data.reference(NAME, panel.id)
    arms = dict(runs) | ({REFERENCE: ref} if ref is not None else {})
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
        out / f"{NAME}.png",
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
        rec = store.read_json(path)
        batches[tuple(rec.get("batch_seeds", [rec["seed"]]))] = rec.get("batch_wall_time_s", 0.0)
    return sum(batches.values())
