"""The README's main job prints what the reproduction store's runs give (#20): its configs and
seeds are those of fig2-tuned's panel (b) at the chosen rates, so the printed block is
re-derived here from the stored runs through the same summary code, without training."""

import re
import types
from pathlib import Path

import pandas as pd

from bcrl.analysis import summary
from bcrl.config import TrainConfig
from bcrl.io import store

ROOT = Path(__file__).resolve().parents[1]


def _main_job():
    readme = (ROOT / "README.md").read_text()
    command = next(x for x in readme.splitlines() if "bcrl compare" in x and "pip install" in x)
    block = readme.split(command, 1)[1].split("```\n", 2)[2].split("```")[0]
    return command, block.rstrip("\n").splitlines()


def test_the_readme_main_job_block_is_what_its_runs_print():
    command, block = _main_job()
    args = command.split("bcrl compare ", 1)[1].split()
    opt = dict(zip(args[::2], args[1::2], strict=True))
    rates = dict(part.split("=") for part in opt["--lr"].split(","))
    lo, hi = map(int, opt["--seeds"].split("-"))
    results = {}
    for order in opt["--orders"].split(","):
        cfg = TrainConfig(
            env=opt["--env"],
            algo=opt["--algo"],
            order=order,
            lr=float(rates[order]),
            episodes=int(opt["--episodes"]),
        )
        frames = []
        for seed in range(lo, hi + 1):
            got = store.read_run(ROOT / "docs/reproduction", cfg, seed)
            assert got is not None, f"the store lacks {order} seed {seed}"
            frames.append(got[1].assign(seed=seed))
        results[order] = types.SimpleNamespace(
            metrics=pd.concat(frames),
            spec=types.SimpleNamespace(solve_threshold=475.0),
            config=cfg,
        )
    assert summary.lines(results) == block


def test_the_block_is_found_and_has_a_verdict():
    _, block = _main_job()
    assert block[0].lstrip().startswith("solved (MA100")
    assert any(re.search(r"backward - forward: .*\(clear\)", line) for line in block)
