"""`bcrl verify DIR`: train a sample (or all) of a store's or a train folder's runs again from
their recorded configs, on this machine, and say of each whether it is bit-identical to the
record, or at which episode it first differs and what its record says was different then
(another kernel build, library version, code or machine). A seed's numbers do not depend on
the seeds it was batched with, so each run is retrained alone."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import store
from bcrl.io.provenance import NATIVE_BEFORE_BUILDS, kernel_of, machine, versions

# what a record names that can change the bits, in the order a difference is reported
_LIBRARIES = ("jax", "jaxlib", "flax", "optax", "gymnax", "gymnasium", "numpy")


@dataclass(frozen=True)
class Recorded:
    """One run as its record has it: its config (one seed), its metrics and evaluation rows,
    and the record (versions, machine, kernel build)."""

    label: str
    cfg: TrainConfig
    seed: int
    metrics: pd.DataFrame
    evaluations: pd.DataFrame | None
    record: dict


@dataclass
class Outcome:
    run: Recorded
    identical: bool
    first_episode: int | None = None  # the first episode whose row differs
    column: str | None = None
    stored: float | None = None
    now: float | None = None
    why: list[str] = field(default_factory=list)  # what the record says was different

    def line(self) -> str:
        r = self.run
        if self.identical:
            return f"{r.label} seed {r.seed}: bit-identical ({len(r.metrics)} episodes)"
        if self.stored is None or self.now is None:
            what = f"differs ({self.column})"
        else:
            what = (
                f"differs from episode {self.first_episode} ({self.column}: stored "
                f"{self.stored:.9g}, now {self.now:.9g})"
            )
        because = "; ".join(self.why) or "the record names no difference from this machine"
        return f"{r.label} seed {r.seed}: {what}; recorded: {because}"


def recorded_runs(directory: str | Path) -> list[Recorded]:
    """Every finished, verified run of a store, or every seed of a train folder."""
    folder = Path(directory)
    if (folder / store.RUNS).is_dir():
        return _store_runs(folder)
    if (folder / "config.json").is_file():
        return _train_folder_runs(folder)
    raise ConfigError(
        f"{directory} is neither a run store (no runs/) nor a train folder (no config.json)"
    )


def _store_runs(root: Path) -> list[Recorded]:
    out = []
    for cfg, seed, d in store.stored_runs(root):
        rec = store.run_status(root, cfg, seed)
        if rec is None:
            continue  # damaged: run_status says so and quarantines it
        evaluations = store.read_evaluations(root, cfg, seed)
        metrics = store.read_metrics(root, cfg, seed)
        label = d.parent.name
        out.append(Recorded(label, cfg.replace(seeds=(seed,)), seed, metrics, evaluations, rec))
    return out


def _train_folder_runs(folder: Path) -> list[Recorded]:
    rec = store.read_train_folder(folder)  # sealed, its files' hashes checked
    cfg = TrainConfig.from_dict(rec["config"])
    metrics = pd.read_parquet(folder / store.METRICS)
    ev_path = folder / store.EVAL
    evaluations = pd.read_parquet(ev_path) if ev_path.is_file() else None
    out = []
    for seed in cfg.seeds:
        m = metrics[metrics.seed == seed].reset_index(drop=True)
        ev = None
        if evaluations is not None:
            ev = evaluations[evaluations.seed == seed].reset_index(drop=True)
        out.append(Recorded(folder.name, cfg.replace(seeds=(seed,)), seed, m, ev, rec))
    return out


def sample(runs: list[Recorded], n: int | None, seed: int = 0) -> list[Recorded]:
    """`n` runs drawn without replacement by `seed` (all of them for None), in store order."""
    if n is None or n >= len(runs):
        return runs
    pick = np.random.default_rng(seed).choice(len(runs), size=n, replace=False)
    return [runs[i] for i in sorted(pick)]


def _first_difference(stored: pd.DataFrame, now: pd.DataFrame):
    """(episode, column, stored, now) of the first row that differs, or None. Compared bit for
    bit: NaN equals NaN, -0.0 differs from 0.0."""
    stored = stored.drop(columns="wall_time_s", errors="ignore").reset_index(drop=True)
    now = now.drop(columns="wall_time_s", errors="ignore").reset_index(drop=True)
    if list(stored.columns) != list(now.columns):
        return None, f"columns {list(stored.columns)} stored, {list(now.columns)} now", None, None
    n = min(len(stored), len(now))
    for row in range(n):
        for col in stored.columns:
            a, b = stored.at[row, col], now.at[row, col]
            if np.asarray(a).tobytes() != np.asarray(b, dtype=np.asarray(a).dtype).tobytes():
                episode = int(stored.at[row, "episode"]) if "episode" in stored else row
                return episode, col, float(a), float(b)
    if len(stored) != len(now):
        return n, f"episodes: {len(stored)} stored, {len(now)} now", None, None
    return None


def differences(rec: dict, here_build: dict | None, here: dict, here_versions: dict) -> list[str]:
    """What the record says differs from this machine and process: the kernel build, the
    libraries, the code's commit, the machine."""
    out = []
    build = rec.get("kernel_build")
    if kernel_of(rec) == NATIVE_BEFORE_BUILDS:
        out.append(f"{NATIVE_BEFORE_BUILDS} (here the {here_build and here_build['build']} build)")
    elif build is not None and here_build is None:
        out.append(
            f"the fused kernel's {build.get('build')} build (here the JAX path: the kernel did "
            "not build, or --kernel jax)"
        )
    elif build is not None and here_build is not None and build != here_build:
        changed = [k for k in build if build.get(k) != here_build.get(k)]
        out.append(
            "kernel build "
            + ", ".join(f"{k} {build.get(k)!r} (here {here_build.get(k)!r})" for k in changed)
        )
    stored_versions = rec.get("versions") or {}
    for name in _LIBRARIES:
        if name in stored_versions and stored_versions[name] != here_versions.get(name):
            out.append(f"{name} {stored_versions[name]} (here {here_versions.get(name)})")
    commit, now = stored_versions.get("git_commit"), here_versions.get("git_commit")
    if commit and now and commit.removesuffix("-dirty") != now.removesuffix("-dirty"):
        out.append(f"code at commit {commit} (here {now})")
    cpu = (rec.get("machine") or {}).get("cpu")
    if cpu and cpu != here.get("cpu"):
        out.append(f"machine {cpu} (here {here.get('cpu')})")
    return out


def check(run: Recorded, train: Callable | None = None) -> Outcome:
    """Train `run` again from its config and compare every metric (and evaluation) bit for
    bit with the record."""
    from bcrl.training import train as default_train

    result = (train or default_train)(run.cfg)
    diff = _first_difference(run.metrics, result.metrics)
    if diff is None and run.evaluations is not None and result.evaluations is not None:
        ev = _first_difference(run.evaluations, result.evaluations)
        if ev is not None:
            diff = (None, f"evaluations: {ev[1]}", None, None)
    if diff is None:
        return Outcome(run, True)
    here_build = result.kernel_build
    why = differences(run.record, here_build, machine(), versions())
    episode, column, stored, now = diff
    return Outcome(run, False, episode, column, stored, now, why)
