"""ExecOptions (one record of how runs execute, from the command line to the executors) and
TrainPlan (what a training call works out once)."""

import dataclasses

import pytest

from bcrl import training
from bcrl.cli import build_parser
from bcrl.config import ExecOptions, TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import executors


def _options(command: str) -> set[str]:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return {a.dest for a in sub.choices[command]._actions}


def test_sweep_takes_every_exec_option_with_its_default():
    fields = {f.name for f in dataclasses.fields(ExecOptions)}
    assert fields <= _options("sweep")
    args = build_parser().parse_args(["sweep", "s.toml", "--out", "x"])
    assert ExecOptions(**{n: getattr(args, n) for n in fields}) == ExecOptions()


@pytest.mark.parametrize(
    "bad, words",
    [
        (dict(workers=0), "`workers` must be at least 1, got 0"),
        (dict(workers=True), "`workers` must be at least 1"),
        (dict(seed_batch=0), "`seed_batch` must be at least 1, got 0"),
        (dict(backend="slurm"), "unknown backend 'slurm'; allowed: local, ray"),
        (dict(max_configs=0), "`max_configs` must be at least 1, got 0"),
    ],
)
def test_exec_options_name_the_bad_value(bad, words):
    with pytest.raises(ConfigError, match=words):
        ExecOptions(**bad).check()


def test_exec_options_pick_the_executor():
    assert isinstance(executors.make(ExecOptions()), executors.Serial)
    assert isinstance(executors.make(ExecOptions(workers=2)), executors.Processes)
    assert isinstance(executors.make(ExecOptions(backend="ray")), executors.Ray)


def test_a_plan_holds_the_seed_batches_and_the_progress_total():
    cfg = TrainConfig(env="gymnax:CartPole-v1", episodes=3, seeds=(0, 1, 2, 3, 4), seed_batch=2)
    plan = training.make_plan(cfg)
    assert plan.batches == ((0, 1), (2, 3), (4,))
    assert plan.episodes == 9
    assert plan.spec.id == "gymnax:CartPole-v1" and plan.algo.cfg == cfg


def test_train_to_resolves_the_env_and_builds_the_algorithm_once(tmp_path, monkeypatch):
    import bcrl.algos
    from bcrl import envs

    built, resolved = [], []
    real_class, real_resolve = bcrl.algos.algorithm_class, envs.resolve

    def counting_class(name):
        built.append(name)
        return real_class(name)

    def counting_resolve(env_id):
        resolved.append(env_id)
        return real_resolve(env_id)

    monkeypatch.setattr(bcrl.algos, "algorithm_class", counting_class)
    monkeypatch.setattr(envs, "resolve", counting_resolve)
    cfg = TrainConfig(env="gymnax:CartPole-v1", episodes=2, seeds=(0,))
    result = bcrl.train_to(tmp_path / "run", cfg, progress=None)
    assert (len(built), len(resolved)) == (1, 1)
    # and a plan trains as its config does
    again = bcrl.train(training.make_plan(cfg), progress=False)
    assert result.metrics.drop(columns="wall_time_s").equals(
        again.metrics.drop(columns="wall_time_s")
    )
