"""The Ray backend: a local cluster started by the test gives the local backend's metrics, and
a task whose worker process dies is retried and completes."""

import os
import threading
import time
import warnings
from pathlib import Path

import pytest

from bcrl.config import ExecOptions

pytest.importorskip("ray")

from bcrl.experiments import runner, sweep  # noqa: E402
from bcrl.io import store  # noqa: E402

SPEC = """
name = "ray-small"
seeds = 2
[base]
env = "gymnax:CartPole-v1"
episodes = 400
hidden = [8]
[grid]
order = ["forward", "backward"]
"""


def _kill_a_busy_worker(deadline: float) -> bool:
    """SIGKILL one Ray worker while it runs a training task (its process title names the
    task), as a lost machine would end it."""
    import signal

    while time.time() < deadline:
        for proc in Path("/proc").iterdir():
            try:
                title = (proc / "cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if title.startswith("ray::_call"):
                os.kill(int(proc.name), signal.SIGKILL)
                return True
        time.sleep(0.05)
    return False


@pytest.mark.slow
def test_ray_backend_gives_the_local_metrics_and_survives_a_dying_worker(tmp_path):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    exp, seeds = sweep.load(spec)
    runner.reproduce([exp], tmp_path / "local", seeds, log=lambda s: None)
    killed: list[bool] = []
    killer = threading.Thread(target=lambda: killed.append(_kill_a_busy_worker(time.time() + 120)))
    killer.start()
    with warnings.catch_warnings(record=True) as seen:
        warnings.simplefilter("always")
        summary = runner.reproduce(
            [exp],
            tmp_path / "ray",
            seeds,
            log=lambda s: None,
            options=ExecOptions(workers=2, backend="ray"),
        )
    killer.join()
    # JAX's 'os.fork() was called' warnings are noise under Ray (it execs its workers): #25
    assert not [w for w in seen if "os.fork" in str(w.message)]
    assert killed == [True]  # one worker died mid-task ...
    assert summary["failures"] == {} and summary["runs"] == 4  # ... and Ray retried it
    for cfg in exp.configs():
        for s in seeds:
            a = store.read_metrics(tmp_path / "local", cfg, s).drop(columns="wall_time_s")
            b = store.read_metrics(tmp_path / "ray", cfg, s).drop(columns="wall_time_s")
            assert a.equals(b)
