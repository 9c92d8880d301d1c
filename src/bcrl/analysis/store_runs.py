"""Any run store read as a table of configs: what `bcrl report` writes for a sweep and what
`bcrl plot DIR --group-by FIELD --where FIELD=VALUE` draws. Runs are verified as they are read
(`store.read_run`); configs come from the run records, so no spec is needed."""

from __future__ import annotations

import math
from pathlib import Path

import pandas as pd

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import store


def configs_in(root: Path) -> dict[TrainConfig, list[tuple[int, dict, pd.DataFrame]]]:
    """config -> [(seed, record, metrics)] of every finished, verified run in the store."""
    out: dict = {}
    for cfg, seed, _ in store.stored_runs(root):
        got = store.read_run(root, cfg, seed)
        if got is not None:
            out.setdefault(cfg, []).append((seed, *got))
    if not out:
        raise ConfigError(f"{root} holds no finished runs (no runs/*/seed_*/run.json)")
    return out


def varying_fields(configs) -> list[str]:
    """The config fields whose values differ between the configs (store-key fields only)."""
    dicts = [c.key_fields() for c in configs]
    names = sorted({k for d in dicts for k in d} - {"seeds"})
    return [n for n in names if len({repr(d.get(n)) for d in dicts}) > 1]


def label(cfg: TrainConfig, fields) -> str:
    return ", ".join(f"{f}={value_text(getattr(cfg, f))}" for f in fields) or "all runs"


def value_text(v):
    return (
        ",".join(map(str, v)) if isinstance(v, tuple) else (f"{v:g}" if isinstance(v, float) else v)
    )


def parse_where(items) -> dict[str, str]:
    out = {}
    for item in items or []:
        name, sep, value = item.partition("=")
        if not sep or name not in TrainConfig.__dataclass_fields__:
            raise ConfigError(
                f"`where` {item!r}: write FIELD=VALUE with a config field, e.g. order=backward"
            )
        out[name] = value
    return out


def _matches(value, text: str) -> bool:
    """A config value against --where's text: numbers as numbers (lr=1e-4 is lr=0.0001)."""
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            return math.isclose(float(value), float(text), rel_tol=1e-9, abs_tol=0.0)
        except ValueError:
            return False
    return (
        str(value_text(value)).lower() == text.lower()
        if isinstance(value, bool)
        else (str(value_text(value)) == text)
    )


def select(runs: dict, where: dict[str, str]) -> dict:
    kept = {
        c: r for c, r in runs.items() if all(_matches(getattr(c, k), v) for k, v in where.items())
    }
    if not kept:
        raise ConfigError(
            f"no run matches `where` {', '.join(f'{k}={v}' for k, v in where.items())}"
        )
    return kept


def grouped_metrics(runs: dict, group_by: str | None) -> dict[str, pd.DataFrame]:
    """label -> one metrics frame per group; a group pooling several configs numbers its seeds
    anew (config x seed), so no two runs share a seed id."""
    return _grouped(runs, group_by, lambda cfg, seed, m: m)


def grouped_evaluations(root: Path, runs: dict, group_by: str | None, mode: str):
    """As grouped_metrics, of the evaluation rows of one mode (runs without any are left out;
    none at all is an error)."""

    def rows(cfg, seed, _):
        ev = store.read_evaluations(root, cfg, seed)
        return None if ev is None else ev[ev["mode"] == mode].drop(columns="seed")

    out = _grouped(runs, group_by, rows)
    if not out:
        raise ConfigError(f"{root} holds no evaluation rows; train with `eval_every` N")
    return out


def _grouped(runs: dict, group_by: str | None, frame_of) -> dict[str, pd.DataFrame]:
    if group_by is not None and group_by not in TrainConfig.__dataclass_fields__:
        raise ConfigError(f"`group_by` {group_by!r} is not a config field")
    fields = [group_by] if group_by else varying_fields(runs)
    groups: dict[str, list[pd.DataFrame]] = {}
    for cfg, seeds in runs.items():
        for seed, _, m in seeds:
            f = frame_of(cfg, seed, m)
            if f is not None:
                groups.setdefault(label(cfg, fields), []).append(f)
    out = {}
    for name, frames in groups.items():
        out[name] = pd.concat([f.assign(seed=i) for i, f in enumerate(frames)], ignore_index=True)
    return out


def long_table(root: Path, table: str = "episodes") -> pd.DataFrame:
    """One row per (config, seed, episode): the config fields that vary across the store, then
    the run's metrics (`bcrl export`; what pandas, seaborn or R users load). table="eval":
    one row per (config, seed, evaluation point, mode) of the runs evaluated during training."""
    runs = configs_in(root)
    fields = varying_fields(runs)
    frames = []
    for cfg, seeds in runs.items():
        for seed, rec, m in seeds:
            f = m.copy() if table == "episodes" else store.read_evaluations(root, cfg, seed)
            if f is None:
                continue
            f["seed"] = seed
            for name in reversed(fields):
                v = getattr(cfg, name)
                f.insert(0, name, ",".join(map(str, v)) if isinstance(v, tuple) else v)
            f.insert(0, "config", store.config_key(cfg))
            f["status"] = rec.get("status")
            frames.append(f)
    if not frames:
        raise ConfigError(f"{root} holds no evaluation rows; train with `eval_every` N")
    # a run without a metric (no value net: value_loss all NaN) joins without its empty column
    # (pandas would soon let such a column set the dtype), the columns kept in their order
    order = list(dict.fromkeys(c for f in frames for c in f.columns))
    joined = pd.concat([f.dropna(axis=1, how="all") for f in frames], ignore_index=True)
    return joined.reindex(columns=order)


def train_folder_table(folder: Path, table: str = "episodes") -> pd.DataFrame:
    """long_table's columns for one `bcrl train --out` folder: its config key, then its
    metrics (or evaluation rows), one row per seed and episode, with each seed's status.
    The folder's config.json must parse as a config and its table hold seed and episode."""

    name = store.METRICS if table == "episodes" else store.EVAL
    summary = store.read_train_folder(folder)  # sealed, its files' hashes checked
    try:
        cfg = TrainConfig.from_dict(summary["config"])
        status = {int(k): v for k, v in summary.get("status", {}).items()}
    except (ValueError, KeyError, TypeError, AttributeError) as e:
        raise ConfigError(
            f"{folder / 'config.json'} is damaged ({type(e).__name__}); train it again"
        ) from None
    path = folder / name
    if not path.is_file():
        raise ConfigError(
            f"{folder} holds no {name}"
            + ("; train with `eval_every` N" if table == "eval" else "; train it again")
        )
    try:
        f = pd.read_parquet(path)
    except Exception as e:  # noqa: BLE001 - pyarrow raises several kinds on damage
        raise ConfigError(f"{path} is damaged ({type(e).__name__}); train it again") from None
    if missing := {"seed", "episode"} - set(f.columns):
        raise ConfigError(f"{path} lacks the column(s) {', '.join(sorted(missing))}")
    f.insert(0, "config", store.config_key(cfg))
    f["status"] = f["seed"].map(status)
    return f
