"""The README's main job prints what its committed store (docs/demo) holds: the printed block
is re-derived from the stored runs through the code `bcrl compare` prints with
(`comparison.plan` and `comparison_report.read`), without training. Its configs and seeds are those
of fig2-tuned's panel (b) at the chosen rates (the standard update at its chosen 1e-3); the
JAX-path figure the README quotes beside it is re-derived from the reproduction store."""

import re
from pathlib import Path

from bcrl.analysis import comparison_report
from bcrl.cli import _rates
from bcrl.config import TrainConfig, parse_seeds
from bcrl.experiments import comparison

ROOT = Path(__file__).resolve().parents[2]


def _readme() -> str:
    return (ROOT / "README.md").read_text()


def _main_job():
    readme = _readme()
    command = next(x for x in readme.splitlines() if "bcrl compare" in x and "pip install" in x)
    block = readme.split(command, 1)[1].split("```\n", 2)[2].split("```")[0]
    return command, block.rstrip("\n").splitlines()


def _printed(command: str, store: str, **fields) -> tuple[list[str], str]:
    args = command.split("bcrl compare ", 1)[1].split()
    opt = dict(zip(args[::2], args[1::2], strict=True))
    cfg = TrainConfig(
        env=opt["--env"],
        algo=opt["--algo"],
        episodes=int(opt["--episodes"]),
        seeds=parse_seeds(opt["--seeds"]),
        **fields,
    )
    exp, text = comparison.plan(
        comparison.ComparisonRequest(
            cfg,
            opt["--orders"].split(","),
            lr=_rates(opt["--lr"]),
            reference_lr=float(opt["--reference-lr"]),
        )
    )
    got = comparison_report.read(ROOT / store, exp, list(cfg.seeds))
    lines = [x for x in got.lines if not x.startswith("wall: ")]
    while lines and not lines[0]:  # the blank line after the progress lines
        lines.pop(0)
    return lines, text


def test_the_readme_main_job_block_is_what_its_store_prints():
    command, block = _main_job()
    lines, spec_text = _printed(command, "docs/demo")
    assert lines == block
    # and that store is the command's: the spec it kept is the one the command generates
    assert (ROOT / "docs/demo/specs/compare.toml").read_text() == spec_text


def test_the_block_is_found_and_has_the_three_way_verdicts():
    _, block = _main_job()
    assert any(line.lstrip().startswith("solved (MA100") for line in block)
    for other in ("forward", "random", "one step per episode"):
        assert any(re.search(rf"backward - {other}: .*: ", line) for line in block), other


def test_the_jax_path_figure_beside_it_is_the_reproduction_stores():
    command, _ = _main_job()
    lines, _ = _printed(command, "docs/reproduction", kernel="jax")
    line = next(x for x in lines if x.startswith("backward - forward: mean return "))
    quoted = re.search(r"the verdict on backward - forward is\s+\*(\w+)\*", _readme())
    assert quoted, "the README's JAX-path sentence"
    assert line.endswith(f"backward better ({quoted.group(1)})"), line
