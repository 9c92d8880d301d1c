"""The run store, DIR/runs/<config key>/seed_<k>/, and a train folder's record: their layout,
the records' fields and seals, verification of what is read back, quarantine of what fails, and
resealing of stores made before records were sealed. The store's readers and writers share its
layout and seal rules, which one module keeps in step; how a file is written is `bcrl.io.files`."""

from __future__ import annotations

import hashlib
import json
import shutil
import sys
from pathlib import Path

import pandas as pd

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import skipped
from bcrl.io.files import SEAL, read_json, seal_problem, sealed, sha256, write_json, write_parquet

# A seed's run.json is written last: a run without it is not finished and is redone.

RUNS = "runs"


def config_key(cfg) -> str:
    """A readable, stable folder name for a config (its seeds excluded)."""

    d = cfg.key_fields()
    d.pop("seeds")
    digest = hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:10]
    env = cfg.env.replace("gymnax:", "").replace("bcrl/", "").split("-")[0].lower()
    return f"{env}-{cfg.algo}-{cfg.order}-{cfg.granularity}-lr{cfg.lr:g}-{digest}".replace(":", "")


def seed_dir(root: Path, cfg, seed: int) -> Path:
    return Path(root) / RUNS / config_key(cfg) / f"seed_{seed}"


def run_status(root: Path, cfg, seed: int) -> dict | None:
    """The finished run's record, or None if it is missing, unfinished or fails verification
    (then it is moved to DIR/quarantine/ with the reason, and counts as missing)."""
    d = seed_dir(root, cfg, seed)
    path = d / "run.json"
    if not path.is_file():
        return None
    try:
        rec = read_json(path)
        problem = _verify(d, rec) or _record_problem(rec, cfg, seed, sealed=True)
    except (OSError, ValueError) as e:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        rec, problem = None, f"run.json unreadable ({type(e).__name__}: {e})"
    if problem:
        quarantine(root, d, problem)
        return None
    return rec


STATUSES = ("done", "diverged")
# A run.json's fields ("machine" since the twelfth session, "kernel_build" since 0.3 on runs
# the fused kernel trained); any other key is damage.
RECORD_FIELDS = {
    "kernel_build",
    "batch_seeds",
    "batch_wall_time_s",
    "config",
    "env",
    "episodes",
    "files",
    "machine",
    SEAL,
    "seed",
    "solved_episode",
    "status",
    "versions",
}


RESEAL = "bcrl.io.store.reseal(DIR) seals a store made before records were sealed"


def _record_problem(rec: dict, cfg, seed: int, sealed: bool) -> str | None:
    """Why a record whose files verified is still not this run's: no seal (where `sealed`), a
    broken seal, a status or seed that is not one, or a config that does not parse or names
    another folder."""

    seal = seal_problem(rec, RECORD_FIELDS)
    if seal == "unsealed" and sealed:
        return f"run.json is unsealed ({RESEAL})"
    if seal not in (None, "unsealed"):
        return f"run.json {seal}"
    if rec.get("status") not in STATUSES:
        return f"run.json's status {rec.get('status')!r} is not one of {', '.join(STATUSES)}"
    if rec.get("seed", seed) != seed:
        return f"run.json is seed {rec.get('seed')!r}'s, in seed_{seed}"
    try:
        stored = TrainConfig.from_dict({**rec["config"], "seeds": [0]})
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        return f"run.json's config is invalid ({e})"
    if config_key(stored) != config_key(cfg):
        return "run.json's config is not this folder's (edited or misplaced)"
    return None


METRICS = "metrics.parquet"
EVAL = "eval.parquet"  # evaluation during training, where the config asks for it
_VERIFIED: dict = {}  # (path, size, mtime) of metrics files already checked in this process


def _verify(d: Path, rec: dict) -> str | None:
    """Why the run's files do not match its record, or None. Records list each file's row
    count and SHA-256; older records (without `files`) are checked by the row count in the
    Parquet footer against the episodes they claim."""
    if not isinstance(rec, dict) or "status" not in rec:
        return "run.json is not a run record"
    files = rec.get("files", {})
    if not isinstance(files, dict):
        return "run.json's files entry is not a table"
    for name in dict.fromkeys([METRICS, *files]):
        if name not in (METRICS, EVAL):
            return f"run.json lists an unknown file {name!r}"
        want = files.get(name)
        if want is not None and not (
            isinstance(want, dict)
            and isinstance(want.get("rows"), int)
            and isinstance(want.get("sha256"), str)
        ):
            return f"run.json's entry for {name} is not {{rows, sha256}}"
        rows = want["rows"] if want is not None else rec.get("episodes")
        problem = _verify_file(d / name, want, rows)
        if problem:
            return problem
    return None


def _verify_file(path: Path, want: dict | None, rows, record: str = "run.json") -> str | None:
    name = path.name
    if not path.is_file():
        return f"{name} is missing"
    st = path.stat()
    key = (str(path), st.st_size, st.st_mtime_ns)
    if key in _VERIFIED:
        return None
    if want is not None and sha256(path) != want["sha256"]:
        return f"{name} does not match the SHA-256 in {record}"
    try:
        import pyarrow.parquet as pq

        n = pq.read_metadata(path).num_rows
    except Exception as e:  # noqa: BLE001 - any failure to read the footer means damage
        return f"{name} unreadable ({type(e).__name__})"
    if rows is not None and n != rows:
        return f"{name} has {n} rows, {record} says {rows}"
    _VERIFIED[key] = True
    return None


QUARANTINE = "quarantine"


def quarantine(root: Path, d: Path, reason: str) -> Path | None:
    """Move a damaged run folder out of the store, with the reason beside it; in a store that
    cannot be written (read-only), leave it and skip it. Either way, say so in one line."""

    skipped.add(d, reason)
    dest = Path(root) / QUARANTINE / d.parent.name / d.name
    try:
        if dest.exists():
            shutil.rmtree(dest)
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(d), str(dest))
        (dest / "reason.txt").write_text(reason + "\n")
    except OSError as e:
        print(
            f"bcrl: warning: {d} failed verification ({reason}); skipped (not moved: "
            f"{e.strerror or e})",
            file=sys.stderr,
        )
        return None
    print(f"bcrl: warning: {d} failed verification ({reason}); moved to {dest}", file=sys.stderr)
    return dest


def _reseal_train_folder(out: Path) -> tuple[int, int]:
    rec = read_train_folder(out, sealed_only=False)
    if SEAL in rec:
        return 0, 1
    files = {}
    for name in (METRICS, EVAL):
        if (out / name).is_file():
            files[name] = {"rows": len(pd.read_parquet(out / name)), "sha256": sha256(out / name)}
    write_json(out / TRAIN_RECORD, sealed({**rec, "files": files}))
    return 1, 0


def stored_runs(root: Path):
    """(config, seed, folder) of every run folder with a record, where the record's config
    names that folder: a record copied into another config's folder is quarantined, not read
    as its own config's run a second time. Verify each with `run_status`."""
    for path in sorted(Path(root).glob(f"{RUNS}/*/seed_*/run.json")):
        d = path.parent
        try:
            rec = read_json(path)
            cfg = TrainConfig.from_dict({**rec["config"], "seeds": [0]})
            seed = int(d.name.removeprefix("seed_"))
        except (OSError, ValueError, KeyError, TypeError, ConfigError) as e:
            quarantine(root, d, f"run.json unreadable ({type(e).__name__})")
            continue
        if config_key(cfg) != d.parent.name:
            quarantine(root, d, "run.json's config is not this folder's (edited or misplaced)")
            continue
        yield cfg, seed, d


def reseal(root: Path) -> tuple[int, int]:
    """Seal every verified record of a store written before records were sealed (its metrics
    files verified by hash or row count first), or a train folder's config.json (its files
    hashed as they are); returns (resealed, already sealed). A seal is an unkeyed hash: it
    catches damage and mixing, not a deliberate forger, who can reseal as well."""

    if (Path(root) / TRAIN_RECORD).is_file() and not (Path(root) / RUNS).is_dir():
        return _reseal_train_folder(Path(root))
    done = already = 0
    for cfg, seed, d in stored_runs(root):
        path = d / "run.json"
        rec = read_json(path)
        if SEAL in rec:
            already += 1
            continue
        problem = _verify(d, rec) or _record_problem(rec, cfg, seed, sealed=False)
        if problem:
            quarantine(root, d, problem)
            continue
        files = dict(rec.get("files") or {})
        for name in (METRICS, EVAL):
            if name not in files and (path.parent / name).is_file():
                n = len(pd.read_parquet(path.parent / name))
                files[name] = {"rows": n, "sha256": sha256(path.parent / name)}
        write_json(path, sealed({**rec, "files": files}))
        done += 1
    return done, already


def write_run(
    root: Path,
    cfg,
    seed: int,
    metrics: pd.DataFrame,
    record: dict,
    evaluations: pd.DataFrame | None = None,
) -> None:
    d = seed_dir(root, cfg, seed)
    files = {}
    for name, df in ((METRICS, metrics), (EVAL, evaluations)):
        if df is not None:
            write_parquet(d / name, df)
            files[name] = {"rows": len(df), "sha256": sha256(d / name)}
    # last: marks the run as finished
    write_json(d / "run.json", sealed({**record, "files": files}))


# ---- a `bcrl train --out` folder: config.json (sealed) with its files' rows and hashes ------

TRAIN_RECORD = "config.json"
TRAIN_RECORD_FIELDS = {
    "config",
    "env",
    "status",
    "solved_episode",
    "wall_time_s",
    "versions",
    "kernel_build",
    "files",
    SEAL,
}


def write_train_folder(
    out: Path, summary: dict, metrics: pd.DataFrame, evaluations: pd.DataFrame | None
) -> None:
    """The train folder's tables, then config.json last, sealed, naming each file's rows and
    SHA-256 (a folder killed before it has none: not finished). A stale eval.parquet goes."""
    out = Path(out)
    files = {}
    for name, df in ((METRICS, metrics), (EVAL, evaluations)):
        if df is not None:
            write_parquet(out / name, df)
            files[name] = {"rows": len(df), "sha256": sha256(out / name)}
        elif (out / name).exists():
            (out / name).unlink()
    write_json(out / TRAIN_RECORD, sealed({**summary, "files": files}))


def read_train_folder(out: Path, sealed_only: bool = True) -> dict:
    """A train folder's config.json, verified: a sealed record of the known fields whose config
    parses and whose files match their rows and SHA-256. A ConfigError (one line) names what
    fails."""
    out = Path(out)
    path = out / TRAIN_RECORD
    try:
        rec = read_json(path)
    except (OSError, ValueError) as e:
        raise ConfigError(f"{path} is missing or unreadable ({type(e).__name__})") from None
    if not isinstance(rec, dict):
        raise ConfigError(f"{path} is not a train record (not a JSON object)")
    problem = seal_problem(rec, TRAIN_RECORD_FIELDS)
    if problem == "unsealed" and sealed_only:
        raise ConfigError(
            f"{path} is unsealed (written before train folders were sealed, or its seal "
            f"removed): its files cannot be verified; {RESEAL.replace('a store', 'a folder')}"
        )
    if problem not in (None, "unsealed"):
        raise ConfigError(f"{path} {problem}")
    try:
        TrainConfig.from_dict(rec["config"])
    except (ConfigError, KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"{path}'s config is invalid ({e})") from None
    files = rec.get("files", {}) if problem is None else {}
    if problem is None and (not isinstance(files, dict) or METRICS not in files):
        raise ConfigError(f"{path} lists no {METRICS}")
    for name, want in files.items():
        if name not in (METRICS, EVAL) or not (
            isinstance(want, dict)
            and isinstance(want.get("rows"), int)
            and isinstance(want.get("sha256"), str)
        ):
            raise ConfigError(f"{path}'s entry for {name!r} is not {{rows, sha256}}")
        if why := _verify_file(out / name, want, want["rows"], TRAIN_RECORD):
            raise ConfigError(f"{out}: {why}")
    return rec


def verified_folder(d: Path) -> None:
    """A folder whose tables are read (plot): a train folder's record, or a store run's, must
    verify them; a ConfigError names what fails."""
    d = Path(d)
    if (d / TRAIN_RECORD).is_file():
        read_train_folder(d)
        return
    if (d / "run.json").is_file():
        try:
            rec = read_json(d / "run.json")
        except (OSError, ValueError) as e:
            raise ConfigError(f"{d / 'run.json'} is unreadable ({type(e).__name__})") from None
        seal = seal_problem(rec, RECORD_FIELDS) if isinstance(rec, dict) else "not a record"
        if seal == "unsealed":
            raise ConfigError(f"{d / 'run.json'} is unsealed ({RESEAL})")
        if problem := (seal and f"run.json {seal}") or _verify(d, rec):
            raise ConfigError(f"{d}: {problem}")
        return
    raise ConfigError(f"{d} holds no config.json or run.json: its tables cannot be verified")


def read_metrics(root: Path, cfg, seed: int) -> pd.DataFrame:
    return pd.read_parquet(seed_dir(root, cfg, seed) / METRICS)


def read_evaluations(root: Path, cfg, seed: int) -> pd.DataFrame | None:
    """A finished run's evaluation rows (verified), or None where it has none."""
    rec = run_status(root, cfg, seed)
    if rec is None or EVAL not in rec.get("files", {}):
        return None
    return pd.read_parquet(seed_dir(root, cfg, seed) / EVAL)


def read_run(root: Path, cfg, seed: int) -> tuple[dict, pd.DataFrame] | None:
    """A finished run's (record, metrics), verified; None (and quarantined) if damaged."""
    rec = run_status(root, cfg, seed)
    if rec is None:
        return None
    try:
        return rec, read_metrics(root, cfg, seed)
    except Exception as e:  # noqa: BLE001 - a file that passed its checks and still fails
        quarantine(root, seed_dir(root, cfg, seed), f"{METRICS} unreadable ({type(e).__name__})")
        return None
