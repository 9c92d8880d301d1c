"""Files on disk, written atomically (temp file + rename): a crash never leaves a half-written
file that looks complete."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path

import pandas as pd


def _atomic(path: Path, write) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        write(tmp)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: Path, obj) -> None:
    def write(tmp):
        with open(tmp, "w") as f:
            json.dump(obj, f, indent=2, sort_keys=True)
            f.write("\n")
            f.flush()
            os.fsync(f.fileno())

    _atomic(path, write)


def write_parquet(path: Path, df: pd.DataFrame) -> None:
    _atomic(path, lambda tmp: df.to_parquet(tmp, index=False))


def read_json(path: Path):
    with open(path) as f:
        return json.load(f)


# ---- the run store: DIR/runs/<config key>/seed_<k>/{metrics.parquet, run.json} -------------
# A seed's run.json is written last: a run without it is not finished and is redone.

RUNS = "runs"


def config_key(cfg) -> str:
    """A readable, stable folder name for a config (its seeds excluded)."""
    import hashlib

    d = cfg.key_fields()
    d.pop("seeds")
    digest = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:10]
    env = cfg.env.replace("gymnax:", "").replace("bcrl/", "").split("-")[0].lower()
    return f"{env}-{cfg.algo}-{cfg.order}-{cfg.granularity}-lr{cfg.lr:g}-{digest}".replace(":", "")


def seed_dir(root: Path, cfg, seed: int) -> Path:
    return Path(root) / RUNS / config_key(cfg) / f"seed_{seed}"


def run_status(root: Path, cfg, seed: int) -> dict | None:
    """The finished run's record, or None if it is missing or unfinished."""
    path = seed_dir(root, cfg, seed) / "run.json"
    if not path.is_file():
        return None
    try:
        return read_json(path)
    except (OSError, json.JSONDecodeError):
        return None


def write_run(root: Path, cfg, seed: int, metrics: pd.DataFrame, record: dict) -> None:
    d = seed_dir(root, cfg, seed)
    write_parquet(d / "metrics.parquet", metrics)
    write_json(d / "run.json", record)  # last: marks the run as finished


def read_metrics(root: Path, cfg, seed: int) -> pd.DataFrame:
    return pd.read_parquet(seed_dir(root, cfg, seed) / "metrics.parquet")


def write_text(path: Path, text: str) -> None:
    _atomic(path, lambda tmp: Path(tmp).write_text(text))


def remove_stale_temp_files(root: Path) -> int:
    """Temp files left by a process killed mid-write: never valid, safe to delete."""
    n = 0
    for p in Path(root).glob(f"{RUNS}/**/.*.tmp"):
        p.unlink(missing_ok=True)
        n += 1
    return n
