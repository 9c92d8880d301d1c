"""#13 (integrity): each probe that once stored a wrong result, lost one or gave a traceback,
now refused before training, detected on read, or recovered from."""

import json
import os
import signal
import subprocess
import time

import numpy as np
import pandas as pd
import pytest

import bcrl
from bcrl.cli import main
from bcrl.errors import ConfigError
from bcrl.io import files, store
from bcrl.io.checkpoint import Checkpointer
from bcrl.training import Snapshots, train
from conftest import sweep_process

TINY = ["--env", "gymnax:CartPole-v1", "--hidden", "8", "--no-progress"]


class Stop(Exception):
    pass


def _interrupted(cfg, folder, at):
    """Leave a checkpoint at episode `at`, as a run killed right after it would."""

    def stop(seeds, done, state):
        raise Stop

    with pytest.raises(Stop):
        train(cfg, checkpoint=Checkpointer(folder, every=at), snapshots=Snapshots(at, stop))


# ---- 1. checkpoints carry their config ---------------------------------------------------------


@pytest.mark.parametrize(
    "change, field",
    # another budget is not another config: the same run, trained shorter or longer (#25)
    [(["--lr", "3e-4"], "lr"), (["--hidden", "16"], "hidden"), (["--gamma", "0.9"], "gamma")],
)
def test_resume_with_another_config_is_refused_naming_the_field(tmp_path, capsys, change, field):
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=12, lr=1e-4)
    _interrupted(cfg, tmp_path / "checkpoints", 4)
    args = ["train", *TINY, "--episodes", "12", "--lr", "1e-4", "--out", str(tmp_path)]
    args += ["--checkpoint-every", "4", "--resume"]
    # argparse keeps the last of a repeated option: the change wins
    assert main(args + change) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and f"{field}:" in err and "another config" in err
    assert not (tmp_path / "metrics.parquet").exists()


def test_a_checkpoint_claiming_more_than_the_budget_is_discarded(tmp_path, capsys):
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=8)
    _interrupted(cfg, tmp_path, 4)
    d = next(tmp_path.glob("seeds_*"))
    meta = files.read_json(d / "meta.json")
    files.write_json(d / "meta.json", files.sealed(meta | {"episodes_done": 40}))
    result = train(cfg, checkpoint=Checkpointer(tmp_path, every=4), resume=True)
    assert "claims 40 episodes" in capsys.readouterr().err
    assert len(result.metrics) == 8  # trained again from scratch, to the budget


def test_resume_of_a_finished_run_says_so_and_trains_nothing(tmp_path, capsys):
    args = ["train", *TINY, "--episodes", "6", "--out", str(tmp_path), "--checkpoint-every", "3"]
    assert main(args) == 0
    before = (tmp_path / "metrics.parquet").stat().st_mtime_ns
    capsys.readouterr()
    assert main(args + ["--resume"]) == 0
    assert "finished run of this config; nothing to resume" in capsys.readouterr().out
    assert (tmp_path / "metrics.parquet").stat().st_mtime_ns == before


def test_finished_batches_of_a_multi_batch_train_are_not_retrained(tmp_path, monkeypatch):
    import importlib

    train_module = importlib.import_module("bcrl.training")

    cfg = bcrl.TrainConfig(
        env="gymnax:CartPole-v1", hidden=(8,), episodes=8, seeds=(0, 1, 2, 3), seed_batch=2
    )
    whole = train(cfg).metrics.drop(columns="wall_time_s")
    calls = []

    def stop_in_second_batch(seeds, done, state):
        if seeds == (2, 3):
            raise Stop

    with pytest.raises(Stop):
        train(
            cfg, checkpoint=Checkpointer(tmp_path, 4), snapshots=Snapshots(4, stop_in_second_batch)
        )
    loop = train_module._episode_loop

    def counting(cfg, episodes, start, *rest):
        calls.append(start.episodes_done)
        return loop(cfg, episodes, start, *rest)

    monkeypatch.setattr(train_module, "_episode_loop", counting)
    resumed = train(cfg, checkpoint=Checkpointer(tmp_path, 4), resume=True)
    assert calls == [4]  # only the second batch trains, from its checkpoint at episode 4
    pd.testing.assert_frame_equal(resumed.metrics.drop(columns="wall_time_s"), whole)
    assert not any(tmp_path.glob("seeds_*/*"))  # cleared once every batch is done


# ---- 2, 3: success for nothing; booleans -------------------------------------------------------


def _sweep(tmp_path, body):
    path = tmp_path / "s.toml"
    path.write_text(body)
    return path


SWEEP = """
name = "s"
seeds = 1
[base]
env = "gymnax:CartPole-v1"
hidden = [8]
episodes = 3
[grid]
order = ["forward"]
"""


def test_seed_batch_below_one_is_refused(tmp_path, capsys):
    spec = _sweep(tmp_path, SWEEP)
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--seed-batch", "-1"]) == 2
    assert main(["reproduce", "fig2", "--quick", "--out", str(out), "--seed-batch", "0"]) == 2
    assert capsys.readouterr().err.count("--seed-batch must be at least 1") == 2
    assert not out.exists()


@pytest.mark.parametrize(
    "field, value",
    [
        ("normalize_returns", ["no"]),
        ("discount_policy_gradient", "false"),
        ("epsilon_start", True),
        ("episodes", 3.0),
        ("hidden", (True,)),
    ],
)
def test_values_of_the_wrong_type_are_refused(field, value):
    with pytest.raises(ConfigError, match=field.replace("_", "-")):
        bcrl.TrainConfig(**{field: value})


def test_a_toml_boolean_given_as_a_list_is_refused(tmp_path, capsys):
    spec = _sweep(tmp_path, SWEEP.replace("[grid]", 'normalize_returns = ["no"]\n[grid]'))
    assert main(["sweep", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert "normalize-returns must be true or false" in capsys.readouterr().err


# ---- 4. agent files ----------------------------------------------------------------------------


@pytest.fixture(scope="module")
def agent_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("agent")
    assert (
        main(["train", *TINY, "--episodes", "2", "--out", str(d / "run"), "--save", str(d / "a")])
        == 0
    )
    return d / "a"


def test_an_agent_env_id_never_imports_a_module(agent_dir, tmp_path, monkeypatch, capsys):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(agent_dir, bad)
    meta = files.read_json(bad / "agent.json")
    meta["env"] |= {"id": "evilmod:Foo-v0", "name": "evilmod:Foo-v0", "backend": "gymnasium"}
    files.write_json(bad / "agent.json", files.sealed(meta))  # re-sealed: the next check
    (tmp_path / "evilmod.py").write_text("open('RAN', 'w').write('x')\n")
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    assert main(["evaluate", str(bad), "--episodes", "1"]) == 2
    assert "import a module and are refused" in capsys.readouterr().err
    assert not (tmp_path / "RAN").exists()


def test_an_agent_whose_weights_do_not_fit_its_network_is_refused(agent_dir, tmp_path, capsys):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(agent_dir, bad)
    meta = files.read_json(bad / "agent.json")
    meta["config"]["hidden"] = [32]
    files.write_json(bad / "agent.json", files.sealed(meta))  # re-sealed: the next check
    assert main(["evaluate", str(bad), "--episodes", "1"]) == 2
    assert "does not fit the network" in capsys.readouterr().err


# ---- 5. verified reads: fault injection on store and checkpoint files --------------------------


def _damage(path, how):
    data = path.read_bytes()
    if how == "truncate":
        path.write_bytes(data[: len(data) // 2])
    elif how == "empty":
        path.write_bytes(b"")
    else:  # flip one bit in the middle
        i = len(data) // 2
        path.write_bytes(data[:i] + bytes([data[i] ^ 1]) + data[i + 1 :])


@pytest.fixture(scope="module")
def small_store(tmp_path_factory):
    root = tmp_path_factory.mktemp("store")
    spec = root / "s.toml"
    spec.write_text(SWEEP)
    assert main(["sweep", str(spec), "--out", str(root / "out"), "--no-progress"]) == 0
    return root


@pytest.mark.parametrize("how", ["truncate", "empty", "flip"])
def test_a_damaged_metrics_file_is_quarantined_and_trained_again(
    small_store, tmp_path, how, capsys
):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(small_store / "out", out)
    (seed,) = out.glob("runs/*/seed_0")
    good = pd.read_parquet(seed / "metrics.parquet")
    _damage(seed / "metrics.parquet", how)
    capsys.readouterr()
    assert main(["sweep", str(small_store / "s.toml"), "--out", str(out), "--no-progress"]) == 0
    captured = capsys.readouterr()
    assert "failed verification" in captured.err and "1 runs trained now" in captured.out
    q = out / "quarantine" / seed.parent.name / "seed_0"
    assert (q / "reason.txt").is_file()
    pd.testing.assert_frame_equal(
        pd.read_parquet(seed / "metrics.parquet").drop(columns="wall_time_s"),
        good.drop(columns="wall_time_s"),
    )


@pytest.mark.parametrize("target", ["state", "rows", "meta"])
@pytest.mark.parametrize("how", ["truncate", "flip"])
def test_a_damaged_checkpoint_is_discarded_and_the_run_restarts(tmp_path, target, how, capsys):
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=8, seeds=(0, 1))
    _interrupted(cfg, tmp_path, 4)
    d = next(tmp_path.glob("seeds_*"))
    name = {"state": "state_4.msgpack", "rows": "rows_4.npz", "meta": "meta.json"}[target]
    _damage(d / name, how)
    result = train(cfg, checkpoint=Checkpointer(tmp_path, 4), resume=True)
    err = capsys.readouterr().err
    assert "discarded" in err  # meta.json included: its seal catches a bit that still parses
    whole = train(cfg).metrics.drop(columns="wall_time_s")
    pd.testing.assert_frame_equal(result.metrics.drop(columns="wall_time_s"), whole)


def test_report_treats_a_damaged_run_as_missing(tmp_path):
    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=3)
    m = pd.DataFrame({"return": [1.0, 2.0, 3.0]})
    rec = {"config": cfg.to_dict(), "seed": 0, "status": "done", "episodes": 3}
    store.write_run(tmp_path, cfg, 0, m, rec)
    assert store.run_status(tmp_path, cfg, 0)["files"]["metrics.parquet"]["rows"] == 3
    files.write_parquet(store.seed_dir(tmp_path, cfg, 0) / "metrics.parquet", m.iloc[:2])
    assert store.read_run(tmp_path, cfg, 0) is None
    assert (tmp_path / "quarantine").is_dir()


# ---- 6. outputs checked first; 7. one writer; 9. umask -----------------------------------------


def test_an_out_that_is_a_file_is_refused_before_training(tmp_path, capsys, monkeypatch):
    import importlib

    def no_training(*a, **k):
        raise AssertionError("trained before the output folder was checked")

    monkeypatch.setattr(importlib.import_module("bcrl.training"), "train", no_training)
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["train", *TINY, "--episodes", "2", "--out", str(f)]) == 2
    save = ["--out", str(tmp_path / "o"), "--save", str(f / "x")]
    assert main(["train", *TINY, "--episodes", "2", *save]) == 2
    assert "is a file" in capsys.readouterr().err
    assert not (tmp_path / "o" / "metrics.parquet").exists()


def test_a_second_writer_is_refused(tmp_path, capsys):
    spec = _sweep(tmp_path, SWEEP)
    out = tmp_path / "out"
    with files.StoreLock(out):
        assert main(["sweep", str(spec), "--out", str(out)]) == 2
    assert f"is in use by pid {os.getpid()}" in capsys.readouterr().err


def test_cleanup_keeps_the_temp_files_of_live_writers(tmp_path):
    live = tmp_path / f".x.json.{os.getpid()}.abc.tmp"
    dead = tmp_path / ".x.json.999999999.abc.tmp"
    old = tmp_path / ".x.json.abc.tmp"
    for p in (live, dead, old):
        p.write_text("")
    assert files.remove_stale_temp_files(tmp_path) == 2
    assert live.exists() and not dead.exists() and not old.exists()


def test_files_honour_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        files.write_json(tmp_path / "a.json", {})
        files.write_parquet(tmp_path / "m.parquet", pd.DataFrame({"x": [1]}))
    finally:
        os.umask(old)
    for name in ("a.json", "m.parquet"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o644


# ---- 8. no orphans -----------------------------------------------------------------------------


@pytest.mark.slow
def test_killing_a_sweep_kills_its_workers(tmp_path):
    spec = _sweep(
        tmp_path,
        SWEEP.replace("episodes = 3", "episodes = 100000").replace("seeds = 1", "seeds = 4"),
    )
    proc = sweep_process(spec, tmp_path / "o", "--workers", "2", "--seed-batch", "1")

    def children():
        out = subprocess.run(["ps", "-eo", "pid,ppid,args"], capture_output=True, text=True).stdout
        return [
            line
            for line in out.splitlines()
            if "multiprocessing" in line
            and str(tmp_path) not in line
            and f" {proc.pid} " in f" {line} "
        ]

    deadline = time.time() + 60
    while not children() and time.time() < deadline:
        time.sleep(0.5)
    pids = [int(line.split()[0]) for line in children()]
    assert pids, "the workers did not start"
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    time.sleep(10)
    alive = [
        p
        for p in pids
        if os.path.exists(f"/proc/{p}") and "Z" not in open(f"/proc/{p}/stat").read().split()[2]
    ]
    assert not alive


# ---- 10. inputs that gave tracebacks -----------------------------------------------------------


@pytest.mark.parametrize(
    "argv, message",
    [
        (["train", "--seeds", "2147483648", "--out", "o"], "too large"),
        (["train", "--seeds", "0-999999999", "--out", "o"], "more than 100,000 seeds"),
        (["train", "--episodes", "1000000000000", "--out", "o"], "at most 100,000,000"),
        (
            ["train", "--hidden", "100000,100000", "--env", "gymnax:CartPole-v1", "--out", "o"],
            "GiB",
        ),
        (["evaluate", "nowhere", "--seed", "-1", "--agent-seed", "0"], "--seed must be"),
        (["render", "nowhere", "--fps", "0"], "--fps must be an integer in [1, 100]"),
        (["render", "nowhere", "--fps", "-5"], "--fps must be an integer in [1, 100]"),
        (["render", "nowhere", "--out", "x.txt"], "write a .gif or an .mp4"),
        (["plot", "nowhere", "--out", "p.xyz"], "write one of"),
        (["compare", "--orders", ",", "--out", "o"], "names no order"),
        (["reproduce", "fig2", "--workers", "0", "--out", "o"], "--workers must be at least 1"),
    ],
)
def test_bad_inputs_give_one_line_and_exit_2(tmp_path, monkeypatch, capsys, argv, message):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not any(tmp_path.iterdir())  # nothing written


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda s: s.replace("[base]\n", "base = 3\n[unused]\n"), "unknown field 'unused'"),
        (
            lambda s: "grid = [1, 2]\n" + s.replace('[grid]\norder = ["forward"]', ""),
            "grid must be a table",
        ),
        (
            lambda s: 'grid = "lr"\n' + s.replace('[grid]\norder = ["forward"]', ""),
            "grid must be a table",
        ),
        (lambda s: s.replace("seeds = 1", "seeds = [0, 0]"), "distinct seeds"),
        (
            lambda s: s.replace('order = ["forward"]', "episodes_per_call = [1, 2]"),
            "does not change results",
        ),
        (
            lambda s: s.replace(
                'order = ["forward"]',
                "lr = [" + ", ".join(f"{i + 1}e-4" for i in range(32)) + "]\n"
                "gamma = [" + ", ".join(f"0.{i + 10}" for i in range(32)) + "]\n"
                "n_steps = [" + ", ".join(str(i) for i in range(32)) + "]",
            ),
            "more than --max-configs",
        ),
    ],
)
def test_bad_sweep_specs_give_one_line_and_exit_2(tmp_path, capsys, edit, message):
    spec = _sweep(tmp_path, edit(SWEEP))
    out = tmp_path / "out"
    assert main(["sweep", str(spec), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err, err
    assert not out.exists()


def test_a_base_that_is_not_a_table(tmp_path, capsys):
    spec = _sweep(tmp_path, 'name = "s"\nbase = 3\n[grid]\norder = ["forward"]\n')
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o")]) == 2
    assert "base must be a table" in capsys.readouterr().err


def test_a_damaged_sweep_manifest(small_store, tmp_path, capsys):
    import shutil

    out = tmp_path / "out"
    shutil.copytree(small_store / "out", out)
    (out / "sweep.json").write_text("{not json")
    assert main(["sweep", str(small_store / "s.toml"), "--out", str(out)]) == 2
    assert "sweep.json is damaged" in capsys.readouterr().err


@pytest.mark.parametrize("text", ["{not json", json.dumps({"seeds": [0]})])
def test_report_on_a_damaged_manifest(tmp_path, capsys, text):
    (tmp_path / "reproduce.json").write_text(text)
    assert main(["report", str(tmp_path)]) == 2
    assert "reproduce.json is damaged" in capsys.readouterr().err


def test_memory_estimate_counts_both_networks_and_adam():
    from bcrl.envs import resolve
    from bcrl.training import parameter_bytes

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(10,), seeds=(0, 1, 2), seed_batch=3)
    # policy (4+1)*10 + (10+1)*2 and value (4+1)*10 + (10+1)*1 parameters, float32: the
    # parameters, their gradients and Adam's 2 moments, for 3 seeds
    assert parameter_bytes(cfg, resolve(cfg.env)) == (72 + 61) * 4 * 4 * 3
    assert np.isfinite(parameter_bytes(cfg, resolve(cfg.env)))


def test_a_writer_that_leaves_takes_its_lock_file_and_empty_folder_with_it(tmp_path):
    made, kept = tmp_path / "made", tmp_path / "kept"
    with files.StoreLock(made):
        assert (made / ".lock").read_text().strip() == str(os.getpid())
    assert not made.exists()  # the lock made it and nothing else was written
    kept.mkdir()
    with pytest.raises(KeyboardInterrupt), files.StoreLock(kept):
        (kept / "x.json").write_text("{}")
        raise KeyboardInterrupt  # Ctrl-C
    assert sorted(p.name for p in kept.iterdir()) == ["x.json"]


def test_a_lock_file_left_by_kill_9_is_taken_over(tmp_path):
    out = tmp_path / "st"
    out.mkdir()
    (out / ".lock").write_text("999999999\n")  # a dead writer's: no flock on it
    with files.StoreLock(out):
        assert (out / ".lock").read_text().strip() == str(os.getpid())
    assert not (out / ".lock").exists()


def test_a_finished_train_leaves_no_lock(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    assert main([*args, "--out", str(out), "--no-progress"]) == 0
    assert ".lock" not in {p.name for p in out.iterdir()}
