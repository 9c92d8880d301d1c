"""Experiment specs: one TOML file per figure, listing its panels and the configs each compares.

A panel may name a `reference`: the same algorithm with one optimizer step per episode
(granularity `episode`, where order cannot matter), trained at each rate of REFERENCE_LRS; the
report shows it at its best rate. A panel may set its own `env`; `[presets.NAME]` tables hold
field sets that runs pick with `preset = "NAME"` (an algorithm and its hyperparameters).

A `[tune]` table makes every run and the reference an *arm* tuned over its learning rates on
seeds disjoint from the evaluation seeds (`bcrl.experiments.tuning`); `tunes = "fig2"` names
the paper figure such a spec re-runs at tuned rates, so the claims get a column for it.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, replace
from importlib import resources
from pathlib import Path
from typing import Any

from bcrl.config import TrainConfig, check_fields
from bcrl.errors import ConfigError
from bcrl.experiments.tuning import Tune, with_lr

FIGURES = ("fig2", "fig3", "fig4", "fig5")
# The paper's comparisons with every arm at its own tuned rate.
TUNED = ("fig2-tuned", "fig3-tuned", "fig5-tuned")
# The per-step mechanism, one switch per panel.
MECHANISM = ("mechanism", "mechanism-tuned", "mechanism-lunarlander")
# Experiments beyond the paper; `bcrl reproduce beyond` runs them all.
BEYOND = (
    "beyond-algorithms",
    "beyond-sparse",
    "beyond-schedules",
    "beyond-sac",
    "beyond-navix",
    "beyond-num-envs",
)
SECTIONS = ("paper", "beyond", "mechanism")  # the reports a packaged spec belongs to
GROUPS = {"all": FIGURES, "beyond": BEYOND, "tuned": TUNED}
REFERENCE_LRS = (1e-3, 3e-3, 1e-2)
DEFAULT_SEEDS = 10
QUICK: dict[str, Any] = {
    "seeds": 2,
    "episodes": 12,
    "reference_lrs": (1e-3,),
    "tune_lrs": 2,
    "tune_seeds": 2,
}

_RUN_FIELDS = {"label"} | {f for f in TrainConfig.__dataclass_fields__ if f != "seeds"}
_REF_FIELDS = _RUN_FIELDS - {"label", "granularity", "order", "lr", "value_lr"}


@dataclass(frozen=True)
class Run:
    label: str
    config: TrainConfig  # seeds are chosen at run time


@dataclass(frozen=True)
class Panel:
    id: str
    title: str
    runs: tuple[Run, ...]
    reference: tuple[Run, ...]  # one per learning rate; empty when the panel has none
    # the reference is one arm (tuned, or at the one rate the spec gives), so backward is
    # compared with it; at REFERENCE_LRS it is only drawn
    compared_reference: bool = False
    # the panel's own tuning protocol where its `tune` table sets the tuning runs' budget or
    # kernel (grid, seeds and score are the spec's); None: the spec's [tune]
    tune: Tune | None = None


@dataclass(frozen=True)
class Experiment:
    name: str
    title: str
    env: str
    panels: tuple[Panel, ...]
    tune: Tune | None = None
    tunes: str | None = None  # the paper figure a tuned spec re-runs
    resolved: bool = True  # False: a tuned spec before its rates are chosen
    # the panel the other panels each switch one mechanism off from (the mechanism report)
    switches_from: str | None = None
    # which report it belongs to: "paper" (the reproduction), "beyond", or None (a report
    # titled by its specs)
    section: str | None = None

    def tune_of(self, panel: Panel) -> Tune | None:
        """The tuning protocol of a panel's arms: its own `tune` table over the spec's."""
        return panel.tune or self.tune

    def arm_tunes(self) -> dict[TrainConfig, Tune]:
        """Each arm of a tuned spec once, with its panel's tuning protocol."""
        out: dict[TrainConfig, Tune] = {}
        for p in self.panels:
            t = self.tune_of(p)
            assert t is not None, "arm_tunes needs a [tune] table"
            for r in p.runs + p.reference:
                out.setdefault(r.config, t)
        return out

    def arms(self) -> list[TrainConfig]:
        """Each distinct run config once (a tuned spec: at its grid's first rate)."""
        seen: dict[TrainConfig, None] = {}
        for p in self.panels:
            for r in p.runs + p.reference:
                seen.setdefault(r.config, None)
        return list(seen)

    def configs(self) -> list[TrainConfig]:
        if not self.resolved:
            raise ValueError(f"{self.name}: rates not chosen yet (tuning.resolve first)")
        seen: dict[TrainConfig, None] = {}
        for p in self.panels:
            for r in p.runs + p.reference:
                seen.setdefault(r.config, None)
        return list(seen)


def _config(where: str, fields: dict) -> TrainConfig:
    return TrainConfig.from_mapping(fields, where=where)


def parse(doc: dict, source: str, quick: bool = False) -> Experiment:
    check_fields(
        source,
        doc,
        {
            "name",
            "title",
            "env",
            "defaults",
            "presets",
            "panels",
            "tune",
            "tunes",
            "switches_from",
            "section",
        },  # fmt: skip
    )
    tune = None
    if "tune" in doc:
        if not isinstance(doc["tune"], dict):
            raise ConfigError(f"{source}: [tune] must be a table, got {doc['tune']!r}")
        tune = Tune.parse(source, doc["tune"])
        if quick:
            tune = replace(
                tune, lrs=tune.lrs[: QUICK["tune_lrs"]], seeds=tune.seeds[: QUICK["tune_seeds"]]
            )
    for key in ("name", "env", "panels"):
        if key not in doc:
            raise ConfigError(f"{source}: missing field {key!r}")
    defaults = dict(doc.get("defaults", {}))
    check_fields(f"{source} [defaults]", defaults, _RUN_FIELDS - {"label"})
    presets = dict(doc.get("presets", {}))
    for name, fields in presets.items():
        check_fields(f"{source} [presets.{name}]", fields, _RUN_FIELDS - {"label"})
    panels = []
    for i, p in enumerate(doc["panels"]):
        where = f"{source} panel {p.get('id', i)}"
        check_fields(where, p, {"id", "title", "env", "episodes", "runs", "reference", "tune"})
        if not p.get("runs"):
            raise ConfigError(f"{where}: no runs")
        panel_tune = _panel_tune(where, p.get("tune"), tune, doc.get("tune"), quick)
        episodes = p.get("episodes", 1000)
        base = {"env": p.get("env", doc["env"]), **defaults}
        runs: list[Run] = []
        for r in p["runs"]:
            check_fields(where, r, _RUN_FIELDS | {"preset"})
            if r.get("preset", "") not in presets and "preset" in r:
                raise ConfigError(
                    f"{where}: unknown preset {r['preset']!r}; defined: {', '.join(presets)}"
                )
            own = {k: v for k, v in r.items() if k not in ("label", "preset")}
            fields = {"episodes": episodes, **base, **presets.get(r.get("preset"), {}), **own}
            if quick:
                fields["episodes"] = min(fields["episodes"], QUICK["episodes"])
            runs.append(Run(r.get("label", f"run {len(runs)}"), _config(where, fields)))
        reference = []
        if "reference" in p:
            ref = dict(p["reference"])
            check_fields(f"{where} reference", ref, _REF_FIELDS | ({"lr"} if not tune else set()))
            lrs = QUICK["reference_lrs"] if quick else REFERENCE_LRS
            if "lr" in ref:  # the one rate the spec gives it
                lrs = (ref.pop("lr"),)
            for lr in tune.lrs[:1] if tune else lrs:  # a tuned reference is one arm
                fields = {
                    "episodes": episodes,
                    **base,
                    **ref,
                    "granularity": "episode",
                    "order": "forward",
                    "lr": lr,
                    "value_lr": lr,
                }
                if quick:
                    fields["episodes"] = min(fields["episodes"], QUICK["episodes"])
                reference.append(Run(f"one step per episode, lr {lr:g}", _config(where, fields)))
        if tune:  # each arm starts at the grid's first rate; tuning.resolve picks its own
            runs = [Run(r.label, with_lr(r.config, tune.lrs[0])) for r in runs]
        one_arm = bool(reference) and (tune is not None or "lr" in p["reference"])
        panels.append(
            Panel(
                str(p.get("id", i)),
                p.get("title", ""),
                tuple(runs),
                tuple(reference),
                one_arm,
                panel_tune,
            )
        )
    _check_arm_tunes(source, panels, tune)
    tunes, switches_from, section = _roles(doc, source, tune, panels)
    return Experiment(
        doc["name"],
        doc.get("title", doc["name"]),
        doc["env"],
        tuple(panels),
        tune=tune,
        tunes=tunes,
        resolved=tune is None,
        switches_from=switches_from,
        section=section,
    )


# what a panel's `tune` table may set: the cost of its tuning runs, never the grid, seeds or
# score every arm of the spec is tuned on
PANEL_TUNE_FIELDS = {"episodes", "kernel"}


def _panel_tune(where: str, own, tune: Tune | None, spec_table, quick: bool) -> Tune | None:
    """A panel's tuning protocol: the spec's [tune] with the panel's budget or kernel."""
    if own is None:
        return None
    if tune is None:
        raise ConfigError(f"{where}: a panel's tune table needs the spec's [tune] table")
    if not isinstance(own, dict):
        raise ConfigError(f"{where}: tune must be a table, got {own!r}")
    check_fields(f"{where} tune", own, PANEL_TUNE_FIELDS)
    t = Tune.parse(where, {**spec_table, **own})
    return replace(t, lrs=tune.lrs, seeds=tune.seeds) if quick else t


def _check_arm_tunes(source: str, panels, tune: Tune | None) -> None:
    """An arm in two panels is one set of runs: its panels must tune it alike."""
    seen: dict[TrainConfig, tuple[str, Tune | None]] = {}
    for p in panels:
        t = p.tune or tune
        for r in p.runs + p.reference:
            first = seen.setdefault(r.config, (p.id, t))
            if first[1] != t:
                raise ConfigError(
                    f"{source}: panels {first[0]} and {p.id} share the arm {r.label!r} but "
                    "tune it differently (their tune tables); give them the same one"
                )


def _roles(doc: dict, source: str, tune, panels) -> tuple:
    """The spec's tunes, switches_from and section fields, checked."""
    tunes = doc.get("tunes")
    if tunes is not None and (tune is None or tunes not in FIGURES):
        raise ConfigError(
            f"{source}: tunes = {tunes!r} needs a [tune] table and one of {', '.join(FIGURES)}"
        )
    switches_from = doc.get("switches_from")
    if switches_from is not None and switches_from not in {p.id for p in panels}:
        raise ConfigError(
            f"{source}: switches_from = {switches_from!r} is not a panel id; panels: "
            f"{', '.join(p.id for p in panels)}"
        )
    section = doc.get("section")
    if section not in (None, *SECTIONS):
        raise ConfigError(
            f"{source}: section = {section!r}; allowed: {', '.join(SECTIONS)} (or none)"
        )
    return tunes, switches_from, section


def read_spec_text(path: Path) -> str:
    """A spec file's text; TOML is UTF-8, and anything else is one line, not a traceback."""
    if path.is_dir():
        raise ConfigError(f"spec {str(path)!r} is a folder; give a TOML file")
    if path.exists() and not path.is_file():
        raise ConfigError(f"spec {str(path)!r} is not a regular file (a device or a pipe)")
    if path.is_file() and path.stat().st_size > MAX_SPEC_BYTES:
        raise ConfigError(f"spec {str(path)!r} is larger than {MAX_SPEC_BYTES:,} bytes")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ConfigError(
            f"{path.name} is not UTF-8 text (byte {e.start}); TOML files are UTF-8"
        ) from None
    except OSError as e:
        raise ConfigError(f"{path.name} cannot be read ({e.strerror})") from None


MAX_SPEC_BYTES = 1 << 20


def parse_toml(text: str, source: str) -> dict:
    """TOML text as a document; bad TOML, or nesting deeper than Python's recursion limit,
    is one line."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: not valid TOML ({e})") from None
    except RecursionError:
        raise ConfigError(f"{source}: nested too deep to read") from None


def read_toml(path: str | Path, kind: str) -> dict:
    """A sweep or search spec file's TOML document; a missing file or bad TOML is one line."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{kind} spec {str(path)!r} does not exist")
    return parse_toml(read_spec_text(path), path.name)


def load(name_or_path: str, quick: bool = False) -> Experiment:
    """A packaged figure ('fig2') or a spec file path."""
    if name_or_path in FIGURES + BEYOND + TUNED + MECHANISM:
        text = resources.files("bcrl.experiments").joinpath(f"specs/{name_or_path}.toml")
        source, raw = f"{name_or_path}.toml", text.read_text()
    else:
        path = Path(name_or_path)
        if not path.exists():
            raise ConfigError(
                f"unknown experiment {name_or_path!r}; allowed: "
                f"{', '.join(FIGURES + BEYOND + TUNED + MECHANISM)}, all, beyond, tuned, "
                "or a spec file"
            )
        source, raw = path.name, read_spec_text(path)
    return parse(parse_toml(raw, source), source, quick)


def packaged(name: str) -> bool:
    """A spec shipped with bcrl (or a group of them), as opposed to a spec file."""
    return name in FIGURES + BEYOND + TUNED + MECHANISM or name in GROUPS


def select(which: str, quick: bool = False) -> list[Experiment]:
    names = GROUPS.get(which, (which,))
    return [load(n, quick) for n in names]
