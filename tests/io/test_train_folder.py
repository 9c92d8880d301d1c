"""`bcrl train --out`: a folder holding another config's run, a store or other files is
refused before any work (--overwrite replaces a train folder), and `--out ''` is refused."""

import pytest

from bcrl.cli import main

ARGS = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8", "--no-progress"]


def _refused(argv, capsys, message):
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err


def test_another_configs_run_is_refused_and_overwrite_replaces_it(tmp_path, capsys):
    out = tmp_path / "run"
    assert main([*ARGS, "--out", str(out)]) == 0
    assert main([*ARGS, "--out", str(out)]) == 0  # the same config again: allowed
    before = (out / "metrics.parquet").read_bytes()
    _refused([*ARGS, "--lr", "3e-3", "--out", str(out)], capsys, "differs in lr); --overwrite")
    _refused([*ARGS, "--seeds", "0-1", "--out", str(out)], capsys, "differs in seeds")
    assert (out / "metrics.parquet").read_bytes() == before  # nothing was touched
    assert main([*ARGS, "--lr", "3e-3", "--out", str(out), "--overwrite"]) == 0
    assert (out / "metrics.parquet").read_bytes() != before
    assert '"lr": 0.003' in (out / "config.json").read_text()


def test_a_store_or_other_files_are_refused_even_with_overwrite(tmp_path, capsys):
    store = tmp_path / "store"
    (store / "runs").mkdir(parents=True)
    for extra in ([], ["--overwrite"]):
        _refused([*ARGS, "--out", str(store), *extra], capsys, "is a run store (it has runs)")
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    _refused([*ARGS, "--out", str(other), "--overwrite"], capsys, "e.g. 'notes.txt'")
    assert (other / "notes.txt").read_text() == "mine"
    # this command's own outputs inside the folder are no strangers
    inside = tmp_path / "inside"
    assert main([*ARGS, "--out", str(inside), "--tensorboard", str(inside / "tb")]) == 0
    assert main([*ARGS, "--out", str(inside), "--tensorboard", str(inside / "tb")]) == 0


def test_an_empty_out_is_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    _refused([*ARGS, "--out", ""], capsys, "output folder '' names no folder")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("command", ["reproduce", "compare"])
def test_reproduce_and_compare_refuse_a_train_folder(tmp_path, capsys, command):
    out = tmp_path / "run"
    assert main([*ARGS, "--out", str(out)]) == 0
    argv = {
        "reproduce": ["reproduce", "fig2", "--quick", "--out", str(out)],
        "compare": ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--out", str(out)],
    }[command]
    _refused(argv, capsys, "is a train folder")
    kept = sorted(p.name for p in out.iterdir() if not p.name.startswith(".lock"))
    assert kept == ["config.json", "metrics.parquet"]  # the train folder, untouched


# ---- sealed train folders -----------------------------------------------------------------


@pytest.fixture()
def folder(tmp_path):
    out = tmp_path / "run"
    assert main([*ARGS, "--out", str(out), "--checkpoint-every", "1"]) == 0
    return out


def test_a_train_folder_is_sealed_with_its_files(folder):
    import json

    from bcrl.io import files, store

    rec = json.loads((folder / "config.json").read_text())
    assert files.seal_problem(rec, store.TRAIN_RECORD_FIELDS) is None
    assert rec["files"]["metrics.parquet"]["rows"] == 2
    assert store.read_train_folder(folder)["config"]["episodes"] == 2


def _flip_a_metric(folder):
    import pandas as pd

    m = pd.read_parquet(folder / "metrics.parquet")
    m.loc[0, "return"] = 500.0
    m.to_parquet(folder / "metrics.parquet")


@pytest.mark.parametrize(
    "damage, message",
    [
        (_flip_a_metric, "metrics.parquet does not match the SHA-256"),
        (lambda f: (f / "metrics.parquet").write_bytes(b"PAR1"), "metrics.parquet does not match"),
        (
            lambda f: f.joinpath("config.json").write_text(
                f.joinpath("config.json").read_text().replace('"seal"', '"seel"')
            ),
            "unknown field 'seel'",
        ),
        (
            lambda f: f.joinpath("config.json").write_text(
                f.joinpath("config.json").read_text().replace('"episodes": 2', '"episodes": 3')
            ),
            "does not match its seal",
        ),
    ],
    ids=["a metric edited", "truncated", "seal renamed", "config edited"],
)
def test_export_plot_and_verify_refuse_a_damaged_train_folder(folder, damage, message, capsys):
    damage(folder)
    for argv in (
        ["export", str(folder), "--out", str(folder.parent / "t.csv")],
        ["plot", str(folder), "--out", str(folder.parent / "p.png")],
        ["verify", str(folder)],
    ):
        _refused(argv, capsys, message)


def test_an_unsealed_train_folder_is_refused_and_reseal_seals_it(folder, capsys):
    import json

    from bcrl.io import store

    rec = json.loads((folder / "config.json").read_text())
    rec.pop("seal"), rec.pop("files")
    (folder / "config.json").write_text(json.dumps(rec))
    _refused(["export", str(folder), "--out", str(folder.parent / "t.csv")], capsys, "unsealed")
    assert store.reseal(folder) == (1, 0)
    assert main(["export", str(folder), "--out", str(folder.parent / "t.csv")]) == 0


def test_resume_on_a_damaged_finished_folder_trains_again_from_its_checkpoints(folder, capsys):
    (folder / "metrics.parquet").write_bytes(b"PAR1")
    capsys.readouterr()
    args = [*ARGS, "--out", str(folder), "--checkpoint-every", "1", "--resume"]
    assert main(args) == 0
    assert "training on from the checkpoints" in capsys.readouterr().err
    from bcrl.io import store

    assert len(store.read_train_folder(folder)) and main(args) == 0
    assert "holds a finished run of this config" in capsys.readouterr().out


def test_a_checkpoint_without_its_seal_or_config_is_not_resumed_from(folder, capsys):
    import json

    meta = next(folder.glob("checkpoints/seeds_*/meta.json"))
    for change in ("seal", "config"):
        rec = json.loads(meta.read_text())
        rec.pop(change)
        if change == "config":
            from bcrl.io import files

            rec = files.sealed({k: v for k, v in rec.items() if k != "seal"})
        meta.write_text(json.dumps(rec))
        (folder / "config.json").unlink()  # not finished: --resume reads the checkpoint
        capsys.readouterr()
        args = [*ARGS, "--out", str(folder), "--checkpoint-every", "1", "--resume"]
        assert main(args) == 0
        err = capsys.readouterr().err
        assert (
            "discarded (meta.json " + ("is unsealed" if change == "seal" else "names no config")
            in err
        )
