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

    def save(self, seeds, episodes_done: int, state, rows, wall_s: float, extra=None) -> None:
        d = self._dir(seeds)
        cols, wall = _flatten_rows(rows)
        data = serialization.to_bytes(jax.tree.map(np.asarray, state))
        store._atomic(d / f"state_{episodes_done}.msgpack", lambda t: Path(t).write_bytes(data))

        def write_rows(tmp):
            with open(tmp, "wb") as f:
                np.savez(f, wall=wall, **{f"col{i}": c for i, c in enumerate(cols)})

        store._atomic(d / f"rows_{episodes_done}.npz", write_rows)
        store.write_json(
            d / "meta.json",
            {
                "episodes_done": episodes_done,
                "wall_s": wall_s,
                "n_cols": len(cols),
                "extra": extra or {},
            },
        )
        for old in d.glob("*_*.*"):
            if old.stem.rsplit("_", 1)[-1] != str(episodes_done):
                old.unlink(missing_ok=True)

    def load(self, seeds, template_state):
        """(episodes_done, state, rows, wall_s, extra), or None when there is no checkpoint."""
        d = self._dir(seeds)
        if not (d / "meta.json").is_file():
            return None
        meta = store.read_json(d / "meta.json")
        n = meta["episodes_done"]
        raw = (d / f"state_{n}.msgpack").read_bytes()
        state = serialization.from_bytes(jax.tree.map(np.asarray, template_state), raw)
        with np.load(d / f"rows_{n}.npz") as z:
            cols = [z[f"col{i}"] for i in range(meta["n_cols"])]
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
