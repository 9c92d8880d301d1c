"""`bcrl report DIR`: which report a folder gets, by the kind of store it is: a search's (its
search.json), a reproduce or compare store's (its manifest), or any other store of runs, a
sweep's included (a table of every config)."""

from __future__ import annotations

from pathlib import Path

from bcrl.analysis import search_report, sweep_report
from bcrl.analysis.report import write_store_report
from bcrl.errors import ConfigError
from bcrl.experiments import runner
from bcrl.experiments import search as searches
from bcrl.io import files, paths, store


def report(root: Path, dest: Path | None = None) -> Path:
    """Write `root`'s report.md and figures (into `dest` instead, where given); its path."""
    if dest is not None:
        paths.check_out_dir(dest)
        dest.mkdir(parents=True, exist_ok=True)
    if (root / searches.MANIFEST).is_file():
        return search_report.write(root, dest)
    if (root / runner.MANIFEST).is_file():
        return write_store_report(root, dest)
    if not (root / store.RUNS).is_dir():
        raise ConfigError(
            f"{root} is not a run store (no {runner.MANIFEST}, no runs/); make one with "
            "`bcrl reproduce` or `bcrl sweep`"
        )
    title = root.name
    if (root / "sweep.json").is_file():
        try:
            title = str(files.read_json(root / "sweep.json").get("name", title))
        except (OSError, ValueError, AttributeError):
            pass
    return sweep_report.write(root, title, dest)
