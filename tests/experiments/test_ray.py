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


TWO_NODES = SPEC.replace('name = "ray-small"', 'name = "ray-two-nodes"').replace(
    'order = ["forward", "backward"]', 'order = ["forward", "backward"]\nlr = [1e-4, 3e-4]'
)


@pytest.mark.slow
@pytest.mark.filterwarnings("ignore:os.fork")  # the cluster's node processes exec at once
def test_a_two_node_cluster_loses_its_second_node_mid_sweep_and_the_store_completes(tmp_path):
    """A real Ray cluster on this machine (a head node and a second node, each its own raylet
    and object store, as `ray start --head` and `ray start --address` make them), a sweep
    through `--address`, the second node killed while it trains: its tasks are retried on the
    head and the store equals the local backend's."""
    from ray.cluster_utils import Cluster

    spec = tmp_path / "s.toml"
    spec.write_text(TWO_NODES)
    exp, seeds = sweep.load(spec)
    runner.reproduce([exp], tmp_path / "local", seeds, log=lambda s: None)
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    try:
        second = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        out = tmp_path / "ray"
        finished_then: list[int] = []

        def kill_second_node():
            deadline = time.time() + 120
            while time.time() < deadline and not list(out.glob("runs/*/seed_*/run.json")):
                time.sleep(0.05)  # the first task's runs are in: both nodes are training
            finished_then.append(len(list(out.glob("runs/*/seed_*/run.json"))))
            cluster.remove_node(second, allow_graceful=False)

        killer = threading.Thread(target=kill_second_node)
        killer.start()
        summary = runner.reproduce(
            [exp],
            out,
            seeds,
            log=lambda s: None,
            options=ExecOptions(workers=2, backend="ray", address=cluster.address),
        )
        killer.join()
    finally:
        cluster.shutdown()
    total = len(exp.configs()) * len(seeds)
    assert finished_then and 0 < finished_then[0] < total  # killed while the sweep ran
    assert summary["failures"] == {} and summary["runs"] == total
    for cfg in exp.configs():
        for s in seeds:
            a = store.read_metrics(tmp_path / "local", cfg, s).drop(columns="wall_time_s")
            b = store.read_metrics(out, cfg, s).drop(columns="wall_time_s")
            assert a.equals(b)
