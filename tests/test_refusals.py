"""Bad input refused in one line, exit 2, before any work or file (#24's list)."""

import pytest

from bcrl.cli import main


@pytest.mark.parametrize("lr", ["1e-320", "1e300"])
def test_a_rate_that_float32_turns_into_0_or_inf_is_refused(lr, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["train", "--lr", lr, "--episodes", "1", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "in float32" in err and lr.replace("1e300", "1e+300") in err
    assert not out.exists()


def test_a_reproduction_into_a_sweep_store_is_refused_before_training(tmp_path, capsys):
    out = tmp_path / "st"
    out.mkdir()
    (out / "sweep.json").write_text('{"name": "s", "configs": []}')
    assert main(["reproduce", "fig2", "--quick", "--out", str(out)]) == 2
    assert "holds a sweep" in capsys.readouterr().err
    assert sorted(p.name for p in out.iterdir()) == [".lock", "sweep.json"] or sorted(
        p.name for p in out.iterdir()
    ) == ["sweep.json"]


@pytest.mark.slow
def test_a_second_train_into_the_same_folder_is_refused_naming_the_first(tmp_path, capsys):
    import subprocess
    import sys
    import time

    import pandas as pd

    out = tmp_path / "tc"
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "400", "--out", str(out)]
    first = subprocess.Popen(
        [sys.executable, "-m", "bcrl", *args, "--no-progress"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        for _ in range(600):  # the lock holds the writer's pid once it is taken
            if (out / ".lock").is_file() and (out / ".lock").read_text().strip():
                break
            time.sleep(0.05)
        assert main([*args[:-2], "--lr", "3e-4", "--out", str(out)]) == 2
        assert f"in use by pid {first.pid}" in capsys.readouterr().err
    finally:
        assert first.wait(timeout=300) == 0
    assert len(pd.read_parquet(out / "metrics.parquet")) == 400  # the first run, whole
