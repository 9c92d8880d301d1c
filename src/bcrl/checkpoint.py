"""Checkpoints of a training batch every N episodes: parameters, optimizer state, the metrics
so far, the episode counter and (Gymnasium) the RNG states of envs and action samplers.

JAX keys are derived from (seed, episode), so nothing else is needed for a resumed run to give
the same metrics as an uninterrupted one. Files carry the episode in their name and meta.json is
written last, so a kill mid-save leaves the previous checkpoint valid.
"""

from __future__ import annotations

from pathlib import Path

import jax
import numpy as np
from flax import serialization

from bcrl import store


class Checkpointer:
    def __init__(self, directory: str | Path, every: int):
        self.directory, self.every = Path(directory), int(every)

    def _dir(self, seeds) -> Path:
        return self.directory / ("seeds_" + "-".join(map(str, seeds)))

    def due(self, episodes_done: int) -> bool:
        return episodes_done % self.every == 0

    def save(
        self, seeds, episodes_done: int, state, rows, wall_s: float, columns, extra=None
    ) -> None:
        """rows: the training loop's [(first episode, [column arrays], wall)] so far; `columns`
        names the arrays, so a later version with more metrics can still resume."""
        d = self._dir(seeds)
        cols, wall = _flatten_rows(rows)
        data = serialization.to_bytes(jax.tree.map(np.asarray, state))
        store._atomic(d / f"state_{episodes_done}.msgpack", lambda t: Path(t).write_bytes(data))

        def write_rows(tmp):
            with open(tmp, "wb") as f:
                np.savez(
                    f, wall=wall, **{f"col_{c}": x for c, x in zip(columns, cols, strict=True)}
                )

        store._atomic(d / f"rows_{episodes_done}.npz", write_rows)
        store.write_json(
            d / "meta.json",
            {
                "episodes_done": episodes_done,
                "wall_s": wall_s,
                "columns": list(columns),
                "extra": extra or {},
            },
        )
        for old in d.glob("*_*.*"):
            if old.stem.rsplit("_", 1)[-1] != str(episodes_done):
                old.unlink(missing_ok=True)

    def load(self, seeds, template_state, columns):
        """(episodes_done, state, rows, wall_s, extra), or None when there is no checkpoint.
        Metrics the checkpoint lacks (written by an older version) come back as NaN."""
        d = self._dir(seeds)
        if not (d / "meta.json").is_file():
            return None
        meta = store.read_json(d / "meta.json")
        n = meta["episodes_done"]
        raw = (d / f"state_{n}.msgpack").read_bytes()
        state = serialization.from_bytes(jax.tree.map(np.asarray, template_state), raw)
        with np.load(d / f"rows_{n}.npz") as z:
            saved = {name: z[key] for name, key in _column_keys(meta).items()}
            shape = saved["return"].shape
            cols = [saved.get(c, np.full(shape, np.nan, np.float32)) for c in columns]
            rows = [(0, cols, z["wall"])]
        return n, jax.tree.map(jax.numpy.asarray, state), rows, meta["wall_s"], meta["extra"]

    def clear(self, seeds) -> None:
        d = self._dir(seeds)
        for p in d.glob("*"):
            p.unlink(missing_ok=True)
        if d.is_dir():
            d.rmdir()


def _flatten_rows(rows):
    cols = [np.concatenate([out[i] for _, out, _ in rows], axis=1) for i in range(len(rows[0][1]))]
    wall = np.concatenate([w for _, _, w in rows])
    return cols, wall


# Before checkpoints named their columns (bcrl 0.1 of the first session), arrays were positional.
_V1_COLUMNS = ("return", "length", "policy_loss", "value_loss", "updates", "diverged")


def _column_keys(meta: dict) -> dict[str, str]:
    if "columns" in meta:
        return {c: f"col_{c}" for c in meta["columns"]}
    return {c: f"col{i}" for i, c in enumerate(_V1_COLUMNS[: meta["n_cols"]])}
