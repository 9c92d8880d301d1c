"""Where bcrl keeps what it can rebuild (compiled programs, the fused kernel's library):
$BCRL_CACHE_DIR, else $XDG_CACHE_HOME/bcrl, else ~/.cache/bcrl. Safe to delete."""

from __future__ import annotations

import os
from pathlib import Path


def root() -> Path:
    return Path(
        os.environ.get("BCRL_CACHE_DIR")
        or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "bcrl"
    )
