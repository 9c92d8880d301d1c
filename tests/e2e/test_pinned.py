"""Behaviour pinned against the committed stores, so a refactor cannot silently change it.

1. Every stored run keeps its store key: the folder name is recomputed from the config its
   run.json holds. A renamed field, a changed default or a new field outside ADDED_FIELDS
   would rename runs already on disk (a finished run would then be trained again).
2. Stored runs of each algorithm replay: their first episodes, trained again from today's
   code, give the stored metrics (the runs were trained as seed batches of 5 or 10; float32
   reductions may differ in the last bits, hence rtol 1e-5).
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bcrl import TrainConfig
from bcrl.io.store import config_key

DOCS = Path(__file__).resolve().parents[2] / "docs"
RUN_DIRS = sorted(p for p in DOCS.glob("*/runs/*") if any(p.glob("seed_*/run.json")))


def _stored_config(run_dir: Path) -> dict:
    record = next(iter(sorted(run_dir.glob("seed_*/run.json"))))
    return json.loads(record.read_text())["config"]


def test_the_committed_stores_hold_runs():
    assert len(RUN_DIRS) >= 150, "the pinned test needs the committed stores"


@pytest.mark.parametrize("run_dir", RUN_DIRS, ids=lambda p: f"{p.parts[-3]}/{p.name}")
def test_every_stored_run_keeps_its_store_key(run_dir):
    cfg = TrainConfig.from_dict(_stored_config(run_dir))
    assert config_key(cfg) == run_dir.name


# (store, run folder, episodes replayed): one run of each algorithm and both backends
REPLAYED = [
    ("reproduction", "cartpole-reinforce-backward-step-lr0.0001-b335365f42", 12),
    ("beyond", "cartpole-a2c-backward-step-lr0.0001-ae577b5008", 12),
    ("beyond", "cartpole-ppo-backward-chunk16-lr0.001-5d296ed8b9", 12),
    ("beyond", "cartpole-dqn-ebu-backward-chunk32-lr0.001-cbbf3494dc", 14),
    ("beyond", "cartpole-dqn-forward-chunk32-lr0.001-e783697bc2", 14),
    ("mechanism", "cartpole-reinforce-baseline-backward-step-lr0.0001-2cae0075b5", 12),
]
COLUMNS = ["return", "length", "policy_loss", "value_loss", "updates", "policy_grad_norm"]


def _replay(store: str, folder: str, episodes: int):
    from bcrl import train

    run_dir = DOCS / store / "runs" / folder
    seed = min(int(p.parent.name.removeprefix("seed_")) for p in run_dir.glob("seed_*/run.json"))
    cfg = TrainConfig.from_dict(_stored_config(run_dir))
    stored = pd.read_parquet(run_dir / f"seed_{seed}" / "metrics.parquet")
    result = train(cfg.replace(seeds=(seed,), episodes=episodes, eval_every=0))
    fresh = result.metrics
    for col in COLUMNS:
        if col not in stored.columns:
            continue
        np.testing.assert_allclose(
            fresh[col].to_numpy(np.float64),
            stored[col].to_numpy(np.float64)[:episodes],
            rtol=1e-5,
            atol=1e-6,
            err_msg=f"{folder}: column {col}",
        )


@pytest.mark.parametrize("store,folder,episodes", REPLAYED, ids=lambda v: str(v)[:40])
def test_stored_runs_replay_from_todays_code(store, folder, episodes):
    _replay(store, folder, episodes)


@pytest.mark.slow
def test_a_stored_gymnasium_lunarlander_run_replays():
    folder = next(
        p.name
        for p in RUN_DIRS
        if p.parts[-3] == "reproduction"
        and p.name.startswith("lunarlander-reinforce-baseline-backward-step")
    )
    _replay("reproduction", folder, 3)
