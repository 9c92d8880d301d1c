"""Run records are sealed (#24): run.json carries the SHA-256 of its own canonical content, and
every reader refuses a record that fails it, parses badly or names another run, by moving the
run to quarantine with one line, never by trusting it or by a traceback."""

import json

import numpy as np
import pandas as pd
import pytest

from bcrl.config import TrainConfig
from bcrl.io import files, skipped, store

CFG = TrainConfig(episodes=3, seeds=(0,))


def _write(root, seed=0, status="done"):
    m = pd.DataFrame({"episode": np.arange(3), "return": [1.0, 2.0, 3.0]})
    rec = {"config": CFG.to_dict(), "seed": seed, "status": status, "episodes": 3}
    store.write_run(root, CFG, seed, m, rec)
    return store.seed_dir(root, CFG, seed) / "run.json"


def _edit(path, change):
    rec = json.loads(path.read_text())
    change(rec)
    path.write_text(json.dumps(rec))


@pytest.fixture(autouse=True)
def fresh_skips(monkeypatch):
    skipped.reset()
    monkeypatch.setattr(store, "_VERIFIED", {})


def test_a_written_record_is_sealed_and_reads_back(tmp_path):
    path = _write(tmp_path)
    assert files.seal_problem(json.loads(path.read_text())) is None
    rec, m = store.read_run(tmp_path, CFG, 0)
    assert rec["status"] == "done" and len(m) == 3


@pytest.mark.parametrize(
    "change, why",
    [
        (
            lambda r: r["config"].__setitem__(
                "epksodes_per_call", r["config"].pop("episodes_per_call")
            ),
            "seal",
        ),
        (lambda r: r["config"].__setitem__("lr", "fast"), "seal"),
        (lambda r: r.__setitem__("status", "diverged"), "seal"),
        (lambda r: r.__setitem__("files", {"metrics.parquet": "x"}), "not {rows, sha256}"),
    ],
    ids=["renamed field", "lr fast", "status edited", "files entry a string"],
)
def test_an_edited_record_is_quarantined_with_the_reason(tmp_path, change, why, capsys):
    _edit(_write(tmp_path), change)
    assert store.read_run(tmp_path, CFG, 0) is None
    assert why in capsys.readouterr().err
    assert (tmp_path / store.QUARANTINE).is_dir() and skipped.summary()


@pytest.mark.parametrize(
    "change",
    [
        lambda r: r["config"].__setitem__("lr", "fast"),
        lambda r: r.__setitem__("status", "finished"),
        lambda r: r["config"].__setitem__("lr", 0.5),
        lambda r: r.__setitem__("seed", 7),
    ],
    ids=["lr fast", "unknown status", "another config", "another seed"],
)
def test_an_unsealed_record_is_refused_and_reseal_checks_what_it_claims(tmp_path, change):
    def unseal_and_change(r):
        r.pop(files.SEAL)
        change(r)

    _edit(_write(tmp_path), unseal_and_change)
    assert store.reseal(tmp_path) == (0, 0)  # what it claims is checked before sealing
    assert store.read_run(tmp_path, CFG, 0) is None


def test_a_record_without_its_seal_is_refused_with_how_to_reseal(tmp_path, capsys):
    path = _write(tmp_path)
    _edit(path, lambda r: r.pop(files.SEAL))
    original = path.read_bytes()
    assert store.read_run(tmp_path, CFG, 0) is None
    assert "run.json is unsealed (bcrl.io.store.reseal(DIR) seals" in capsys.readouterr().err
    q = tmp_path / store.QUARANTINE / path.parent.parent.name / path.parent.name
    (q / "reason.txt").unlink()
    q.rename(path.parent)  # put back, sealed on purpose: read again
    assert path.read_bytes() == original
    assert store.reseal(tmp_path) == (1, 0)
    assert store.read_run(tmp_path, CFG, 0) is not None


def test_a_run_copied_into_another_configs_folder_is_not_read_twice(tmp_path, capsys):
    import shutil

    from bcrl.analysis.store_runs import configs_in

    path = _write(tmp_path)
    other = store.seed_dir(tmp_path, CFG.replace(lr=0.5), 0)
    other.parent.mkdir(parents=True)
    shutil.copytree(path.parent, other)
    found = configs_in(tmp_path)
    assert sum(len(v) for v in found.values()) == 1
    assert "run.json's config is not this folder's" in capsys.readouterr().err


def test_a_record_whose_seal_was_renamed_is_not_read_as_an_unsealed_old_one(tmp_path, capsys):
    # a bit flip in the key ("seal" -> "sead") once made a record look older than sealing
    _edit(_write(tmp_path), lambda r: r.__setitem__("sead", r.pop(files.SEAL)))
    assert store.read_run(tmp_path, CFG, 0) is None
    assert "unknown field 'sead'" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["", "{", "[1, 2]", '{"status": "done"'])
def test_a_truncated_or_invalid_record_is_skipped_by_the_store_table_with_a_warning(
    tmp_path, text, capsys
):
    from bcrl.analysis.store_runs import configs_in

    _write(tmp_path, seed=0)
    bad = _write(tmp_path, seed=1)
    bad.write_text(text)
    found = configs_in(tmp_path)
    assert [s for s, _, _ in next(iter(found.values()))] == [0]
    assert "failed verification" in capsys.readouterr().err
    assert "skipped 1 damaged run" in skipped.summary()


def test_every_97th_bit_flipped_in_a_record_is_detected(tmp_path):
    path = _write(tmp_path)
    original = path.read_bytes()
    for bit in range(0, 8 * len(original), 97):
        flipped = bytearray(original)
        flipped[bit // 8] ^= 1 << (bit % 8)
        d = store.seed_dir(tmp_path, CFG, 0)
        path.write_bytes(bytes(flipped))
        assert store.run_status(tmp_path, CFG, 0) is None, f"bit {bit} not detected"
        # put the run back for the next flip
        q = tmp_path / store.QUARANTINE / d.parent.name / d.name
        (q / "reason.txt").unlink()
        q.rename(d)
        path.write_bytes(original)
        store._VERIFIED.clear()
    assert store.run_status(tmp_path, CFG, 0) is not None


def test_a_read_only_store_skips_a_damaged_run_without_a_traceback(tmp_path, monkeypatch, capsys):
    path = _write(tmp_path)
    _edit(path, lambda r: r.__setitem__("status", "diverged"))

    def refuse(*a, **k):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(store.shutil, "move", refuse)
    assert store.read_run(tmp_path, CFG, 0) is None
    assert "skipped (not moved: Read-only file system)" in capsys.readouterr().err


def test_reseal_seals_old_records_and_keeps_their_content(tmp_path):
    path = _write(tmp_path)
    _edit(path, lambda r: (r.pop(files.SEAL), r.pop("files")))
    assert store.reseal(tmp_path) == (1, 0)
    rec = json.loads(path.read_text())
    assert files.seal_problem(rec) is None and rec["files"]["metrics.parquet"]["rows"] == 3
    assert store.reseal(tmp_path) == (0, 1)


def test_bcrl_export_names_the_runs_it_skipped(tmp_path, capsys):
    from bcrl.cli import main

    _write(tmp_path, seed=0)
    _edit(_write(tmp_path, seed=1), lambda r: r.__setitem__("status", "diverged"))
    (tmp_path / "sweep.json").write_text("{}")
    assert main(["export", str(tmp_path), "--out", str(tmp_path / "all.csv")]) == 0
    err = capsys.readouterr().err
    assert "bcrl: skipped 1 damaged run(s): 1 x run.json does not match its seal" in err
    assert pd.read_csv(tmp_path / "all.csv").seed.unique().tolist() == [0]


# ---- saved agents ------------------------------------------------------------------------


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    from bcrl.cli import main

    root = tmp_path_factory.mktemp("agent")
    args = ["train", "--env", "CartPole-v1", "--episodes", "2", "--seeds", "0-1"]
    assert (
        main([*args, "--out", str(root / "run"), "--save", str(root / "a"), "--no-progress"]) == 0
    )
    return root / "a"


def _refused(path, seed=None):
    from bcrl.errors import ConfigError
    from bcrl.io import agent

    with pytest.raises(ConfigError) as e:
        agent.load(path, seed)
    assert "\n" not in str(e.value)
    return str(e.value)


def _copy(agent_dir, tmp_path):
    import shutil

    dest = tmp_path / "a"
    shutil.copytree(agent_dir, dest)
    return dest


def test_an_unsealed_agent_is_refused_unless_trusted(agent_dir, tmp_path, capsys):
    from bcrl.cli import main
    from bcrl.io import agent

    a = _copy(agent_dir, tmp_path)
    _edit(a / "agent.json", lambda m: m.pop(files.SEAL))
    assert "is unsealed" in _refused(a) and "`trust_unsealed` loads it anyway" in _refused(a)
    assert agent.load(a, trust_unsealed=True).seed == 0
    capsys.readouterr()
    assert main(["evaluate", str(a), "--episodes", "1"]) == 2
    assert "--trust-unsealed" in capsys.readouterr().err
    assert main(["evaluate", str(a), "--episodes", "1", "--trust-unsealed"]) == 0
    assert "predates sealed agents" in capsys.readouterr().err


def test_a_saved_agent_is_sealed_and_names_its_weights(agent_dir):
    from bcrl.io import agent

    meta = json.loads((agent_dir / "agent.json").read_text())
    assert files.seal_problem(meta) is None and set(meta["weights"]) == {"0", "1"}
    assert agent.load(agent_dir, 1).seed == 1


def test_another_seeds_weights_of_the_same_shape_are_refused(agent_dir, tmp_path):
    a = _copy(agent_dir, tmp_path)
    (a / "seed_0" / "policy.msgpack").write_bytes((a / "seed_1" / "policy.msgpack").read_bytes())
    assert "does not match its SHA-256" in _refused(a, 0)


def test_an_edited_config_is_refused_not_obeyed(agent_dir, tmp_path):
    a = _copy(agent_dir, tmp_path)
    _edit(a / "agent.json", lambda m: m["config"].__setitem__("activation", "tanh"))
    assert "does not match its seal" in _refused(a)


@pytest.mark.parametrize(
    "text",
    ['{"format": "bcrl-agent/1"', "[1, 2]", "", '{"format": "bcrl-agent/1", "seeds": []}'],
    ids=["truncated", "a list", "empty", "no seeds"],
)
def test_a_damaged_agent_description_is_one_line(agent_dir, tmp_path, text):
    a = _copy(agent_dir, tmp_path)
    (a / "agent.json").write_text(text)
    _refused(a)


@pytest.mark.parametrize(
    "change",
    [
        lambda m: m.__setitem__("seeds", 5),
        lambda m: m.__setitem__("seeds", []),
        lambda m: m.__setitem__("seeds", ["../../etc"]),
        lambda m: m["env"].__setitem__("obs_dim", "4"),
        lambda m: m["env"].__setitem__("n_actions", -1),
    ],
    ids=["seeds 5", "seeds []", "seeds a path", "obs_dim text", "n_actions -1"],
)
def test_an_unsealed_agent_with_bad_fields_is_refused_in_one_line(agent_dir, tmp_path, change):
    a = _copy(agent_dir, tmp_path)

    def unseal(m):
        m.pop(files.SEAL)
        change(m)

    _edit(a / "agent.json", unseal)
    _refused(a)


def test_missing_weights_are_one_line(agent_dir, tmp_path):
    a = _copy(agent_dir, tmp_path)
    (a / "seed_0" / "policy.msgpack").unlink()
    assert "missing or unreadable" in _refused(a, 0)


@pytest.mark.parametrize("name", ["agent.json", "seed_0/policy.msgpack"])
def test_bits_flipped_throughout_an_agent_file_are_refused(agent_dir, tmp_path, name):
    """Every 97th bit of agent.json; about 300 bits spread over the weights (each flip there
    meets the same SHA-256 check, and every 97th bit took 142 s)."""
    a = _copy(agent_dir, tmp_path)
    path = a / name
    original = path.read_bytes()
    for bit in range(0, 8 * len(original), max(97, 8 * len(original) // 300)):
        flipped = bytearray(original)
        flipped[bit // 8] ^= 1 << (bit % 8)
        path.write_bytes(bytes(flipped))
        _refused(a, 0)
    path.write_bytes(original)


# ---- checkpoints ---------------------------------------------------------------------------


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A checkpoint at episode 4 of 8, as a run killed right after it would leave."""
    from test_integrity import _interrupted

    import bcrl

    root = tmp_path_factory.mktemp("ckpt")
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=8, seeds=(0,))
    _interrupted(cfg, root, 4)
    return cfg, root


def _resume(cfg, folder):
    from bcrl.io.checkpoint import Checkpointer
    from bcrl.training import train

    return train(cfg, checkpoint=Checkpointer(folder, 4), resume=True)


def _copy_ckpt(checkpoint, tmp_path):
    import shutil

    cfg, root = checkpoint
    shutil.copytree(root, tmp_path / "c")
    return cfg, tmp_path / "c", next((tmp_path / "c").glob("seeds_*")) / "meta.json"


def test_a_checkpoint_claiming_to_be_finished_early_is_discarded(checkpoint, tmp_path, capsys):
    cfg, folder, meta = _copy_ckpt(checkpoint, tmp_path)
    rec = json.loads(meta.read_text())
    rec["finished"] = True
    meta.write_text(json.dumps(files.sealed(rec)))  # even re-sealed: 4 of 8 is not finished
    result = _resume(cfg, folder)
    assert "finished at episode 4 of 8" in capsys.readouterr().err
    assert len(result.metrics) == 8


def test_a_checkpoint_without_the_hashes_of_its_files_is_discarded(checkpoint, tmp_path, capsys):
    cfg, folder, meta = _copy_ckpt(checkpoint, tmp_path)
    rec = json.loads(meta.read_text())
    rec.pop(files.SEAL), rec.pop("sha256")
    meta.write_text(json.dumps(files.sealed(rec)))  # even re-sealed
    assert len(_resume(cfg, folder).metrics) == 8
    assert "does not give the SHA-256" in capsys.readouterr().err


def test_a_checkpoint_without_its_seal_is_discarded(checkpoint, tmp_path, capsys):
    cfg, folder, meta = _copy_ckpt(checkpoint, tmp_path)
    _edit(meta, lambda r: r.pop(files.SEAL))
    assert len(_resume(cfg, folder).metrics) == 8
    assert "meta.json is unsealed" in capsys.readouterr().err


def test_every_97th_bit_flipped_in_a_checkpoint_record_is_discarded(checkpoint, tmp_path, capsys):
    from bcrl.io.checkpoint import Checkpointer, _meta_problem

    cfg, folder, meta = _copy_ckpt(checkpoint, tmp_path)
    original = meta.read_bytes()
    for bit in range(0, 8 * len(original), 97):
        flipped = bytearray(original)
        flipped[bit // 8] ^= 1 << (bit % 8)
        try:
            rec = json.loads(bytes(flipped))
            caught = _meta_problem(rec, int(rec["episodes_done"]), 8) is not None
        except (ValueError, KeyError, TypeError):
            caught = True  # unreadable: discarded by load
        assert caught, f"bit {bit} not detected"
    meta.write_bytes(original)
    ck = Checkpointer(folder, 4)
    ck.bind(cfg)
    assert _meta_problem(json.loads(original), 4, 8) is None
