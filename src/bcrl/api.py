"""The experiments as Python calls: `bcrl.reproduce`, `bcrl.report`, `bcrl.sweep` (what the
commands of the same names run; the CLI only parses and prints). Bad input raises
`bcrl.ConfigError` before anything is written."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from bcrl.errors import ConfigError
from bcrl.io import paths


def train(
    cfg,
    progress=None,
    checkpoint=None,
    resume: bool = False,
    log=None,
    snapshots=None,
    env=None,
):
    """`bcrl.train`: `training.train` (the same arguments), with a progress bar where someone
    watches: progress=None shows one when stderr is a terminal or a notebook runs the code
    (tqdm.auto picks the widget), True always, False never; a callable(done, total, moving
    average) gets the progress instead. Returns the TrainResult."""
    import sys

    from bcrl import training

    if progress is None:
        progress = sys.stderr.isatty() or "ipykernel" in sys.modules
    close = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=None, desc=cfg.order, unit="ep", dynamic_ncols=True)

        def show(done, total, ma):
            bar.total = total
            bar.n = done
            bar.set_postfix_str(f"mean return of the last 100 episodes {ma:.1f}", refresh=False)
            bar.refresh()

        progress, close = show, bar.close
    elif progress is False:
        progress = None
    try:
        return training.train(cfg, progress, checkpoint, resume, log, snapshots, env)
    finally:
        if close is not None:
            close()


def reproduce(
    figure: str,
    out: str | Path,
    seeds: Sequence[int] | None = None,
    *,
    quick: bool = False,
    workers: int = 1,
    seed_batch: int | None = None,
    make_progress: Callable | None = None,
    log: Callable[[str], None] | None = None,
) -> dict:
    """Train a paper figure, a group (all, tuned, beyond) or a spec file into the resumable
    store `out`, then write its report. Returns the runner's summary with `timings`
    (training seconds per experiment) and `report` (the report's path)."""
    from bcrl.experiments import runner, spec
    from bcrl.io import store

    out = Path(out)
    exps = spec.select(figure, quick=quick)
    if seeds is None:
        seeds = range(spec.QUICK["seeds"] if quick else spec.DEFAULT_SEEDS)
    seeds = list(seeds)
    runner.check_parallelism(workers, seed_batch)
    for exp in exps:
        if exp.tune:
            exp.tune.check_disjoint(seeds)
    paths.check_out_dir(out)
    with store.StoreLock(out):
        runner.write_manifest(out, [e.name for e in exps], seeds, quick)
        if not spec.packaged(figure):  # a spec file: kept, so `bcrl report DIR` can read it
            store.write_text(out / runner.SPECS / f"{exps[0].name}.toml", Path(figure).read_text())
        summary = runner.reproduce(
            exps,
            out,
            seeds,
            make_progress=make_progress,
            workers=workers,
            seed_batch=seed_batch,
            lock=False,
            **({} if log is None else {"log": log}),  # type: ignore[arg-type]
        )
    summary["timings"] = runner.figure_timings(out, exps)
    # the store's whole report, as `bcrl report` writes it (one writer): the manifest lists
    # every experiment the store holds, not only this call's
    summary["report"] = report(out)
    return summary


def report(directory: str | Path, out: str | Path | None = None) -> Path:
    """Write DIR/report.md (and its figures) from the store, a reproduction's or a sweep's;
    `out`: another folder for them (a store that cannot be written)."""
    from bcrl.analysis.report import write_store_report
    from bcrl.experiments import runner
    from bcrl.io import store

    root = Path(directory)
    dest = Path(out) if out is not None else None
    if dest is not None:
        paths.check_out_dir(dest)
        dest.mkdir(parents=True, exist_ok=True)
    manifest = root / runner.MANIFEST
    from bcrl.experiments import search as searches

    if (root / searches.MANIFEST).is_file():
        return search_report(root, dest)
    if not manifest.is_file():
        if not (root / store.RUNS).is_dir():
            raise ConfigError(
                f"{root} is not a run store (no {runner.MANIFEST}, no runs/); make one with "
                "`bcrl reproduce` or `bcrl sweep`"
            )
        from bcrl.analysis.store_runs import sweep_report

        title = root.name
        if (root / "sweep.json").is_file():
            try:
                title = str(store.read_json(root / "sweep.json").get("name", title))
            except (OSError, ValueError, AttributeError):
                pass
        return sweep_report(root, title, dest)
    return write_store_report(root, dest)


def sweep(
    spec_path: str | Path,
    out: str | Path,
    *,
    workers: int = 1,
    seed_batch: int | None = None,
    backend: str = "local",
    address: str | None = None,
    max_configs: int | None = None,  # default: sweep.load's
    make_progress: Callable | None = None,
) -> dict:
    """Train every config x seed of a sweep spec into the resumable store `out` (locally or
    on Ray). Returns the runner's summary with `planned` (configs x seeds of the sweep)."""
    from bcrl.experiments import runner
    from bcrl.experiments import sweep as sweeps
    from bcrl.io import store

    if backend not in ("local", "ray"):
        raise ConfigError(f"unknown backend {backend!r}; allowed: local, ray")
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ConfigError("the ray backend needs Ray: pip install -e '.[ray]'") from None
        from bcrl.experiments.executors import check_reachable

        check_reachable(address)  # before any work: ray.init retries a dead address for minutes
    runner.check_parallelism(workers, seed_batch)
    limit = {} if max_configs is None else {"max_configs": max_configs}
    exp, seeds = sweeps.load(str(spec_path), **limit)
    out = Path(out)
    paths.check_out_dir(out)  # a file, a long or unwritable path: before reading the folder
    sweeps.claim_folder(out, exp, write=False)  # refuse before touching the folder
    with store.StoreLock(out):
        sweeps.claim_folder(out, exp)
        summary = runner.reproduce(
            [exp],
            Path(out),
            seeds,
            log=runner.log_as("bcrl sweep"),
            make_progress=make_progress,
            workers=workers,
            seed_batch=seed_batch,
            backend=backend,
            address=address,
            lock=False,
        )
    summary["name"] = exp.name
    summary["planned"] = len(exp.configs()) * len(seeds)
    return summary


def search(
    spec_path: str | Path,
    out: str | Path,
    *,
    eval_seeds: Sequence[int] | None = tuple(range(10)),
    seed_batch: int | None = None,
    log: Callable[[str], None] | None = None,
) -> Path:
    """Run a `[search]` spec into the store `out` (resumable: finished trials are never
    retrained), train the best trial on `eval_seeds` (None: skip) and write out/report.md.
    Returns the report's path."""
    from bcrl.experiments import runner
    from bcrl.experiments import search as searches
    from bcrl.experiments.spec import read_spec_text
    from bcrl.io import store

    say = log or runner.log_as("bcrl search")
    s = searches.load(spec_path)
    if eval_seeds:
        s.check_disjoint(eval_seeds)
    searches.check_available()
    runner.check_parallelism(1, seed_batch)
    out = Path(out)
    paths.check_out_dir(out)
    text = read_spec_text(Path(spec_path))
    searches.claim_folder(out, s, text, write=False)  # refuse before touching the folder
    with store.StoreLock(out):
        searches.claim_folder(out, s, text)
        searches.run(out, s, seed_batch=seed_batch, log=say)
        if eval_seeds:
            searches.evaluate_best(out, s, eval_seeds, seed_batch, log=say)
            manifest = {"name": s.name, "spec": text, "eval_seeds": list(eval_seeds)}
            store.write_json(out / searches.MANIFEST, manifest)
        path = out / "report.md"
        store.write_text(path, searches.report(out, s, eval_seeds))
    return path


def search_report(directory: Path, dest: Path | None = None) -> Path:
    """report.md of a search store, from its recorded spec, study and runs."""
    import tomllib

    from bcrl.config import parse_seeds
    from bcrl.experiments import search as searches
    from bcrl.io import store

    try:
        manifest = store.read_json(directory / searches.MANIFEST)
        s = searches.parse(tomllib.loads(manifest["spec"]), f"{directory.name}/search.json")
        seeds = manifest.get("eval_seeds")
        seeds = None if seeds is None else parse_seeds(seeds)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ConfigError(
            f"{directory / searches.MANIFEST} is damaged ({type(e).__name__}); it holds the "
            "search's spec: restore it"
        ) from None
    searches.check_available()
    path = (dest or directory) / "report.md"
    store.write_text(path, searches.report(directory, s, seeds))
    return path
