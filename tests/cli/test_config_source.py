"""TrainConfig is the single source of the training options: the CLI's options, their help
and which algorithms they apply to come from its fields; one reader for every mapping."""

import dataclasses

import pytest

from bcrl import ConfigError, TrainConfig
from bcrl.cli import build_parser, main
from bcrl.config import ADDED_FIELDS, check_fields, parse_seeds


def _train_parser():
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    return sub.choices["train"]


def test_every_field_has_help_and_says_where_it_applies():
    for f in dataclasses.fields(TrainConfig):
        assert TrainConfig.help(f.name), f.name
        applies = TrainConfig.applies(f.name)
        assert applies and set(applies) <= set(
            ("reinforce", "reinforce-baseline", "a2c", "ppo", "dqn", "dqn-ebu", "sac")
        ), f.name


def test_every_field_is_a_train_option_with_the_fields_help():
    options = {a.dest: a for a in _train_parser()._actions}
    for f in dataclasses.fields(TrainConfig):
        assert f.name in options, f"bcrl train has no option for {f.name}"
        assert TrainConfig.help(f.name) in (options[f.name].help or ""), f.name


def test_boolean_fields_are_flags(tmp_path):
    """--diagnostics took a value before, and every value was refused ('got 1')."""
    out = tmp_path / "run"
    code = main(
        [
            "train",
            "--env",
            "gymnax:CartPole-v1",
            "--hidden",
            "8",
            "--episodes",
            "2",
            "--diagnostics",
            "--out",
            str(out),
            "--no-progress",
        ]
    )
    assert code == 0
    import json

    assert json.loads((out / "config.json").read_text())["config"]["diagnostics"] is True


def test_an_option_the_algo_ignores_gets_a_notice(tmp_path, capsys):
    code = main(
        [
            "train",
            "--env",
            "gymnax:CartPole-v1",
            "--algo",
            "reinforce",
            "--hidden",
            "8",
            "--episodes",
            "1",
            "--entropy-coef",
            "0.1",
            "--out",
            str(tmp_path / "r"),
            "--no-progress",
        ]
    )
    assert code == 0
    err = capsys.readouterr().err
    assert "--entropy-coef applies to a2c, ppo, not to algo reinforce; ignored" in err


def test_from_mapping_is_the_one_reader():
    cfg = TrainConfig.from_mapping({"hidden": [8, 8], "seeds": "0-2", "lr": 3e-5})
    assert cfg.hidden == (8, 8) and cfg.seeds == (0, 1, 2) and cfg.lr == 3e-5
    with pytest.raises(ConfigError, match=r"spec\.toml \[defaults\]: unknown field 'lrr'"):
        TrainConfig.from_mapping({"lrr": 1}, where="spec.toml [defaults]")
    with pytest.raises(ConfigError, match=r"^x: lr must be a positive number"):
        TrainConfig.from_mapping({"lr": -1.0}, where="x")
    # the old name still reads
    assert TrainConfig.from_dict({"lr": 1e-3}).lr == 1e-3


def test_check_fields_names_the_first_unknown_field_and_what_is_allowed():
    check_fields("w", {"a": 1}, {"a", "b"})
    with pytest.raises(ConfigError, match=r"^w: unknown field 'c'; allowed: a, b$"):
        check_fields("w", {"c": 1, "a": 2}, {"a", "b"})


@pytest.mark.parametrize(
    "value,seeds",
    [("0-2", (0, 1, 2)), ("3", (3,)), ("0,4,7", (0, 4, 7)), ([5, 1], (5, 1)), ((2,), (2,))],
)
def test_parse_seeds_reads_text_and_lists(value, seeds):
    assert parse_seeds(value) == seeds


@pytest.mark.parametrize("value", [[], [1, 1], [-1], ["a"], [True], "1-0", 2.5])
def test_parse_seeds_refuses_bad_seeds(value):
    with pytest.raises(ConfigError):
        parse_seeds(value)


def test_tune_seeds_may_be_written_as_a_range():
    from bcrl.experiments.tuning import Tune

    assert Tune.parse("s", {"lrs": [1e-4], "seeds": "100-104"}).seeds == tuple(range(100, 105))


def test_added_fields_stay_frozen():
    """A store key omits an ADDED_FIELDS field at its default; taking one out of the list, or
    adding a field without listing it, renames every stored run (test_pinned checks them)."""
    first_fields = {
        "env", "algo", "order", "granularity", "normalize_returns", "gamma",
        "discount_policy_gradient", "optimizer", "lr", "value_lr", "hidden", "activation",
        "episodes", "seeds", "episodes_per_call", "seed_batch",
    }  # fmt: skip
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    assert names - first_fields == set(ADDED_FIELDS)


def test_names_say_what_they_hold():
    import jax

    from bcrl import envs
    from bcrl.algos import acting_network, make_algorithm
    from bcrl.core.order import Granularity

    spec = envs.resolve("gymnax:CartPole-v1")
    dqn = make_algorithm(TrainConfig(algo="dqn", order="forward", granularity="chunk:4"), spec)
    state = dqn.init(jax.random.PRNGKey(0))
    assert set(state.params) == {"q"} and dqn.acting == acting_network(dqn.cfg) == "q"
    assert dqn.minibatch_size == 4
    assert Granularity.parse("chunk:4").steps_per_update == 4
    # 0.2.0 retired the old names
    assert not hasattr(Granularity.parse("chunk:4"), "chunk_size")
    assert not hasattr(dqn, "logits") and not hasattr(TrainConfig(), "critic_lr")
