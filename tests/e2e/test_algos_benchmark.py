"""The peer benchmark (`benchmarks.algos`, #46): its arms are valid configs, its gates read the
numbers they name, its bcrl side runs, and the docs table is its committed results file."""

import json
from pathlib import Path

import numpy as np
import pytest
from benchmarks import algos

ROOT = Path(__file__).resolve().parents[2]


def test_every_bcrl_arm_is_a_valid_config_at_the_shared_settings():
    from bcrl import TrainConfig

    for algo in algos.ALGOS:
        arms = [j for j in algos.jobs(algo, "returns") if j["framework"] == "bcrl"]
        assert arms, algo
        for job in arms:
            cfg = TrainConfig(**job["kwargs"], total_steps=job["steps"], episodes=job["steps"])
            assert cfg.algo.startswith(algo)  # dqn-ebu is a dqn arm
            assert job["seeds"] == list(range(10))


def _speed(loop, loop10, whole):
    def s(x):
        return {"median": x, "min": x, "max": x}

    return {"loop": s(loop), "loop10": s(loop10), "whole_s": s(whole), "steps": 1}


def test_gates_say_met_or_not_from_the_numbers():
    out = {
        "speed": {
            "ppo": {
                "bcrl forward": _speed(60.0, 100.0, 5.0),
                "bcrl backward": _speed(40.0, 100.0, 5.0),
                "rejax": _speed(100.0, 300.0, 4.0),
                "sb3": _speed(5.0, 5.0, 30.0),
            }
        },
        "returns": {
            "ppo": {
                "bcrl forward": {"iqm": 400.0, "ci": [350.0, 450.0]},
                "bcrl backward": {"iqm": 100.0, "ci": [50.0, 150.0]},
                "rejax": {"iqm": 420.0, "ci": [400.0, 440.0]},
            }
        },
    }
    lines = algos.gates(out)
    said = {line.split(": ", 1)[1].rsplit(" (", 1)[0]: line.rsplit(": ", 1)[1] for line in lines}
    assert said["training loop 0.60x rejax's"] == "met"
    assert said["10 seeds 0.33x rejax's vmapped rate"] == "**not met**"
    assert said["whole process 5.0 s, rejax 4.0 s"] == "**not met**"
    assert said["training loop 12.0x SB3's"] == "met"
    assert any(line.startswith("PPO: backward costs 1.50x") and "not met" in line for line in lines)
    verdicts = [line for line in lines if " vs rejax: " in line]
    assert "within noise: met" in verdicts[0] and "behind: **not met**" in verdicts[1]


@pytest.mark.slow
def test_the_bcrl_side_trains_and_evaluates_each_seed(monkeypatch):
    job = next(j for j in algos.jobs("ppo", "returns") if j["arm"] == "bcrl backward")
    job.update(steps=400, seeds=[0, 1], eval_episodes=2, t0=0.0)
    out = algos.bcrl_job(job)
    assert len(out["returns"]) == 2 and all(r > 0 for r in out["returns"])
    assert all(s >= 400 for s in out["steps"])  # the round that reaches the budget ends it


def test_the_peer_table_in_docs_is_its_results_file():
    results = json.loads((ROOT / "benchmarks" / "algos.json").read_text())
    doc = (ROOT / "docs" / "benchmarks.md").read_text().split("## History")[0]
    assert "\n".join(algos.markdown_table(results)) in doc
    assert "\n".join(f"- {g}" for g in algos.gates(results)) in doc


def test_the_algorithms_guide_says_what_each_was_checked_against():
    results = json.loads((ROOT / "benchmarks" / "algos.json").read_text())
    guide = (ROOT / "docs" / "guide" / "algorithms.md").read_text()
    lines = algos.guide_section(results)
    assert len([line for line in lines if line.startswith("- **`")]) == 4
    assert "\n".join(lines) in guide


def test_the_padding_count_by_hand():
    from benchmarks.padding import real_fractions

    # seed 1 plays a second round; seed 0 has spent its budget and plays none beside it
    by_seed = {0: np.array([[10, 20]]), 1: np.array([[30, 5], [4, 4]])}
    f = real_fractions(by_seed, [[0, 1]], k=8)
    real = 10 + 20 + 30 + 5 + 4 + 4
    assert f["real_steps"] == real
    assert f["rollout"] == real / (2 * 2 * (30 + 4))  # lanes x envs x the longest of a round
    assert f["update"] == real / (2 * 2 * 8 * (4 + 1))  # ... x K x its most chunks (4, 1)


def test_the_padding_shares_in_docs_are_its_results_file():
    from benchmarks import padding

    out = json.loads((ROOT / "benchmarks" / "padding.json").read_text())
    doc = (ROOT / "docs" / "benchmarks.md").read_text().split("## History")[0]
    for algo in padding.SETTINGS:
        quoted = ", ".join(padding.share(out[algo][label]) for label in padding.BATCHES)
        assert quoted in " ".join(doc.split()), algo
