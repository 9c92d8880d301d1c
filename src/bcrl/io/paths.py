"""Output paths, checked before any work: a refused command leaves no folder behind (standard
library only, so the CLI refuses fast)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from bcrl.errors import ConfigError


def check_out_dir(path) -> None:
    """An output folder must be creatable and writable before any training starts. Nothing is
    created here: a command refused later leaves no folder behind."""

    if str(path) == "":
        raise ConfigError(
            "output folder '' names no folder (it would be the current one); give one"
        )
    p = Path(path)
    name = str(p) if len(str(p)) <= 60 else str(p)[:57] + "..."
    try:
        str(p).encode("utf-8")
    except UnicodeEncodeError:  # bytes that are not UTF-8 (os.fsdecode's surrogates)
        raise ConfigError(
            f"output folder {name!r} is not valid UTF-8; the stores' tables name their files "
            "in UTF-8"
        ) from None
    if (
        any(len(os.fsencode(part)) > 255 for part in p.parts)
        or len(os.fsencode(str(p.absolute()))) >= 4096
    ):
        raise ConfigError(
            f"output folder {name!r} is too long a path (names of at most 255 bytes, paths "
            "under 4096)"
        )
    try:
        if p.exists() and not p.is_dir():
            raise ConfigError(f"output folder {name!r} is a file; choose a folder")
        existing = p
        while not existing.exists():
            existing = existing.parent
        if not existing.is_dir():
            raise ConfigError(f"output folder {name!r} would lie under {str(existing)!r}, a file")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise ConfigError(f"output folder {name!r} is not writable ({str(existing)!r} is not)")
    except OSError as e:
        raise ConfigError(f"output folder {name!r} cannot be used ({e.strerror})") from None


def check_out_file(path, option: str = "out") -> None:
    """An output file (a figure, a table, a video) must be writable before any work: not a
    folder, in a folder that can be written (tried with a temp file where it exists)."""

    p = Path(path)
    if len(os.fsencode(p.name)) > 255:  # first: the OS refuses even a look at such a name
        raise ConfigError(
            f"`{option}`: the file name is {len(os.fsencode(p.name))} bytes; at most 255"
        )
    if p.is_dir():
        raise ConfigError(f"`{option}` {str(p)!r} is a folder; give a file name")
    check_out_dir(p.parent)
    if p.parent.is_dir():
        try:
            with tempfile.TemporaryFile(dir=p.parent):
                pass
        except OSError as e:
            raise ConfigError(f"`{option}` {str(p)!r} cannot be written ({e.strerror})") from None


def refuse_train_folder(out) -> None:
    """A run store never goes into a `bcrl train --out` folder (its config.json and metrics)."""
    p = Path(out)
    if (p / "config.json").is_file() and not (p / "runs").is_dir():
        raise ConfigError(
            f"{p} is a train folder (a `bcrl train --out` one); a run store needs a folder of "
            "its own: choose another `out`"
        )
