"""The benchmark entry point runs at a tiny size, so it cannot rot. It checks that the table is
produced and that both contenders compute the same math; never the speed."""

import json

import pytest

pytest.importorskip("torch")

from benchmarks import roofline, run  # noqa: E402


@pytest.mark.slow
def test_tiny_benchmark_produces_the_table_and_same_math(tmp_path, capsys):
    out = tmp_path / "bench.json"
    results = run.main(["--size", "tiny", "--repeats", "1", "--skip", "memory", "--out", str(out)])
    assert json.loads(out.read_text()) == json.loads(json.dumps(results))
    sections = {r["section"] for r in results["rows"]}
    assert len(sections) == 4 and all(r["median"] > 0 for r in results["rows"])
    check = results["check"]
    assert check["returns_max_abs_diff"] < 1e-4
    # same init, same episode, backward per-step Adam: the same parameters to float rounding,
    # while the update itself moved them by far more
    assert check["params_max_abs_diff_after_episode"] < 1e-4 < check["params_max_abs_change"]
    assert "vs torch" in capsys.readouterr().out


def test_a_whole_process_run_on_another_kernel_than_asked_is_refused(monkeypatch):
    """The whole-process contender `kernel auto` must have trained on the fused kernel: a run
    that fell back to the JAX path would be timed under the wrong name."""
    from benchmarks import startup

    said = {"kernel": "jax (the fused kernel needs a C++ compiler (g++ or $CXX); none found)"}
    monkeypatch.setattr(startup, "bcrl_process", lambda *a: {**said, "steps_per_s": 1.0})
    with pytest.raises(RuntimeError, match="expected kernel 'fused', the run said 'jax"):
        run.whole_process(2, 3, {})()
    said["kernel"] = "jax"
    assert run.whole_process(2, 3, {}, "--kernel", "jax")() == 1.0


def test_roofline_counts_by_hand():
    params, macs = roofline.mlp_sizes(4, (128, 128), 2)
    assert params == 4 * 128 + 128 + 128 * 128 + 128 + 128 * 2 + 2
    assert macs == 4 * 128 + 128 * 128 + 128 * 2
    cost = roofline.update_cost()
    assert cost["parameters"] == params + roofline.mlp_sizes(4, (128, 128), 1)[0]


def test_floor_sums_steps_and_size_weighted_updates_of_a_store(tmp_path):
    from benchmarks import floor

    import bcrl
    from bcrl.experiments import runner
    from bcrl.io import store

    small = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=4, hidden=(128, 128))
    wide = small.replace(hidden=(256, 256, 256), granularity="chunk:4")
    for cfg in (small, wide):
        runner.run_config(tmp_path, cfg, [0, 1])
    t = floor.store_totals(tmp_path)["gymnax:CartPole-v1"]
    ms = {c: [store.read_metrics(tmp_path, c, s) for s in (0, 1)] for c in (small, wide)}
    weight = (
        roofline.update_cost(hidden=(256, 256, 256))["parameters"]
        / roofline.update_cost()["parameters"]
    )
    assert t["runs"] == 4
    assert t["steps"] == sum(int(m["length"].sum()) for v in ms.values() for m in v)
    want = sum(m["updates"].sum() for m in ms[small]) + weight * sum(
        m["updates"].sum() for m in ms[wide]
    )
    assert t["updates"] == pytest.approx(want) and weight > 7
    # one batch of seeds 0-1 per config, its wall time counted once
    walls = {c: store.run_status(tmp_path, c, 0)["batch_wall_time_s"] for c in (small, wide)}
    assert sorted(t["batches"].values()) == sorted(walls.values()) and len(t["batches"]) == 2


def test_the_current_table_in_docs_is_the_committed_results_file():
    """docs/benchmarks.md opens with the table `benchmarks.run` makes of results.json: a number
    there that the results file does not hold fails here."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "results.json").read_text())
    doc = (root / "docs" / "benchmarks.md").read_text()
    table = "\n".join(run.markdown_table(results))
    assert table in doc.split("## History")[0], "regenerate the table from results.json"
    # the contenders the fused-kernel issue asks for are all in it
    contenders = {r["contender"] for r in results["rows"]}
    assert {
        "bcrl gymnax, fused kernel",
        "env only (random actions, no policy)",
        "bcrl train (kernel auto: fused)",  # the whole-process section
        "pytorch + gymnasium, 10 seeds one after another",
    } <= contenders


@pytest.mark.parametrize("name", ["lunar_threads", "lunar_split", "lunar_rerun"])
def test_each_lunarlander_table_in_docs_is_its_results_file(name):
    """Each LunarLander-only measurement in docs/benchmarks.md (the thread split, the state
    split, the rerun) is the table `benchmarks.run` makes of its results file."""
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / f"{name}.json").read_text())
    doc = (root / "docs" / "benchmarks.md").read_text()
    assert "\n".join(run.markdown_table(results)) in doc


def test_the_a2c_kernel_table_in_docs_is_its_results_file():
    from pathlib import Path

    from benchmarks import fused_step

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "fused_step_a2c.json").read_text())
    assert results["algo"] == "a2c" and results["options"] == {"n_steps": 1}
    doc = (root / "docs" / "benchmarks.md").read_text()
    assert "\n".join(fused_step.markdown_table(results)) in doc.split("## History")[0]


def test_the_kernel_build_table_in_docs_is_its_results_file():
    from pathlib import Path

    from benchmarks import kernel_build

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "kernel_build.json").read_text())
    assert results["builds"]["portable"]["record"]["build"] == "portable"
    assert results["builds"]["native"]["record"]["march"] == "native"
    doc = (root / "docs" / "benchmarks.md").read_text()
    assert "\n".join(kernel_build.markdown_table(results)) in doc.split("## History")[0]
    ratio = results["portable_over_native"]
    assert f"({min(ratio.values()):.2f}-{max(ratio.values()):.2f}x it here" in doc


def test_the_aa_table_in_the_tuning_guide_is_its_results_file():
    from pathlib import Path

    from benchmarks import aa_false_positives

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "aa_false_positives.json").read_text())
    doc = (root / "docs" / "guide" / "tuning.md").read_text()
    assert "\n".join(aa_false_positives.markdown_table(results)) in doc
    assert results["halves_n5"]["comparisons"] >= 100


def test_the_onnx_export_table_is_its_results_file():
    from pathlib import Path

    from benchmarks import onnx_export

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "onnx_export.json").read_text())
    doc = (root / "docs" / "benchmarks.md").read_text()
    assert "\n".join(onnx_export.markdown_table(results)) in doc
    assert set(results["networks"]) == set(onnx_export.NETWORKS)


def test_the_host_envs_table_is_its_results_file_and_the_default_is_the_winner():
    """The docs table is the results file; where the workers lose on every measured env, the
    default (`env_workers` 0) is in-process, as the issue asks: chosen only where it wins."""
    from pathlib import Path

    from benchmarks import host_envs

    from bcrl.config import TrainConfig

    root = Path(__file__).resolve().parents[2]
    results = json.loads((root / "benchmarks" / "host_envs.json").read_text())
    doc = (root / "docs" / "benchmarks.md").read_text()
    assert "\n".join(host_envs.markdown_table(results)) in doc
    assert set(results["env_steps_per_s"]) == set(host_envs.ENVS)
    real = {e: w for e, w in host_envs.winners(results).items() if not e.startswith("bench/")}
    if set(real.values()) == {"this process"}:
        assert TrainConfig().env_workers == 0
