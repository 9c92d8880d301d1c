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


LONG = "x" * 300


@pytest.mark.parametrize(
    "argv",
    [
        ["train", "--order", "anneal:2147483648"],
        ["train", "--order", "anneal:\u00b2"],
        ["train", "--order", "backward-then-forward:\u00b2"],
        ["train", "--granularity", "chunk:\u00b2"],
        ["train", "--granularity", "chunk:\u0663"],  # an Arabic-Indic 3
        ["train", "--seeds", "\u0663"],
        ["reproduce", "fig2", "--seeds", "\u00b2", "--out", "OUT/r"],
        ["train", "--env", "gymnax:DeepSea-bsuite?size=0"],
        ["train", "--env", "gymnax:MNISTBandit-bsuite"],
        ["train", "--out", "OUT/" + LONG],
    ],
    ids=lambda a: " ".join(a)[:40],
)
def test_bad_input_is_one_line_and_exit_2(argv, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv = [a.replace("OUT", str(tmp_path)) for a in argv]
    if argv[0] == "train" and "--out" not in argv:
        argv += ["--out", str(tmp_path / "o")]
    assert main([*argv, "--episodes", "1"] if argv[0] == "train" else argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("bcrl: error: ") and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def train_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("t") / "run"
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "3", "--out", str(out)]
    assert main([*args, "--no-progress"]) == 0
    return out


@pytest.mark.parametrize(
    "out",
    ["/proc/c.png", "AFILE/c.png", "ADIR"],
    ids=["proc", "under a file", "a directory"],
)
def test_plot_to_a_bad_output_is_one_line(train_dir, tmp_path, capsys, out):
    (tmp_path / "afile").write_text("x")
    (tmp_path / "adir").mkdir()
    out = out.replace("AFILE", str(tmp_path / "afile")).replace("ADIR", str(tmp_path / "adir"))
    assert main(["plot", str(train_dir), "--out", out]) == 2
    err = capsys.readouterr().err
    assert err.startswith("bcrl: error: ") and err.count("\n") == 1, err


def test_plot_of_metrics_without_a_record_or_a_seed_column_is_one_line(tmp_path, capsys):
    import pandas as pd

    from bcrl.io import store

    d = tmp_path / "d"
    d.mkdir()
    m = pd.DataFrame({"episode": [0, 1], "return": [1.0, 2.0]})
    m.to_parquet(d / "metrics.parquet")
    assert main(["plot", str(d), "--out", str(tmp_path / "c.png")]) == 2
    assert "holds no config.json or run.json" in capsys.readouterr().err  # nothing vouches
    summary = {"config": {"episodes": 2}, "status": {"0": "done"}}
    store.write_train_folder(d, summary, m, None)  # sealed, but still without the seed
    assert main(["plot", str(d), "--out", str(tmp_path / "c.png")]) == 2
    assert "seed" in capsys.readouterr().err


def test_a_sweep_into_a_file_and_a_spec_that_is_not_utf8_are_one_line(tmp_path, capsys):
    spec = tmp_path / "sw.toml"
    spec.write_text('name = "s"\nseeds = [0]\n[base]\nepisodes = 2\n[grid]\nlr = [1e-4]\n')
    (tmp_path / "afile").write_text("x")
    assert main(["sweep", str(spec), "--out", str(tmp_path / "afile")]) == 2
    spec.write_bytes(b'name = "\xff\xfe"\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert main(["reproduce", str(spec), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all(e.startswith("bcrl: error: ") for e in err), err
    assert "UTF-8" in err[1] and "UTF-8" in err[2]


def test_evaluate_episodes_are_bounded(train_dir, tmp_path, capsys):
    assert main(["evaluate", str(tmp_path / "none"), "--episodes", "100000000"]) == 2
    assert "--episodes must be at most 100,000" in capsys.readouterr().err


def test_render_episodes_are_bounded(tmp_path, capsys):
    assert (
        main(["render", str(tmp_path), "--out", str(tmp_path / "a.gif"), "--episodes", "101"]) == 2
    )
    assert "--episodes must be at most 100" in capsys.readouterr().err


def test_a_full_disk_stops_with_one_line_and_leaves_no_partial_file(tmp_path, capsys, monkeypatch):
    import errno
    import os

    from bcrl.io import files

    def full(tmp):
        with open(tmp, "wb") as f:
            f.write(b"half")  # a partial write, as a full disk leaves it
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(tmp))

    real = files._atomic
    monkeypatch.setattr(files, "_atomic", lambda path, write: real(path, full))
    out = tmp_path / "run"
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--out", str(out)]
    assert main([*args, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "No space left on device" in err
    assert not [p for p in out.rglob("*") if p.is_file() and p.name != ".lock"]


def test_a_read_only_store_is_reported_elsewhere(tmp_path, capsys):
    import os
    import shutil
    import stat
    import subprocess

    from bcrl.io import store as st

    src = tmp_path / "st"
    spec = tmp_path / "sw.toml"
    spec.write_text(
        'name = "s"\nseeds = [0, 1]\n[base]\nenv = "gymnax:CartPole-v1"\nepisodes = 2\n'
        'hidden = [8]\n[grid]\norder = ["forward", "backward"]\n'
    )
    assert main(["sweep", str(spec), "--out", str(src), "--no-progress"]) == 0
    # one damaged run: skipped, not quarantined, in a store that cannot be written
    rec = next(src.glob("runs/*/seed_0/run.json"))
    rec.write_text(rec.read_text().replace('"done"', '"diverged"'))
    (src / "report.md").unlink(missing_ok=True)
    if os.geteuid() == 0:  # root writes anywhere: make the folder read-only by mounting it so
        ro = tmp_path / "ro"
        ro.mkdir()
        if subprocess.run(["mount", "--bind", "-o", "ro", str(src), str(ro)]).returncode:
            pytest.skip("no read-only bind mount here")
        subprocess.run(["mount", "-o", "remount,ro,bind", str(ro)], check=False)
    else:
        ro = src
        for p in [ro, *ro.rglob("*")]:
            p.chmod(p.stat().st_mode & ~(stat.S_IWUSR | stat.S_IWGRP | stat.S_IWOTH))
    try:
        st._VERIFIED.clear()
        assert main(["report", str(ro), "--out", str(tmp_path / "rep")]) == 0
        err = capsys.readouterr().err
        assert "skipped (not moved" in err and "bcrl: skipped 1 damaged run(s)" in err
        assert (tmp_path / "rep" / "report.md").is_file() and not (src / "report.md").exists()
    finally:
        if ro != src:
            subprocess.run(["umount", str(ro)], check=False)
        shutil.rmtree(tmp_path / "rep", ignore_errors=True)


def test_a_ray_address_that_does_not_answer_is_one_line(tmp_path, capsys):
    pytest.importorskip("ray")
    spec = tmp_path / "sw.toml"
    spec.write_text('name = "s"\nseeds = [0]\n[base]\nepisodes = 2\n[grid]\nlr = [1e-4]\n')
    args = ["sweep", str(spec), "--out", str(tmp_path / "o"), "--backend", "ray"]
    assert main([*args, "--address", "127.0.0.1:1"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no Ray cluster answers at 127.0.0.1:1" in err
    assert not (tmp_path / "o").exists()


def test_export_and_render_to_a_folder_are_one_line(tmp_path, capsys):
    (tmp_path / "adir").mkdir()
    (tmp_path / "st" / "runs").mkdir(parents=True)
    assert main(["export", str(tmp_path / "st"), "--out", str(tmp_path / "adir")]) == 2
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "adir")]) == 2
    (tmp_path / "x.gif").mkdir()
    assert main(["render", str(tmp_path), "--out", str(tmp_path / "x.gif")]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 3 and all(e.startswith("bcrl: error: ") for e in err), err
