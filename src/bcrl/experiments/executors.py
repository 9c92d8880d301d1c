"""Where training tasks run: one interface, three executors (this process, a pool of local
processes, a Ray cluster).

A task is (config, seeds); `work(cfg, seeds, progress)` trains it and returns its seconds.
`run(tasks, work, done, failed)` calls done(i, cfg, seeds, seconds) or failed(i, cfg, error)
once per task (i counts from 1); one failed task never stops the others.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import socket
import threading
import time
import warnings
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from typing import Protocol

from bcrl.config import ExecOptions, TrainConfig, seeds_text
from bcrl.errors import ConfigError
from bcrl.io import store

Task = tuple[TrainConfig, list[int]]
Done = Callable[[int, TrainConfig, list[int], float], None]
Failed = Callable[[int, TrainConfig, BaseException], None]

# One XLA thread per worker: the workers already use every core.
ONE_THREAD = "--xla_cpu_multi_thread_eigen=false"


class Executor(Protocol):
    def run(self, tasks: Sequence[Task], work: Callable, done: Done, failed: Failed) -> None: ...


class Serial:
    """One task after another in this process, each with its own progress bar."""

    def __init__(self, make_progress=None):
        self.make_progress = make_progress

    def run(self, tasks, work, done, failed) -> None:
        for i, (cfg, seeds) in enumerate(tasks, 1):
            label = f"[{i}/{len(tasks)}] {store.config_key(cfg)} x{len(seeds)}"
            bar = None
            if self.make_progress:  # (label, total), and the unit "step" under a step budget
                steps = cfg.total_steps
                bar = (
                    self.make_progress(label, steps, "step")
                    if steps
                    else self.make_progress(label, cfg.episodes)
                )
            progress, close = bar if bar else (None, None)
            try:
                seconds = work(cfg, seeds, progress)
            except Exception as e:  # noqa: BLE001 - one failed config must not stop the rest
                failed(i, cfg, e)
                continue
            finally:
                if close:
                    close()
            done(i, cfg, seeds, seconds)


def _die_with_parent(parent: int) -> None:
    """A worker whose parent is killed (even kill -9) is killed too, not left training
    (Linux's PR_SET_PDEATHSIG; elsewhere a no-op)."""

    try:
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # 1: PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


_PROGRESS = None  # a worker's end of the pool's progress queue (None: nobody watches)
PROGRESS_EVERY_S = 0.5  # the most often a worker reports a task's progress


def _init_worker(parent: int, progress=None) -> None:
    global _PROGRESS
    _PROGRESS = progress
    _die_with_parent(parent)
    # Ctrl-C reaches the whole process group: the parent alone handles it (and stops the
    # workers), so a worker does not take it as its task's error and start the next task.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") + " " + ONE_THREAD).strip()
    os.environ.setdefault("BCRL_FUSED_THREADS", "1")  # the fused kernel too: a core per worker


def _reporting(work, i: int, cfg, seeds):
    """`work` in a worker, its progress sent to the parent at most every PROGRESS_EVERY_S."""
    queue, last = _PROGRESS, [0.0]
    if queue is None:
        return work(cfg, seeds)

    def progress(done, total, ma):
        now = time.monotonic()
        if now - last[0] >= PROGRESS_EVERY_S or done >= total:
            last[0] = now
            queue.put((i, done, total, ma))

    return work(cfg, seeds, progress)


def _show(queue, make_progress, labels: dict) -> None:
    """The parent's reader of the workers' progress: a bar per task in flight (make_progress's),
    closed when its task ends ((i, None)); None ends the reader."""
    bars: dict[int, tuple] = {}
    while (msg := queue.get()) is not None:
        i, done, *rest = msg
        if done is None:
            if i in bars and bars[i][1]:
                bars.pop(i)[1]()
            continue
        if i not in bars:
            label, cfg = labels[i]
            steps = cfg.total_steps
            bars[i] = (
                make_progress(label, steps, "step") if steps else make_progress(label, cfg.episodes)
            )
        bars[i][0](done, *rest)
    for _, close in bars.values():
        if close:
            close()


class Processes:
    """`workers` spawned local processes, one task each at a time (JAX does not survive
    fork). With `make_progress`, each task in flight shows its bar as it trains (the workers
    send their progress to this process)."""

    def __init__(self, workers: int, make_progress=None):
        self.workers, self.make_progress = workers, make_progress

    def run(self, tasks, work, done, failed) -> None:
        ctx = multiprocessing.get_context("spawn")
        queue = ctx.Queue() if self.make_progress else None
        pool = ProcessPoolExecutor(
            self.workers, mp_context=ctx, initializer=_init_worker, initargs=(os.getpid(), queue)
        )
        reader = None
        if queue is not None:
            labels = {
                i: (f"{store.config_key(cfg)} {seeds_text(seeds)}", cfg)
                for i, (cfg, seeds) in enumerate(tasks, 1)
            }
            reader = threading.Thread(target=_show, args=(queue, self.make_progress, labels))
            reader.start()
        try:
            futures = {
                pool.submit(_reporting, work, i, cfg, seeds): (i, cfg, seeds)
                for i, (cfg, seeds) in enumerate(tasks, 1)
            }
            for f in as_completed(futures):
                i, cfg, seeds = futures[f]
                if queue is not None:
                    queue.put((i, None))  # its bar closes before the task's line is printed
                try:
                    done(i, cfg, seeds, f.result())
                except Exception as e:  # noqa: BLE001 - one failed config must not stop the rest
                    failed(i, cfg, e)
        except KeyboardInterrupt:
            # the pool's workers are this process's only multiprocessing children (Python 3.14's
            # terminate_workers() says this directly); finished runs are stored, the batches in
            # flight resume later
            for p in multiprocessing.active_children():
                p.terminate()
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        finally:
            if queue is not None and reader is not None:
                queue.put(None)
                reader.join()
        pool.shutdown()


class Ray:
    """One Ray task per task, retried by Ray if its worker dies (it resumes from its
    checkpoints; finished seeds are never redone). On a cluster, the store must be on a
    filesystem every node sees."""

    def __init__(self, workers: int, address: str | None = None):
        self.workers, self.address = workers, address

    def run(self, tasks, work, done, failed) -> None:
        import ray

        env = {"XLA_FLAGS": ONE_THREAD, "BCRL_FUSED_THREADS": "1"}
        started = not ray.is_initialized()
        if started:
            check_reachable(self.address)

            # JAX warns at every os.fork of a process that imported it; Ray's forks exec its
            # own workers at once (they start fresh), so the deadlock warned of cannot occur
            warnings.filterwarnings("ignore", "os.fork\\(\\) was called", RuntimeWarning)
            ray.init(
                address=self.address,
                num_cpus=None if self.address else self.workers,
                include_dashboard=False,
                log_to_driver=False,
                runtime_env={"env_vars": env},
            )
        try:
            remote = ray.remote(num_cpus=1, max_retries=3)(_call)
            refs = {
                remote.remote(work, cfg, seeds): (i, cfg, seeds)
                for i, (cfg, seeds) in enumerate(tasks, 1)
            }
            pending = list(refs)
            while pending:
                ready, pending = ray.wait(pending, num_returns=1)
                for ref in ready:
                    i, cfg, seeds = refs[ref]
                    try:
                        done(i, cfg, seeds, ray.get(ref))
                    except Exception as e:  # noqa: BLE001 - one failed config must not stop the rest
                        failed(i, cfg, e)
        finally:
            if started:
                ray.shutdown()


def _call(work, cfg, seeds):
    return work(cfg, seeds)


def make(options: ExecOptions, make_progress=None) -> Executor:
    """The executor for a backend ('local' or 'ray') and a worker count."""
    if options.backend == "ray":
        return Ray(options.workers, options.address)
    if options.workers > 1:
        return Processes(options.workers, make_progress)
    return Serial(make_progress)


def check_reachable(address: str | None, timeout_s: float = 5.0) -> None:
    """A Ray address given as host:port must answer within `timeout_s`: ray.init retries a
    dead one for minutes without a word. ('auto' and ray:// addresses are Ray's to find.)"""

    if not address or address == "auto" or "://" in address:
        return
    host, sep, port = address.rpartition(":")
    if not sep or not port.isascii() or not port.isdigit():
        raise ConfigError(f"`address` {address!r}: write host:port, auto, or a ray:// URL")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout_s):
            pass
    except OSError as e:
        raise ConfigError(
            f"no Ray cluster answers at {address} ({e.strerror or type(e).__name__} within "
            f"{timeout_s:g} s); start one with `ray start --head` or use `address` auto"
        ) from None
