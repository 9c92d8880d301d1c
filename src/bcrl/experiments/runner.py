"""Train experiment specs into a run store; a second call does only what is missing.

Each config's missing seeds train as one batch. A seed's files are written when its batch
ends, run.json last, so a killed run leaves nothing that looks finished.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import lru_cache
from pathlib import Path
from typing import Any

from bcrl.config import ExecOptions, TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import executors
from bcrl.experiments.spec import Experiment
from bcrl.io import files, store
from bcrl.io.checkpoint import Checkpointer
from bcrl.io.provenance import machine, versions
from bcrl.training import train

CHECKPOINTS = "checkpoints"
CHECKPOINT_EVERY = 250  # episodes


def missing_seeds(root: Path, cfg: TrainConfig, seeds) -> list[int]:
    return [s for s in seeds if store.run_status(root, cfg, s) is None]


def plan(experiments: list[Experiment], root: Path, seeds) -> list[tuple[TrainConfig, list[int]]]:
    """(config, seeds still to run) for every config of the experiments, each config once."""
    todo, seen = [], set()
    for exp in experiments:
        for cfg in exp.configs():
            if cfg in seen:
                continue
            seen.add(cfg)
            missing = missing_seeds(root, cfg, seeds)
            if missing:
                todo.append((cfg, missing))
    return todo


def run_config(
    root: Path, cfg: TrainConfig, seeds: list[int], progress=None, seed_batch: int | None = None
) -> dict[int, str]:
    """Train the seeds in batches of `seed_batch`, storing each batch as soon as it ends (a
    kill then loses at most the batch in flight)."""
    k = seed_batch or len(seeds)
    info, status = versions(), {}
    host = machine()
    # A batch killed mid-way resumes from its last checkpoint, with the same metrics.
    every = -(-CHECKPOINT_EVERY // cfg.num_envs) * cfg.num_envs  # at a round's end
    ckpt = Checkpointer(root / CHECKPOINTS / store.config_key(cfg), every)
    for i in range(0, len(seeds), k):
        batch = list(seeds[i : i + k])
        result = train(cfg.replace(seeds=tuple(batch)), progress, ckpt, resume=True)
        _say_kernel(result.kernel)
        solved = result.solved()
        for seed in batch:
            m = result.metrics[result.metrics.seed == seed].reset_index(drop=True)
            record = {
                "config": cfg.replace(seeds=(seed,)).to_dict(),
                "seed": seed,
                "status": result.status[seed],
                "episodes": len(m),
                "solved_episode": solved[seed],
                "env": result.spec.__dict__,
                "batch_wall_time_s": result.wall_time_s,
                "batch_seeds": batch,
                "versions": info,
                "machine": host,
                **({"kernel_build": result.kernel_build} if result.kernel_build else {}),
            }
            ev = result.evaluations
            if ev is not None:
                ev = ev[ev.seed == seed].reset_index(drop=True)
            store.write_run(root, cfg, seed, m, record, ev)
        status.update(result.status)
    return status


@lru_cache(maxsize=64)
def _say_kernel(text: str) -> None:
    """Which kernel trained (--kernel auto chooses), once per process and answer."""
    print(f"bcrl: kernel: {text}", file=sys.stderr)


MANIFEST = "reproduce.json"
SPECS = "specs"  # a store's copies of the spec files it was trained from


def figure_timings(root: Path, experiments: list[Experiment], seeds=None) -> dict[str, float]:
    """Training seconds per figure: the wall time of each finished seed batch, from its runs'
    records (a batch resumed from a checkpoint includes the time before it, so runs spread
    over several invocations count in full), summed over the figure's batches. Batches run
    side by side add up: with W workers the elapsed time is about this over W. A figure's
    batches are those of its configs on its seeds (a tuned one's tuning runs on the tuning
    seeds, its chosen and runner-up rates on `seeds`, the evaluation seeds; None: any seed);
    a batch two figures share counts for the first that lists it."""
    from bcrl.experiments.tuning import owned_runs

    out, seen = {}, set()
    for exp in experiments:
        total = 0.0
        for cfg, own in owned_runs(root, exp, seeds).items():
            key = store.config_key(cfg)
            for path in sorted((Path(root) / store.RUNS / key).glob("seed_*/run.json")):
                rec = files.read_json(path)
                batch = tuple(rec.get("batch_seeds", [rec["seed"]]))
                if (own is not None and rec["seed"] not in own) or (key, batch) in seen:
                    continue
                seen.add((key, batch))
                total += rec.get("batch_wall_time_s", 0.0)
        out[exp.name] = total
    return out


def write_manifest(root: Path, names: list[str], seeds, quick: bool) -> None:
    """What this store holds: which experiments, seeds and profile; `bcrl report` reads it.
    A store is either quick or full: mixing would mix episode budgets."""

    if (root / "sweep.json").is_file():  # the sweep's manifest (sweep.MANIFEST)
        raise ConfigError(
            f"{root} holds a sweep; reproduce into another `out` (a store holds one kind of "
            "experiment)"
        )
    path = root / MANIFEST
    old = files.read_json(path) if path.is_file() else None
    if old is not None and old["quick"] != quick:
        raise ConfigError(
            f"{root} holds a {'quick' if old['quick'] else 'full'} reproduction; "
            f"use another `out` for a {'quick' if quick else 'full'} one"
        )
    names = sorted(set(names) | set(old["experiments"] if old else []))
    seeds = sorted(set(seeds) | set(old["seeds"] if old else []))
    files.write_json(path, {"experiments": names, "seeds": seeds, "quick": quick})


class TrainTask:
    """The work of a task, picklable for other processes: train `seeds` of `cfg` into the
    store at `root` (`runner.run_config`), returning the seconds it took."""

    def __init__(self, root: Path, seed_batch: int | None):
        self.root, self.seed_batch = Path(root).resolve(), seed_batch

    def __call__(self, cfg: TrainConfig, seeds: list[int], progress=None) -> float:
        t = time.perf_counter()
        run_config(self.root, cfg, seeds, progress, self.seed_batch)
        return time.perf_counter() - t


def _seed_batches(todo, seed_batch: int | None) -> list[tuple[TrainConfig, list[int]]]:
    """(config, missing seeds) -> (config, one batch of them): the batches `run_config` would
    train one after the other, so a resumed batch finds its checkpoint."""
    tasks = []
    for cfg, missing in todo:
        k = seed_batch or len(missing)
        tasks += [(cfg, missing[j : j + k]) for j in range(0, len(missing), k)]
    return tasks


def reproduce(
    experiments: list[Experiment],
    root: Path,
    seeds,
    log: Callable[[str], None] = lambda s: print(s, file=sys.stderr),
    make_progress=None,
    options: ExecOptions | None = None,
    lock: bool = True,
) -> dict:
    """Run every missing (config, seed); returns a summary with wall times.

    Holds the store's lock (`files.StoreLock`) throughout unless the caller holds it
    (lock=False): a second writer on the same folder is refused.

    Tuned experiments (a `[tune]` table) first train their tuning runs on the tuning seeds,
    grid extensions included, then each arm at its chosen rate on `seeds`.

    workers > 1 trains that many seed batches at once in separate processes (a config's
    batches may run side by side, so a config with many seeds keeps every worker busy); the
    results are the same as with one worker. The processes are spawned,
    so a script calling this with workers > 1 needs an `if __name__ == "__main__":` guard.
    """
    if lock:
        with files.StoreLock(root):
            return reproduce(experiments, root, seeds, log, make_progress, options, lock=False)
    from bcrl.experiments import tuning

    root = Path(root)
    options = options or ExecOptions()
    tuned = [e for e in experiments if not e.resolved]
    for exp in tuned:
        assert exp.tune is not None  # unresolved: it has a [tune] table
        exp.tune.check_disjoint(seeds)
    files.remove_stale_temp_files(root)
    opts = dict(log=log, make_progress=make_progress, options=options)
    t0 = time.perf_counter()
    total: dict[str, Any] = {"runs": 0, "failures": {}}

    def add(summary):
        total["runs"] += summary["runs"]
        total["failures"].update(summary["failures"])

    for exp in tuned:  # panel by panel, so a cheap panel is evaluated before the next tunes
        for panel in exp.panels:
            arms = list(dict.fromkeys(r.config for r in panel.runs + panel.reference))
            tune = exp.tune_of(panel)
            assert tune is not None  # unresolved: it has a [tune] table
            while True:  # each pass trains what the store says is missing, extensions included
                todo, later = [], []
                for arm in arms:
                    t = tuning.tune_arm(root, arm, tune)
                    todo += [(c, list(m)) for c, m in t.missing]
                    if t.chosen is not None:
                        cfg = t.config()
                        if missing := missing_seeds(root, cfg, seeds):
                            todo.append((cfg, missing))
                        if (tie := tuning.runner_up_tie(t)) is not None:
                            # a near-tie: the verdict is also given at the runner-up
                            cfg = tuning.with_lr(t.arm, tie)
                            if missing := missing_seeds(root, cfg, seeds):
                                later.append((cfg, missing))
                todo += later  # the chosen configs first: the panel's verdicts come first
                todo = [(c, m) for c, m in todo if store.config_key(c) not in total["failures"]]
                if not todo:
                    break
                log(f"bcrl reproduce: {exp.name} panel {panel.id}: {len(todo)} configs")
                add(_execute(todo, root, **opts))
    resolved = []
    for exp in tuned:
        r = tuning.resolve(exp, tuning.tune_experiment(root, exp))
        if r is None:
            log(f"bcrl reproduce: {exp.name}: tuning unfinished (failed configs); not evaluated")
        else:
            resolved.append(r)
    plain = [e for e in experiments if e.resolved] + resolved
    add(_execute(plan(plain, root, seeds), root, **opts))
    total["wall_time_s"] = time.perf_counter() - t0
    return total


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


def _execute(todo, root, log, make_progress, options: ExecOptions) -> dict:
    """Train (config, missing seeds) tasks; a config that raises is recorded, the rest go on."""
    total = sum(len(s) for _, s in todo)
    log(
        f"bcrl reproduce: {len(todo)} configs, {total} runs to do in {root}"
        + (f" with {options.workers} workers" if options.workers > 1 else "")
    )
    done, ended, t0 = 0, 0, time.perf_counter()  # runs trained; tasks ended (in that order)
    failures: dict[str, str] = {}
    executor = executors.make(options, make_progress)
    # parallel executors take one task per seed batch, the serial one a config at a time
    tasks = (
        todo if isinstance(executor, executors.Serial) else _seed_batches(todo, options.seed_batch)
    )

    def finished(i, cfg, missing, seconds):
        nonlocal done, ended
        ended += 1
        key = store.config_key(cfg)
        if key not in failures:  # another batch of the config may have failed
            (root / store.RUNS / key / "failed.json").unlink(missing_ok=True)
        done += len(missing)
        left = ""
        if done < total:  # the runs so far, at their mean pace over the elapsed time
            eta = (time.perf_counter() - t0) / done * (total - done)
            left = f"; about {_duration(eta)} left for this step's {total - done} runs"
        log(f"[{ended}/{len(tasks)}] {key} x{len(missing)}: {seconds:.1f}s{left}")

    def failed(i, cfg, error: BaseException):
        # Recorded beside the runs but not as run.json: a later call retries it.
        nonlocal ended
        ended += 1
        key = store.config_key(cfg)
        failures[key] = f"{type(error).__name__}: {error}"
        files.write_json(
            root / store.RUNS / key / "failed.json",
            {"config": cfg.to_dict(), "error": failures[key]},
        )
        log(f"[{ended}/{len(tasks)}] {key}: FAILED ({failures[key]})")

    executor.run(tasks, TrainTask(root, options.seed_batch), finished, failed)
    return {"runs": done, "failures": failures}


def log_as(command: str) -> Callable[[str], None]:
    """The runner's progress lines under the command that runs it (it says 'bcrl reproduce')."""

    def log(line: str) -> None:
        print(line.replace("bcrl reproduce:", f"{command}:", 1), file=sys.stderr)

    return log
