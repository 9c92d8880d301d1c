"""`bcrl compare` / `bcrl.compare`: the orders of one env and algorithm side by side, each at
the rate you give it or, with `tune=True`, at its own tuned rate.

A comparison is a generated one-panel spec (`spec_doc`), trained by the runner into a run
store and read back by the reports' own code: the same tuning protocol (`experiments/tuning`,
grid extension and the near-tie rule included), the same verdict rule (`analysis/compare`),
the same report (`bcrl report DIR` works on the folder). So a comparison resumes after a kill,
trains nothing twice, runs its seed batches on `workers` processes, and its verdicts are the
reports' verdicts. The spec is kept in the store (DIR/specs/compare.toml); a folder holds one
comparison.

This module plans one: `plan` (the options checked, the spec generated), `claim` (a folder
holds one comparison), `plan_line`. `bcrl.workflows.compare` trains it and
`analysis.comparison_report.read` reads the store back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import tomli_w

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import runner, spec, tuning
from bcrl.io import files, paths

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


def _per_order(name: str, value, orders: Sequence[str]):
    if isinstance(value, Mapping):
        if set(value) != set(orders):
            raise ConfigError(
                f"`{name}` names the orders {', '.join(value)}; give one rate for each of "
                f"{', '.join(orders)} (or one rate for all)"
            )
        return dict(value)
    return dict.fromkeys(orders, value)


def _check_orders(orders) -> tuple[str, ...]:
    out = tuple(o.strip() for o in orders if o.strip())
    if not out:
        raise ConfigError(
            f"`orders` names no order, got {','.join(orders)!r}; e.g. forward,backward"
        )
    if len(set(out)) != len(out):
        raise ConfigError(f"`orders` names an order twice: {','.join(out)}")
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


def claim(out: Path, text: str) -> None:
    """A folder holds one comparison: refuse one whose kept spec differs, or another store."""

    kept = out / runner.SPECS / f"{NAME}.toml"
    if kept.is_file() and kept.read_text() != text:
        raise ConfigError(
            f"{out} holds another comparison (its options differ; see {kept}); use another "
            "`out`, or the same options to go on with it"
        )
    manifest = out / runner.MANIFEST
    if manifest.is_file():
        try:
            names = files.read_json(manifest)["experiments"]
        except (OSError, ValueError, KeyError, TypeError):
            names = ["?"]
        if names != [NAME]:
            raise ConfigError(f"{out} is another run store ({manifest.name}); use another `out`")
    if (out / "sweep.json").is_file():
        raise ConfigError(f"{out} holds a sweep; use another `out`")
    paths.refuse_train_folder(out)


@dataclass(frozen=True)
class ComparisonRequest:
    """What a comparison is asked for (`bcrl.compare`'s arguments, less where it trains):
    `cfg` gives the env, algorithm, budget, options and evaluation seeds."""

    cfg: TrainConfig
    orders: Sequence[str] | None = None
    lr: float | Mapping[str, float] | None = None
    value_lr: float | Mapping[str, float] | None = None
    tune: bool = False
    tune_lrs: Sequence[float] | None = None
    tune_seeds: Sequence[int] = tuning.DEFAULT_SEEDS
    tune_extend: int = EXTEND
    reference: bool | None = None
    reference_lr: float | None = None


def plan(request: ComparisonRequest):
    """The comparison `compare` trains, checked: (the Experiment, its spec's TOML text)."""
    cfg, orders, lr, value_lr, tune = (
        request.cfg, request.orders, request.lr, request.value_lr, request.tune
    )  # fmt: skip
    tune_lrs, tune_seeds, tune_extend = request.tune_lrs, request.tune_seeds, request.tune_extend
    reference, reference_lr = request.reference, request.reference_lr
    orders = _check_orders(orders if orders is not None else TUNED_ORDERS if tune else PLAIN_ORDERS)
    tune_table = None
    if tune:
        if isinstance(lr, Mapping) or isinstance(value_lr, Mapping):
            raise ConfigError(
                "`tune` chooses each order's rate; drop the per-order `lr`/`value_lr`"
            )
        if value_lr is not None or cfg.value_lr is not None:
            raise ConfigError(
                "`tune` tunes one rate for the policy and the value network (value-lr = lr); "
                "drop `value_lr`"
            )
        if reference_lr is not None:
            raise ConfigError("`tune` tunes the reference's rate too; drop `reference_lr`")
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
            raise ConfigError("`tune_lrs` is the grid of `tune`; add `tune`, or give `lr`")
        if reference and reference_lr is None:
            raise ConfigError(
                "the one-step-per-episode reference needs its rate without `tune`: give "
                "`reference_lr` R (or `tune` to tune it)"
            )
        reference = reference_lr is not None if reference is None else reference
        lr = cfg.lr if lr is None else lr
        value_lr = cfg.value_lr if value_lr is None else value_lr
    doc = spec_doc(cfg, orders, lr, value_lr, tune_table, bool(reference), reference_lr)
    exp = spec.parse(doc, f"{NAME}.toml")  # every arm's config checked here
    text = tomli_w.dumps(doc)  # written once, kept in the store (a test reads it back equal)
    if exp.tune is not None:
        exp.tune.check_disjoint(cfg.seeds)
    return exp, text


def plan_line(out: Path, exp, seeds) -> str:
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
