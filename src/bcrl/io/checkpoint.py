"""Checkpoints of a training batch every N episodes: parameters, optimizer state, the metrics
so far, the episode counter and (Gymnasium) the RNG states of envs and action samplers.

JAX keys are derived from (seed, episode), so nothing else is needed for a resumed run to give
the same metrics as an uninterrupted one. Files carry the episode in their name and meta.json is
written last, so a kill mid-save leaves the previous checkpoint valid.
"""

from __future__ import annotations

import json
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import files, store
from bcrl.metrics import Block


@dataclass
class BatchProgress:
    """Where a seed batch stands: what a checkpoint saves and `Checkpointer.load` restores."""

    episodes_done: int
    state: Any  # the batch's TrainState (leaves with a leading seed axis)
    blocks: list[Block] = field(default_factory=list)  # the metrics so far, in episode order
    wall_s: float = 0.0  # training seconds so far
    extra: dict = field(default_factory=dict)  # Gymnasium: the envs' and samplers' RNG states
    finished: bool = False  # the batch reached its budget
    evals: list = field(default_factory=list)  # evaluation rows so far


def differing_fields(a: dict, b: dict) -> list[str]:
    return sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))


class Checkpointer:
    """Saves and restores one config's seed batches. A checkpoint records the config it
    belongs to (its store-key fields) and the SHA-256 of its files; `load` refuses one of
    another config (strict: a ConfigError naming the fields; else a warning) and discards a
    damaged one with a warning, so the batch restarts from scratch."""

    def __init__(self, directory: str | Path, every: int, strict: bool = False, keep: bool = False):
        """keep: the finished batches' checkpoints stay after training (a train folder's, so
        that `--resume --episodes N` with a larger N trains on from them)."""
        self.directory, self.every, self.strict = Path(directory), int(every), strict
        self.keep = keep
        self.identity: dict | None = None
        self.budget: int | None = None

    def bind(self, cfg) -> None:
        """The config whose batches this checkpointer saves and may restore."""
        ident = cfg.key_fields()
        ident.pop("seeds")
        self.identity, self.budget = ident, cfg.episodes

    def _dir(self, seeds) -> Path:
        return self.directory / ("seeds_" + "-".join(map(str, seeds)))

    def due(self, episodes_done: int) -> bool:
        return episodes_done % self.every == 0

    def save(self, seeds, progress: BatchProgress, columns) -> None:
        """`columns` names the metric arrays, so a later version with more metrics can still
        resume; a finished batch's checkpoint is kept until the whole train() call is. The
        evaluation rows are dicts of plain numbers and strings."""
        episodes_done, state = progress.episodes_done, progress.state
        d = self._dir(seeds)
        cols = Block.concat(progress.blocks)
        wall = cols.wall
        data = serialization.to_bytes(jax.tree.map(np.asarray, state))
        state_path, rows_path = (
            d / f"state_{episodes_done}.msgpack",
            d / f"rows_{episodes_done}.npz",
        )
        files._atomic(state_path, lambda t: Path(t).write_bytes(data))

        def write_rows(tmp):
            with open(tmp, "wb") as f:
                arrays: dict[str, Any] = {f"col_{c}": cols[c] for c in columns}
                np.savez(f, wall=wall, **arrays)

        files._atomic(rows_path, write_rows)
        files.write_json(
            d / "meta.json",
            files.sealed(
                {
                    "episodes_done": episodes_done,
                    "wall_s": progress.wall_s,
                    "columns": list(columns),
                    "extra": progress.extra or {},
                    "finished": progress.finished,
                    "evals": progress.evals or [],
                    "config": self.identity,
                    "sha256": {p.name: files.sha256(p) for p in (state_path, rows_path)},
                }
            ),
        )
        for old in d.glob("*_*.*"):
            if old.stem.rsplit("_", 1)[-1] != str(episodes_done):
                old.unlink(missing_ok=True)
        files.remove_stale_temp_files(d)  # a writer killed mid-save left its temp file

    def load(self, seeds, template_state, columns) -> BatchProgress | None:
        """The saved progress, or None when there is no usable checkpoint. Metrics the
        checkpoint lacks come back as NaN."""
        d = self._dir(seeds)
        if (d / "meta.json").exists() and not (d / "meta.json").is_file():
            return self._discard(seeds, "meta.json is not a file")
        if not (d / "meta.json").is_file():
            return None
        try:
            meta = files.read_json(d / "meta.json")
            n = int(meta["episodes_done"])
        except (OSError, ValueError, KeyError, TypeError) as e:
            return self._discard(seeds, f"meta.json unreadable ({type(e).__name__})")
        theirs = meta.get("config")
        # another budget is the same run, trained longer (continuing needs nothing else)
        if (
            isinstance(theirs, dict)
            and self.identity is not None
            and _but_budget(theirs) != _but_budget(self.identity)
        ):
            fields = differing_fields(_but_budget(theirs), _but_budget(self.identity))
            msg = (
                f"the checkpoint in {d} is of another config (differs in "
                + ", ".join(
                    f"{f}: {theirs.get(f)!r} there, {self.identity.get(f)!r} now" for f in fields
                )
                + ")"
            )
            if self.strict:
                raise ConfigError(msg + "; rerun with the same options, or without `resume`")
            return self._discard(seeds, msg)
        if self.budget is not None and not 0 < n <= self.budget:
            msg = f"the checkpoint in {d} claims {n} episodes; the budget is {self.budget}"
            if self.strict:
                raise ConfigError(msg)
            return self._discard(seeds, msg)
        if (problem := _meta_problem(meta, n, self.budget)) is not None:
            return self._discard(seeds, problem)
        try:
            state_path, rows_path = d / f"state_{n}.msgpack", d / f"rows_{n}.npz"
            for p in (state_path, rows_path):
                want = meta.get("sha256", {}).get(p.name)
                if want is not None and files.sha256(p) != want:
                    return self._discard(seeds, f"{p.name} does not match its SHA-256")
            raw = state_path.read_bytes()
            state = serialization.from_bytes(jax.tree.map(np.asarray, template_state), raw)
            with np.load(rows_path) as z:
                saved = {name: z[key] for name, key in _column_keys(meta).items()}
                wall = z["wall"]
            shape = saved["return"].shape
            if wall.shape != (n,) or shape[1] != n:
                return self._discard(seeds, f"rows_{n}.npz holds {wall.shape[0]} episodes, not {n}")
        except Exception as e:  # noqa: BLE001 - any damage: start over rather than fail forever
            return self._discard(seeds, f"unreadable ({type(e).__name__}: {e})")
        cols = Block(
            columns, [saved.get(c, np.full(shape, np.nan, np.float32)) for c in columns], 0, wall
        )
        state = jax.tree.map(jax.numpy.asarray, state)
        # finished at its own budget; with a larger one now, it trains on from there
        finished = bool(meta.get("finished", False)) and (self.budget is None or n >= self.budget)
        evals = meta.get("evals", [])
        if not isinstance(evals, list) or not all(
            isinstance(r, dict) and isinstance(r.get("episode"), int) and r["episode"] <= n
            for r in evals
        ):
            return self._discard(seeds, "its evaluation rows are damaged")
        return BatchProgress(n, state, [cols], meta["wall_s"], meta["extra"], finished, evals)

    def _discard(self, seeds, why: str):
        print(
            f"bcrl: warning: checkpoint {self._dir(seeds)} discarded ({why}); "
            "that batch starts from scratch",
            file=sys.stderr,
        )
        self.clear(seeds)
        return None

    def clear(self, seeds) -> None:
        d = self._dir(seeds)
        if d.is_dir():
            shutil.rmtree(d)


def _column_keys(meta: dict) -> dict[str, str]:
    return {c: f"col_{c}" for c in meta["columns"]}


META_FIELDS = {  # a checkpoint's meta.json
    "episodes_done",
    "wall_s",
    "columns",
    "extra",
    "finished",
    "evals",
    "config",
    "sha256",
    files.SEAL,
}


def _meta_problem(meta: dict, n: int, budget: int | None) -> str | None:
    """Why meta.json cannot be trusted, or None: no seal or a broken one, no config, files it
    does not vouch for by hash, columns without the return, or 'finished' before the budget."""
    seal = files.seal_problem(meta, META_FIELDS)
    if seal == "unsealed":
        return "meta.json is unsealed (its seal removed, or saved before checkpoints were sealed)"
    if seal is not None:
        return f"meta.json {seal}"
    if not isinstance(meta.get("config"), dict):
        return "meta.json names no config"
    hashes = meta.get("sha256")
    if not isinstance(hashes, dict) or {f"state_{n}.msgpack", f"rows_{n}.npz"} - set(hashes):
        return "meta.json does not give the SHA-256 of its files"
    cols = meta.get("columns")
    if (
        not isinstance(cols, list)
        or "return" not in cols
        or not all(isinstance(c, str) for c in cols)
    ):
        return "meta.json's columns are damaged"
    saved_budget = (meta.get("config") or {}).get("episodes", budget)
    if meta.get("finished") and n != saved_budget:
        return f"meta.json says finished at episode {n} of {saved_budget}"
    if not isinstance(meta.get("wall_s"), int | float) or not isinstance(meta.get("extra"), dict):
        return "meta.json's fields have the wrong types"
    return None


def _but_budget(identity: dict) -> dict:
    return {k: v for k, v in identity.items() if k != "episodes"}


# ---- a `bcrl train --out` folder: its finished run and its kept checkpoints ----------------


TRAIN_FILES = ("metrics.parquet", "config.json", "eval.parquet", "checkpoints")
STORE_MARKS = ("runs", "reproduce.json", "sweep.json", "search.json", "search.db")


def check_train_folder(
    out: Path, cfg: TrainConfig, *, overwrite: bool, resume: bool, own=()
) -> bool:
    """Refuse, before any work, an --out that is a run store, holds files a train folder does
    not (`own`: the paths of this command's other outputs, which may lie inside it), or holds
    another config's run (unless `overwrite`). Returns whether a run there is to be replaced
    (its files removed before training)."""
    if not out.is_dir():
        return False
    names = {p.name for p in out.iterdir()}
    if marks := sorted(names & set(STORE_MARKS)):
        raise ConfigError(
            f"{out} is a run store (it has {marks[0]}); bcrl train writes a train folder: "
            "choose another `out`"
        )
    inside = {Path(p).resolve() for p in own if p}
    other = sorted(
        n
        for n in names
        if n not in TRAIN_FILES and not n.startswith(".lock") and (out / n).resolve() not in inside
    )
    if other:
        raise ConfigError(
            f"{out} holds files that are not a train folder's (e.g. {other[0]!r}); choose an "
            "empty folder or another `out`"
        )
    path = out / "config.json"
    if resume or not path.is_file():
        return False
    try:
        old = TrainConfig.from_dict(files.read_json(path)["config"])
        fields = differing_fields(old.result_fields().to_dict(), cfg.result_fields().to_dict())
        if old.seeds != cfg.seeds:
            fields.append("seeds")
        why = f"a run of another config (differs in {', '.join(fields)})" if fields else None
    except (OSError, ValueError, KeyError, TypeError, ConfigError):
        why = "a config.json that cannot be read"
    if why is None:
        return False  # the same config again: trained anew, the same numbers
    if not overwrite:
        raise ConfigError(f"{out} holds {why}; `overwrite` replaces it, or choose another `out`")
    return True


def clear_train_folder(out: Path) -> None:
    """Remove a train folder's own files (--overwrite), nothing else."""
    for name in TRAIN_FILES:
        path = out / name
        if path.is_dir():
            shutil.rmtree(path)
        elif path.exists():
            path.unlink()


def finished_run(out: Path, cfg: TrainConfig) -> bool:
    """Whether OUT holds the finished run of this config (a different one: ConfigError)."""
    path = out / "config.json"
    if not path.is_file():
        return False  # killed before it finished: its checkpoints resume it
    try:
        old = TrainConfig.from_dict(store.read_train_folder(out)["config"])
    except ConfigError as e:  # damaged: trained again from its checkpoints
        print(f"bcrl: warning: {e}; training on from the checkpoints", file=sys.stderr)
        return False
    fields = differing_fields(old.result_fields().to_dict(), cfg.result_fields().to_dict())
    if fields == ["episodes"] and cfg.episodes > old.episodes:
        if checkpointed_episode(out / "checkpoints") is None:
            raise ConfigError(
                f"{out} holds a finished {old.episodes}-episode run without its final "
                "checkpoint (trained without `checkpoint_every`, or before bcrl kept it): it "
                "cannot be trained on; train into another `out`"
            )
        return False  # trained longer: from its final checkpoint
    if fields:
        raise ConfigError(
            f"{out} holds a finished run of another config (differs in {', '.join(fields)}"
            + ("; a shorter budget cannot continue a longer run" if fields == ["episodes"] else "")
            + "); choose another `out`"
        )
    return old.seeds == cfg.seeds


def checkpointed_episode(folder: Path) -> int | None:
    """The episode the checkpoints in FOLDER reached (the least over their seed batches), or
    None where there are none. Read only to say so: loading verifies them."""

    done = []
    for meta in folder.glob("seeds_*/meta.json"):
        try:
            done.append(int(json.loads(meta.read_text())["episodes_done"]))
        except (OSError, ValueError, KeyError, TypeError):
            done.append(0)
    return min(done) if done else None
