"""The README's main job prints what the reproduction store's runs give (#20): its configs and
seeds are those of fig2-tuned's panel (b) at the chosen rates (the standard update at its
chosen 1e-3), so the printed block is re-derived here from the stored runs through the code
`bcrl compare` prints with (`comparison.plan` and `comparison.read`), without training."""

import re
from pathlib import Path

from bcrl.cli import _rates
from bcrl.config import TrainConfig, parse_seeds
from bcrl.experiments import comparison

ROOT = Path(__file__).resolve().parents[1]


def _main_job():
    readme = (ROOT / "README.md").read_text()
    command = next(x for x in readme.splitlines() if "bcrl compare" in x and "pip install" in x)
    block = readme.split(command, 1)[1].split("```\n", 2)[2].split("```")[0]
    return command, block.rstrip("\n").splitlines()


def _printed(command: str) -> list[str]:
    args = command.split("bcrl compare ", 1)[1].split()
    opt = dict(zip(args[::2], args[1::2], strict=True))
    cfg = TrainConfig(
        env=opt["--env"],
        algo=opt["--algo"],
        episodes=int(opt["--episodes"]),
        seeds=parse_seeds(opt["--seeds"]),
    )
    exp, _ = comparison.plan(
        cfg,
        opt["--orders"].split(","),
        lr=_rates(opt["--lr"]),
        reference_lr=float(opt["--reference-lr"]),
    )
    got = comparison.read(ROOT / "docs/reproduction", exp, list(cfg.seeds))
    lines = [x for x in got.lines if not x.startswith("wall: ")]
    while lines and not lines[0]:  # the blank line after the progress lines
        lines.pop(0)
    return lines


def test_the_readme_main_job_block_is_what_its_runs_print():
    command, block = _main_job()
    assert _printed(command) == block


def test_the_block_is_found_and_has_the_three_way_verdicts():
    _, block = _main_job()
    assert any(line.lstrip().startswith("solved (MA100") for line in block)
    for other in ("forward", "random", "one step per episode"):
        assert any(re.search(rf"backward - {other}: .*: ", line) for line in block), other
