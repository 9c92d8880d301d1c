"""The Ray backend: a local cluster started by the test gives the local backend's metrics, and
a task whose worker process dies is retried and completes."""

import pytest

pytest.importorskip("ray")

from bcrl.experiments import executors, runner, sweep  # noqa: E402
from bcrl.io import store  # noqa: E402

SPEC = """
name = "ray-small"
seeds = 2
[base]
env = "gymnax:CartPole-v1"
episodes = 8
hidden = [8]
[grid]
order = ["forward", "backward"]
"""


@pytest.mark.slow
def test_ray_backend_gives_the_local_metrics_and_survives_a_dying_worker(tmp_path, monkeypatch):
    spec = tmp_path / "s.toml"
    spec.write_text(SPEC)
    exp, seeds = sweep.load(spec)
    runner.reproduce([exp], tmp_path / "local", seeds, log=lambda s: None)
    marker = tmp_path / "crashed-once"
    monkeypatch.setenv(executors.CRASH_ONCE_ENV, str(marker))
    summary = runner.reproduce(
        [exp], tmp_path / "ray", seeds, log=lambda s: None, backend="ray", workers=2
    )
    assert marker.exists()  # one worker died mid-task ...
    assert summary["failures"] == {} and summary["runs"] == 4  # ... and Ray retried it
    for cfg in exp.configs():
        for s in seeds:
            a = store.read_metrics(tmp_path / "local", cfg, s).drop(columns="wall_time_s")
            b = store.read_metrics(tmp_path / "ray", cfg, s).drop(columns="wall_time_s")
            assert a.equals(b)
