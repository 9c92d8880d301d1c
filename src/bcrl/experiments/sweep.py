"""Sweeps: a grid over any config field, plus seeds, declared in a TOML file.

    name = "lr-vs-order"
    seeds = 5                      # or a list, e.g. [0, 3, 7]
    [base]                         # fields every run shares
    env = "gymnax:CartPole-v1"
    episodes = 300
    [grid]                         # every combination of these values is one config
    lr = [1e-4, 3e-4]
    order = ["forward", "backward"]

A sweep is an Experiment with one panel, so it runs through the same resumable runner and
store as the paper's figures.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path

from bcrl import envs
from bcrl.config import MAX_SWEEP_CONFIGS, TrainConfig, check_fields
from bcrl.errors import ConfigError
from bcrl.experiments.spec import Experiment, Panel, Run, read_toml
from bcrl.io import files, store

_FIELDS = {f for f in TrainConfig.__dataclass_fields__ if f != "seeds"}
_TOP = {"name", "seeds", "base", "grid"}
# Fields that change how a run is computed, not its numbers (TrainConfig.result_fields).
_NOT_RESULTS = {"episodes_per_call", "seed_batch"}
MANIFEST = "sweep.json"


def parse(
    doc: dict, source: str, max_configs: int = MAX_SWEEP_CONFIGS
) -> tuple[Experiment, tuple[int, ...]]:
    check_fields(source, doc, _TOP)
    for section in ("base", "grid"):
        if not isinstance(doc.get(section, {}), dict):
            raise ConfigError(
                f"{source}: {section} must be a table ([{section}] with fields), "
                f"got {doc[section]!r}"
            )
    base, grid = dict(doc.get("base", {})), dict(doc.get("grid", {}))
    for section, d in (("base", base), ("grid", grid)):
        check_fields(f"{source} [{section}]", d, _FIELDS)
    if not grid:
        raise ConfigError(f"{source}: [grid] is empty; give at least one field a list of values")
    for k, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{source} [grid]: {k} must be a non-empty list, got {values!r}")
        if k in _NOT_RESULTS:
            raise ConfigError(
                f"{source} [grid]: {k} does not change results (every value would train the "
                "same runs); set it in [base]"
            )
    n = math.prod(len(v) for v in grid.values())
    if n > max_configs:
        raise ConfigError(
            f"{source}: the grid has {n:,} configs, more than `max_configs` {max_configs:,}"
        )
    seeds = doc.get("seeds", 1)
    count_notice = None
    if isinstance(seeds, int) and not isinstance(seeds, bool) and 1 <= seeds <= 100_000:
        count_notice = "seeds" in doc and (
            f"bcrl: notice: {source}: seeds = {seeds} is a count (seeds 0-{seeds - 1}); "
            "a list names them, e.g. seeds = [0, 3, 7]"
        )
        seeds = tuple(range(seeds))
    elif (
        isinstance(seeds, list)
        and seeds
        and all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**31 for s in seeds)
        and len(set(seeds)) == len(seeds)
    ):
        seeds = tuple(seeds)
    else:
        raise ConfigError(
            f"{source}: seeds must be a positive count or a list of distinct seeds in "
            f"[0, 2^31), got {seeds!r}"
        )
    runs = []
    for combo in itertools.product(*grid.values()):
        point = dict(zip(grid, combo, strict=True))
        label = ", ".join(f"{k}={v}" for k, v in point.items())
        cfg = TrainConfig.from_mapping({**base, **point}, where=f"{source} ({label})")
        envs.resolve(cfg.env)  # an unknown env id fails before anything runs
        runs.append(Run(label, cfg))
    if isinstance(doc.get("seeds"), int) and count_notice:  # only once the spec is valid
        print(count_notice, file=sys.stderr)
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
    exp = Experiment(name, name, runs[0].config.env, (Panel("grid", name, tuple(runs), ()),))
    return exp, seeds


def load(
    path: str | Path, max_configs: int = MAX_SWEEP_CONFIGS
) -> tuple[Experiment, tuple[int, ...]]:
    path = Path(path)
    doc = read_toml(path, "sweep")
    return parse(doc, path.name, max_configs)


def claim_folder(root: Path, exp: Experiment, write: bool = True) -> None:
    """Mark DIR as this sweep's store; refuse a folder that holds a different experiment
    (write=False: only check)."""
    keys = sorted(store.config_key(c) for c in exp.configs())
    files.claim_folder(
        root,
        MANIFEST,
        "experiment",
        {"name": exp.name, "configs": keys},
        lambda old: old.get("name") == exp.name and old.get("configs") == keys,
        write,
    )
