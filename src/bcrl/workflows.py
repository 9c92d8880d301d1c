"""The workflows that plan, train and report in one call, above `experiments` (which plans
and runs) and `analysis` (which reads stores and writes reports): `compare`, `reproduce`,
`sweep` and `search`, each behind its `bcrl.api` function (whose docstring is the contract)."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from bcrl.analysis import comparison_report, reports
from bcrl.analysis.report import write_store_report
from bcrl.config import MAX_SWEEP_CONFIGS, ExecOptions, TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import comparison, runner, tuning
from bcrl.io import files, paths
from bcrl.training import preflight, with_own_env


def compare(
    cfg: TrainConfig,
    out: str | Path,
    orders: Sequence[str] | None = None,
    *,
    lr: float | Mapping[str, float] | None = None,
    value_lr: float | Mapping[str, float] | None = None,
    tune: bool = False,
    tune_lrs: Sequence[float] | None = None,
    tune_seeds: Sequence[int] = tuning.DEFAULT_SEEDS,
    tune_extend: int = comparison.EXTEND,
    reference: bool | None = None,
    reference_lr: float | None = None,
    workers: int = 1,
    make_progress: Callable | None = None,
    log: Callable[[str], None] | None = None,
    env=None,
) -> comparison_report.CompareResult:
    """Train `orders` of `cfg` (its env, algorithm, budget and options; its order and rates
    are replaced per arm) on `cfg.seeds` into the store `out`, and read the comparison back.

    Without `tune`: each order at `lr` (one rate, or a mapping order -> rate; default
    cfg.lr). With `tune`: every arm, the one-step-per-episode reference included, is tuned on
    its own over `tune_lrs` (default: the 1-3-10 grid around cfg.lr, extended at an edge up
    to `tune_extend` times) on `tune_seeds` (disjoint from cfg.seeds), then evaluated at its
    chosen rate. `reference`: add the one-step-per-episode arm (default: with `tune`, for
    REINFORCE with or without baseline; without `tune` it needs `reference_lr`). `env`: your
    own env, as `bcrl.train` takes it (a Gymnasium Env instance, a factory, a gymnax
    Environment), registered under cfg.env (or a name derived from it). Bad input raises
    ConfigError before any file is written."""

    if env is not None:
        if workers != 1:
            raise ConfigError(
                "your own env object lives in this process, and workers > 1 train in others: "
                "use workers=1, or register it in a module the workers import"
            )
        cfg = with_own_env(cfg, env)

    request = comparison.ComparisonRequest(
        cfg, orders, lr, value_lr, tune, tune_lrs, tune_seeds, tune_extend, reference, reference_lr
    )
    exp, text = comparison.plan(request)
    out = Path(out)
    seeds = list(cfg.seeds)
    options = ExecOptions(workers=workers, seed_batch=cfg.seed_batch).check()
    paths.check_out_dir(out)
    if out.is_dir():
        comparison.claim(out, text)
    preflight(exp.arms(), seeds)  # no store is left by an arm that cannot train
    say = log or runner.log_as("bcrl compare")
    with files.StoreLock(out):
        comparison.claim(out, text)
        runner.write_manifest(out, [comparison.NAME], seeds, quick=False)
        files.write_text(out / runner.SPECS / f"{comparison.NAME}.toml", text)
        say(comparison.plan_line(out, exp, seeds))
        summary = runner.reproduce(
            [exp],
            out,
            seeds,
            log=say,
            make_progress=make_progress,
            options=options,
            lock=False,
        )
    write_store_report(out)
    return comparison_report.read(out, exp, seeds, summary)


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
    from bcrl.io import files

    out = Path(out)
    exps = spec.select(figure, quick=quick)
    if seeds is None:
        seeds = range(spec.QUICK["seeds"] if quick else spec.DEFAULT_SEEDS)
    seeds = list(seeds)
    options = ExecOptions(workers=workers, seed_batch=seed_batch).check()
    for exp in exps:
        if exp.tune:
            exp.tune.check_disjoint(seeds)
    paths.check_out_dir(out)
    paths.refuse_train_folder(out)
    with files.StoreLock(out):
        runner.write_manifest(out, [e.name for e in exps], seeds, quick)
        if not spec.packaged(figure):  # a spec file: kept, so `bcrl report DIR` can read it
            files.write_text(out / runner.SPECS / f"{exps[0].name}.toml", Path(figure).read_text())
        summary = runner.reproduce(
            exps,
            out,
            seeds,
            make_progress=make_progress,
            options=options,
            lock=False,
            **({} if log is None else {"log": log}),  # type: ignore[arg-type]
        )
    summary["timings"] = runner.figure_timings(out, exps, seeds)
    # the store's whole report, as `bcrl report` writes it (one writer): the manifest lists
    # every experiment the store holds, not only this call's
    summary["report"] = reports.report(out)
    return summary


def sweep(
    spec_path: str | Path,
    out: str | Path,
    *,
    workers: int = 1,
    seed_batch: int | None = None,
    backend: str = "local",
    address: str | None = None,
    max_configs: int = MAX_SWEEP_CONFIGS,
    make_progress: Callable | None = None,
) -> dict:
    """Train every config x seed of a sweep spec into the resumable store `out` (locally or
    on Ray). Returns the runner's summary with `planned` (configs x seeds of the sweep)."""
    from bcrl.experiments import runner
    from bcrl.experiments import sweep as sweeps
    from bcrl.io import files

    options = ExecOptions(workers, seed_batch, backend, address, max_configs).check()
    if backend == "ray":
        try:
            import ray  # noqa: F401
        except ImportError:
            raise ConfigError("the ray backend needs Ray: pip install -e '.[ray]'") from None
        from bcrl.experiments.executors import check_reachable

        check_reachable(address)  # before any work: ray.init retries a dead address for minutes
    exp, seeds = sweeps.load(str(spec_path), max_configs)
    out = Path(out)
    paths.check_out_dir(out)  # a file, a long or unwritable path: before reading the folder
    sweeps.claim_folder(out, exp, write=False)  # refuse before touching the folder
    from bcrl.training import preflight

    preflight(exp.configs(), seeds)  # no store is left by a config that cannot train
    with files.StoreLock(out):
        sweeps.claim_folder(out, exp)
        summary = runner.reproduce(
            [exp],
            Path(out),
            seeds,
            log=runner.log_as("bcrl sweep"),
            make_progress=make_progress,
            options=options,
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
    from bcrl.analysis import search_report
    from bcrl.experiments import runner, search_spec
    from bcrl.experiments import search as searches
    from bcrl.experiments.spec import read_spec_text
    from bcrl.io import files

    say = log or runner.log_as("bcrl search")
    s = search_spec.load(spec_path)
    if eval_seeds:
        s.check_disjoint(eval_seeds)
    searches.check_available()
    ExecOptions(seed_batch=seed_batch).check()
    out = Path(out)
    paths.check_out_dir(out)
    text = read_spec_text(Path(spec_path))
    searches.claim_folder(out, s, text, write=False)  # refuse before touching the folder
    with files.StoreLock(out):
        searches.claim_folder(out, s, text)
        searches.run(out, s, seed_batch=seed_batch, log=say)
        if eval_seeds:
            searches.evaluate_best(out, s, eval_seeds, seed_batch, log=say)
            manifest = {"name": s.name, "spec": text, "eval_seeds": list(eval_seeds)}
            files.write_json(out / searches.MANIFEST, manifest)
        path = out / "report.md"
        files.write_text(path, search_report.text(out, s, eval_seeds))
    return path
