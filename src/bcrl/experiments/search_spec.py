"""A search spec (`bcrl search`'s `[base]` and `[search]` tables, see `experiments.search`)
parsed and checked into a `Search` record: the fields searched (ranges or choices), the
sampler, the trials, the tuning seeds, the score and the pruner."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from bcrl import envs
from bcrl.config import TrainConfig, check_fields, parse_seeds
from bcrl.errors import ConfigError
from bcrl.experiments.spec import read_toml
from bcrl.experiments.tuning import DEFAULT_SEEDS, SCORES

SAMPLERS = ("grid", "random", "tpe")
PRUNERS = ("none", "median")
_FIELDS = {f for f in TrainConfig.__dataclass_fields__ if f != "seeds"}
_NOT_RESULTS = {"episodes_per_call", "seed_batch"}


@dataclass(frozen=True)
class Range:
    low: float
    high: float
    log: bool = False
    integer: bool = False


@dataclass(frozen=True)
class Search:
    name: str
    base: dict
    fields: dict  # field -> Range | tuple of choices
    sampler: str
    trials: int
    seeds: tuple[int, ...]
    score: str
    pruner: str
    seed: int

    def config(self, params: dict, seeds=None) -> TrainConfig:
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}
        label = ", ".join(f"{k}={v}" for k, v in params.items())
        return TrainConfig.from_mapping(
            {**self.base, **values, "seeds": list(seeds or self.seeds)},
            where=f"search {self.name} ({label})",
        )

    def check_disjoint(self, eval_seeds) -> None:
        both = sorted(set(self.seeds) & set(eval_seeds))
        if both:
            raise ConfigError(
                f"evaluation seeds {both} are also the search's tuning seeds "
                f"{list(self.seeds)}; a trial must not be scored on the seeds it was chosen on"
            )


def _range(where: str, name: str, d: dict) -> Range:
    check_fields(f"{where} {name}", d, {"low", "high", "log", "int"})
    low, high = d.get("low"), d.get("high")
    integer = d.get("int", False)
    log = d.get("log", False)
    kind = int if integer else int | float
    for v in (low, high):
        if isinstance(v, bool) or not isinstance(v, kind) or not math.isfinite(v):  # type: ignore[arg-type]
            what = "integers" if integer else "numbers"
            raise ConfigError(
                f"{where} {name}: low and high must be finite {what}, got {low!r} and {high!r}"
            )
    if not low < high:  # type: ignore[operator]
        raise ConfigError(f"{where} {name}: low must be below high, got {low!r} and {high!r}")
    if log and not low > 0:  # type: ignore[operator]
        raise ConfigError(f"{where} {name}: a log range needs low > 0, got {low!r}")
    if not isinstance(log, bool) or not isinstance(integer, bool):
        raise ConfigError(f"{where} {name}: log and int are true or false")
    return Range(float(low), float(high), log, integer)  # type: ignore[arg-type]


def parse(doc: dict, source: str) -> Search:
    check_fields(source, doc, {"name", "base", "search"})
    base, spec = doc.get("base", {}), doc.get("search")
    if not isinstance(base, dict):
        raise ConfigError(f"{source}: base must be a table ([base] with fields)")
    if not isinstance(spec, dict):
        raise ConfigError(f"{source}: no [search] table; give one with [search.fields]")
    check_fields(f"{source} [base]", base, _FIELDS)
    where = f"{source} [search]"
    check_fields(where, spec, {"sampler", "trials", "seeds", "score", "pruner", "seed", "fields"})
    fields = _fields(where, spec.get("fields"), base)
    sampler = spec.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise ConfigError(f"{where}: unknown sampler {sampler!r}; allowed: {', '.join(SAMPLERS)}")
    if sampler == "grid" and any(isinstance(v, Range) for v in fields.values()):
        raise ConfigError(f"{where}: the grid sampler needs choices (lists), not ranges")
    grid_size = math.prod(len(v) for v in fields.values()) if sampler == "grid" else None
    trials = spec.get("trials", grid_size)
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 10_000:
        raise ConfigError(f"{where}: trials must be an integer in [1, 10000], got {trials!r}")
    if grid_size is not None and trials > grid_size:
        raise ConfigError(f"{where}: trials {trials} exceeds the grid's {grid_size} points")
    try:
        seeds = parse_seeds(spec.get("seeds", list(DEFAULT_SEEDS)))
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None
    score = spec.get("score", "mean_return")
    if score not in SCORES:
        raise ConfigError(f"{where}: unknown score {score!r}; allowed: {', '.join(SCORES)}")
    pruner = spec.get("pruner", "median")
    if pruner not in PRUNERS:
        raise ConfigError(f"{where}: unknown pruner {pruner!r}; allowed: {', '.join(PRUNERS)}")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise ConfigError(f"{where}: seed must be an integer in [0, 2^31), got {seed!r}")
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
    out = Search(name, dict(base), fields, sampler, trials, tuple(seeds), score, pruner, seed)

    probe = {k: v[0] if isinstance(v, tuple) else v.low for k, v in fields.items()}
    probe = {
        k: (int(v) if isinstance(fields[k], Range) and fields[k].integer else v)
        for k, v in probe.items()
    }
    envs.resolve(out.config(probe).env)  # a bad base or field fails before any work
    for k, v in fields.items():  # every choice must make a valid config
        if isinstance(v, tuple):
            for choice in v:
                out.config({**probe, k: choice})
        else:
            out.config({**probe, k: int(v.high) if v.integer else v.high})
    return out


def _fields(where: str, raw, base: dict) -> dict:
    """[search.fields]: field -> Range, or a tuple of choices (lists as tuples)."""
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"{where}: [search.fields] must name at least one config field")
    check_fields(f"{where}.fields", raw, _FIELDS)
    fields: dict = {}
    for name, v in raw.items():
        if name in _NOT_RESULTS:
            raise ConfigError(f"{where}.fields: {name} does not change results; set it in [base]")
        if name in base:
            raise ConfigError(f"{where}.fields: {name} is also in [base]; give it in one place")
        if isinstance(v, list):
            if not v or len({repr(x) for x in v}) != len(v):
                raise ConfigError(f"{where}.fields: {name} must list distinct choices, got {v!r}")
            fields[name] = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        elif isinstance(v, dict):
            fields[name] = _range(f"{where}.fields", name, v)
        else:
            raise ConfigError(
                f"{where}.fields: {name} must be a list of choices or a range "
                f"{{ low = ..., high = ... }}, got {v!r}"
            )
    return fields


def load(path: str | Path) -> Search:
    path = Path(path)
    doc = read_toml(path, "search")
    return parse(doc, path.name)
