"""`bcrl verify`: a run trained again from its record is bit-identical, a changed number is
found at its episode with what the record says was different, and bad input is one line."""

import pandas as pd
import pytest

from bcrl.cli import main
from bcrl.tools import verify

TRAIN = "train --env gymnax:CartPole-v1 --episodes 6 --seeds 0,1 --hidden 16,16 --lr 1e-3"


@pytest.fixture(scope="module")
def folders(tmp_path_factory):
    root = tmp_path_factory.mktemp("verify")
    out = {}
    for kernel in ("fused", "jax"):
        out[kernel] = root / kernel
        args = [*TRAIN.split(), "--kernel", kernel, "--out", str(out[kernel]), "--no-progress"]
        assert main(args) == 0
    return out


@pytest.mark.parametrize("kernel", ["fused", "jax"])
def test_a_train_folder_trained_again_is_bit_identical(folders, kernel, capsys):
    assert main(["verify", str(folders[kernel]), "--all"]) == 0
    out = capsys.readouterr().out
    assert out.count("bit-identical (6 episodes)") == 2
    assert out.strip().endswith("2 of 2 checked runs bit-identical")


def test_a_changed_number_is_found_at_its_episode(folders, tmp_path, capsys):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(folders["fused"], bad)
    m = pd.read_parquet(bad / "metrics.parquet")
    row = m.index[(m.seed == 1) & (m.episode == 3)][0]
    m.loc[row, "value_loss"] = m.loc[row, "value_loss"] * (1 + 2**-20)  # a few last bits
    m.to_parquet(bad / "metrics.parquet")
    _reseal(bad)  # as a run trained elsewhere would be: sealed, with other numbers
    assert main(["verify", str(bad), "--all"]) == 1
    lines = capsys.readouterr().out.strip().splitlines()
    assert lines[0].endswith("seed 0: bit-identical (6 episodes)")
    assert "seed 1: differs from episode 3 (value_loss: stored" in lines[1]
    assert lines[-1] == "1 of 2 checked runs bit-identical"


def _reseal(folder):
    import json

    from bcrl.io import store

    rec = json.loads((folder / "config.json").read_text())
    rec.pop("seal"), rec.pop("files")
    (folder / "config.json").write_text(json.dumps(rec))
    assert store.reseal(folder) == (1, 0)


def test_a_store_sample_is_drawn_by_seed(tmp_path, capsys):
    spec = tmp_path / "s.toml"
    spec.write_text(
        'seeds = [0, 1, 2]\n[base]\nenv = "gymnax:CartPole-v1"\nepisodes = 4\nhidden = [8]\n'
        '[grid]\norder = ["forward", "backward"]\n'
    )
    store = tmp_path / "store"
    assert main(["sweep", str(spec), "--out", str(store), "--no-progress"]) == 0
    runs = verify.recorded_runs(store)
    assert len(runs) == 6
    a, b = verify.sample(runs, 2, 0), verify.sample(runs, 2, 0)
    assert [(r.label, r.seed) for r in a] == [(r.label, r.seed) for r in b]
    assert {(r.label, r.seed) for r in verify.sample(runs, 2, 5)} != {
        (r.label, r.seed) for r in a
    } or len({(r.label, r.seed) for s in range(6) for r in verify.sample(runs, 2, s)}) > 2
    capsys.readouterr()
    assert main(["verify", str(store), "--runs", "2", "--sample-seed", "3"]) == 0
    assert capsys.readouterr().out.strip().endswith("2 of 2 checked runs bit-identical")
    assert runs[0].record["kernel_build"]["build"] == "portable"  # runs name their build


def test_the_record_names_what_differed():
    here = {"cpu": "AMD EPYC"}
    libs = {"jax": "0.10.2", "git_commit": "abc"}
    build = {
        "build": "portable",
        "march": "x86-64-v2",
        "flags": "f",
        "compiler": "g",
        "library": "1",
    }
    old = {
        "config": {"kernel": "auto", "algo": "reinforce-baseline"},
        "versions": {"jax": "0.9.0", "git_commit": "def-dirty"},
        "machine": {"cpu": "Intel(R) Xeon(R) Processor"},
    }
    why = verify.differences(old, build, here, libs)
    assert why[0].startswith("fused kernel, build not recorded (-march=native")
    assert why[0].endswith("(here the portable build)")
    assert "jax 0.9.0 (here 0.10.2)" in why
    assert "code at commit def-dirty (here abc)" in why
    assert "machine Intel(R) Xeon(R) Processor (here AMD EPYC)" in why
    native = {**old, "kernel_build": {**build, "build": "native", "march": "native"}}
    assert "kernel build build 'native' (here 'portable'), march 'native' (here 'x86-64-v2')" in (
        verify.differences(native, build, here, libs)
    )
    assert verify.differences(native, None, here, libs)[0].startswith(
        "the fused kernel's native build (here the JAX path"
    )
    jax_run = {"config": {"kernel": "jax", "algo": "reinforce-baseline"}, "machine": here}
    assert verify.differences(jax_run, None, here, libs) == []


@pytest.mark.parametrize(
    "args, message",
    [
        (["verify", "/nonexistent"], "is neither a run store (no runs/) nor a train folder"),
        (["verify", ".", "--runs", "0"], "--runs: write a whole number of at least 1"),
        (["verify", ".", "--runs", "\u0661"], "in digits 0-9"),
        (["verify", ".", "--sample-seed", "1_0"], "in digits 0-9"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message, capsys):
    try:
        code = main(args)
    except SystemExit as e:  # argparse's own errors exit from parse_args
        code = e.code
    assert code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert message in err[-1]
