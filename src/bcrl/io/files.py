"""Files on disk, written atomically (temp file + rename): a crash never leaves a half-written
file that looks complete. Files get the permissions the umask allows (0644 under 022), and a
temp file's name carries its writer's pid, so cleanup removes only those of dead processes.
Also the seals every record carries, the one-writer lock of an output folder, and the claim
of a folder for one experiment. The run store's layout and verification are `bcrl.io.store`."""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import tempfile
from pathlib import Path

import pandas as pd

from bcrl.errors import ConfigError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _atomic(path: Path, write) -> None:
    """`write(tmp)` then rename onto `path`: a file is there whole or not at all. An OSError
    names `path` (a full disk or a file-size limit hits the temp file, whose name says nothing)."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            dir=path.parent, prefix=f".{path.name}.{os.getpid()}.", suffix=".tmp"
        )
    except OSError as e:
        raise OSError(e.errno, e.strerror, str(path)) from None
    os.close(fd)
    try:
        os.chmod(tmp, 0o666 & ~_umask())  # mkstemp makes 0600 whatever the umask
        write(tmp)
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError) and e.errno is not None:
            raise OSError(e.errno, e.strerror, str(path)) from None
        raise


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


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


# ---- seals: a record carries the SHA-256 of its own canonical content ----------------------

SEAL = "seal"


def _digest(body: dict) -> str:
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=True)
    return hashlib.sha256(text.encode()).hexdigest()


def sealed(obj: dict) -> dict:
    """`obj` with the SHA-256 of its canonical JSON (every field but the seal) under "seal":
    any later edit of the record, a bit flip included, no longer matches."""
    body = {k: v for k, v in obj.items() if k != SEAL}
    return {**body, SEAL: _digest(body)}


def seal_problem(obj, fields: set[str] | None = None) -> str | None:
    """Why `obj` fails its seal, or None when it matches ("unsealed" when it has none). With
    `fields` (what such a record holds, the seal included), another key is damage: a flipped
    bit in "seal" must not pass for a record older than sealing."""
    if not isinstance(obj, dict):
        return "not a JSON object"
    if fields is not None and (unknown := sorted(set(obj) - fields)):
        return f"has an unknown field {unknown[0]!r} (damaged or edited)"
    if SEAL not in obj:
        return "unsealed"
    body = {k: v for k, v in obj.items() if k != SEAL}
    return None if obj[SEAL] == _digest(body) else "does not match its seal (edited or damaged)"


# ---- the run store: DIR/runs/<config key>/seed_<k>/{metrics.parquet, run.json} -------------


def write_text(path: Path, text: str) -> None:
    _atomic(path, lambda tmp: Path(tmp).write_text(text))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def remove_stale_temp_files(root: Path) -> int:
    """Temp files left by a process killed mid-write: never valid, safe to delete once their
    writer is dead (names without a pid are from older versions: deleted too)."""
    n = 0
    for p in Path(root).glob("**/.*.tmp"):
        parts = p.name.rsplit(".", 3)  # .<name>.<pid>.<random>.tmp
        pid = parts[1] if len(parts) == 4 else ""
        if pid.isdigit() and _alive(int(pid)):
            continue
        p.unlink(missing_ok=True)
        n += 1
    return n


class StoreLock:
    """One writer per store: an exclusive flock on DIR/.lock, released when the process
    ends (however it ends). A second writer gets a ConfigError naming the holder's pid. The
    lock file goes with the writer that leaves normally (a Ctrl-C included), and so does a
    folder the lock made that nothing else was written into; after kill -9 the file stays, with
    no lock on it, and the next writer takes it."""

    def __init__(self, root: Path):
        self.path = Path(root) / ".lock"
        self.fd: int | None = None
        self.made_folder = False

    def __enter__(self):
        self.made_folder = not self.path.parent.exists()
        while True:
            fd = self._open()
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise ConfigError(
                    f"{self.path.parent} is in use by pid {holder}; wait for it or choose "
                    "another `out`"
                ) from None
            if self._still_there(fd):
                break
            os.close(fd)  # its holder finished and unlinked it after we opened it: again
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def _open(self) -> int:
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            return os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
        except OSError as e:  # EPERM under /sys, EROFS: said before any work
            raise ConfigError(
                f"output folder {str(self.path.parent)!r} cannot be made or written ({e.strerror})"
            ) from None

    def _still_there(self, fd: int) -> bool:
        try:
            return os.fstat(fd).st_ino == os.stat(self.path).st_ino
        except FileNotFoundError:
            return False

    def __exit__(self, *exc):
        assert self.fd is not None  # entered
        try:
            self.path.unlink()  # while it is held: no one can have taken it since
        except OSError:
            pass
        fcntl.flock(self.fd, fcntl.LOCK_UN)
        os.close(self.fd)
        self.fd = None
        if self.made_folder:
            try:
                self.path.parent.rmdir()  # only if empty: nothing was written
            except OSError:
                pass


def claim_folder(root: Path, manifest: str, what: str, record: dict, same, write: bool) -> None:
    """A folder that holds one experiment (a sweep, a search): its `manifest` file names it.
    A folder whose manifest fails `same(old)`, or that holds other files, is refused; with
    `write`, a new folder's manifest is written as `record`."""
    root = Path(root)
    path = root / manifest
    if path.is_file():
        try:
            old = read_json(path)
        except (OSError, ValueError) as e:
            raise ConfigError(
                f"{path} is damaged ({type(e).__name__}); it names the {what} this folder "
                "holds: restore it or choose another `out`"
            ) from None
        if not isinstance(old, dict) or not same(old):
            raise ConfigError(
                f"{root} holds a different {what} "
                f"({old.get('name') if isinstance(old, dict) else old!r}); choose another `out`"
            )
        return
    if root.exists() and any(p.name != ".lock" for p in root.iterdir()):
        raise ConfigError(f"{root} is not empty and holds no {what}; choose another `out`")
    if write:
        write_json(path, record)
