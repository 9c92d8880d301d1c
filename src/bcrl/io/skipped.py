"""The runs one command skipped as damaged, with the reasons: what report, export and plot sum
up at their end. No pandas here, so the CLI resets and reads it without loading the store."""

from __future__ import annotations

_RUNS: list[tuple[str, str]] = []


def add(run, reason: str) -> None:
    _RUNS.append((str(run), reason))


def reset() -> None:
    """A new command starts with none (main may be called more than once in a process)."""
    _RUNS.clear()


def summary() -> str | None:
    """One line on the runs skipped as damaged so far, or None."""
    if not _RUNS:
        return None
    reasons: dict[str, int] = {}
    for _, r in _RUNS:
        reasons[r] = reasons.get(r, 0) + 1
    why = "; ".join(f"{n} x {r}" for r, n in reasons.items())
    return f"bcrl: skipped {len(_RUNS)} damaged run(s): {why}"
