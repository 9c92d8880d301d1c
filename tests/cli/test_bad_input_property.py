"""#13: generated invalid inputs to `bcrl train` and to sweep specs all give exit 2, one line,
no traceback, and leave no file behind (bounded examples, under a minute)."""

import math
import os
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bcrl.cli import main

BAD_TRAIN = st.one_of(
    st.tuples(
        st.just("--seeds"), st.sampled_from(["-1", "a", "3-1", "0,0", "2147483648", "1-", ","])
    ),
    st.tuples(st.just("--episodes"), st.sampled_from(["0", "-3", "1e3", "x", "1000000000000"])),
    st.tuples(st.just("--lr"), st.sampled_from(["0", "-1e-3", "nan", "inf", "x"])),
    st.tuples(st.just("--gamma"), st.sampled_from(["-0.1", "1.5", "nan"])),
    st.tuples(st.just("--hidden"), st.sampled_from(["0", "-4", "8,", "a", "100000,100000"])),
    st.tuples(
        st.just("--order"), st.sampled_from(["sideways", "anneal:", "anneal:0", "forward:3"])
    ),
    st.tuples(st.just("--granularity"), st.sampled_from(["chunk:0", "chunk", "steps", ""])),
    st.tuples(st.just("--algo"), st.sampled_from(["sac", "", "DQN"])),
    st.tuples(st.just("--env"), st.sampled_from(["NoSuch-v0", "gymnax:NoSuch-v0", "evilmod:X-v0"])),
    st.tuples(st.just("--seed-batch"), st.sampled_from(["0", "-2"])),
    st.tuples(st.just("--epsilon-start"), st.sampled_from(["2", "-1"])),
    st.tuples(st.just("--num-seeds"), st.sampled_from(["0", "-1", "1000000"])),
)


# #24's input classes, generated: digits of other scripts and superscripts where a count
# goes, integers past int32, rates that float32 rounds to 0 or inf, names past 255 bytes
OTHER_DIGITS = st.text(
    st.characters(categories=["Nd", "No"]).filter(lambda c: not c.isascii()),
    min_size=1,
    max_size=3,
)
HUGE = st.integers(2**31, 2**80).map(str)
GENERATED = st.one_of(
    st.tuples(st.just("--order"), st.builds("anneal:{}".format, st.one_of(OTHER_DIGITS, HUGE))),
    st.tuples(st.just("--order"), st.builds("backward-then-forward:{}".format, OTHER_DIGITS)),
    st.tuples(
        st.just("--granularity"), st.builds("chunk:{}".format, st.one_of(OTHER_DIGITS, HUGE))
    ),
    st.tuples(st.just("--seeds"), st.one_of(OTHER_DIGITS, HUGE)),
    st.tuples(st.just("--hidden"), OTHER_DIGITS),
    st.tuples(
        st.just("--lr"),
        st.one_of(
            st.floats(min_value=1e-320, max_value=1e-46, exclude_min=False), st.floats(4e38, 1e308)
        ).map(repr),
    ),
    st.tuples(st.just("--env"), st.builds("gymnax:DeepSea-bsuite?size={}".format, OTHER_DIGITS)),
)


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(bad=GENERATED)
def test_generated_bad_inputs_of_the_classes_that_once_broke(bad, capsys):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        _check(
            ["train", *bad, "--episodes", "1", "--out", str(out), "--no-progress"], capsys, Path(d)
        )


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(n=st.integers(256, 600))
def test_a_path_name_past_255_bytes_is_refused(n, capsys):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / ("x" * n)
        _check(["train", "--episodes", "1", "--out", str(out), "--no-progress"], capsys, Path(d))


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(junk=st.binary(min_size=1, max_size=20).filter(lambda b: not _utf8(b)))
def test_a_spec_file_that_is_not_utf8_is_refused(junk, capsys):
    with tempfile.TemporaryDirectory() as d:
        spec = Path(d) / "spec" / "sw.toml"
        spec.parent.mkdir()
        (Path(d) / "out").mkdir()
        spec.write_bytes(b'name = "' + junk + b'"\n')
        _check(["sweep", str(spec), "--out", str(Path(d) / "out" / "o")], capsys, Path(d) / "out")
        _check(
            ["reproduce", str(spec), "--out", str(Path(d) / "out" / "o")], capsys, Path(d) / "out"
        )


def _utf8(b: bytes) -> bool:
    try:
        b.decode("utf-8")
        return True
    except UnicodeDecodeError:
        return False


def _check(argv, capsys, folder: Path):
    capsys.readouterr()
    try:
        code = main(argv)
    except SystemExit as e:  # argparse's own errors exit from parse_args
        code = e.code
    assert code == 2, argv
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("bcrl: error:"), (argv, err)
    assert "Traceback" not in err
    assert not any(folder.iterdir()), (argv, list(folder.iterdir()))


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(bad=BAD_TRAIN, env=st.sampled_from(["gymnax:CartPole-v1", "CartPole-v1"]))
def test_invalid_train_arguments(bad, env, capsys):
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "out"
        argv = ["train", "--env", env, *bad, "--out", str(out), "--no-progress"]
        if bad[0] == "--env":
            argv = ["train", *bad, "--out", str(out), "--no-progress"]
        _check(argv, capsys, Path(d))


BAD_FIELD = st.sampled_from(
    [
        'lr = "fast"',
        "lr = -1.0",
        "episodes = 0",
        "episodes = 2.5",
        'normalize_returns = "no"',
        "normalize_returns = [false]",
        "epsilon_start = true",
        "hidden = [8, 0]",
        'order = "up"',
        'env = "evilmod:X-v0"',
        "colour = 1",
        "seed_batch = 0",
        'granularity = "chunk:0"',
    ]
)


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(field=BAD_FIELD, where=st.sampled_from(["base", "grid"]))
def test_invalid_sweep_specs(field, where, capsys):
    name, _, value = field.partition(" = ")
    line = field if where == "base" else f"{name} = [{value}]"
    base = 'env = "gymnax:CartPole-v1"\nepisodes = 2\n' + (line + "\n" if where == "base" else "")
    grid = "gamma = [0.99]\n" + (line + "\n" if where == "grid" else "")
    with tempfile.TemporaryDirectory() as d:
        spec = Path(d) / "s.toml"
        spec.write_text(f'name = "s"\n[base]\n{base}[grid]\n{grid}')
        out = Path(d) / "out"
        _check(["sweep", str(spec), "--out", str(out)], capsys, _Only(out))


class _Only:
    """The folder `--out` names must not be created; the spec beside it is the test's own."""

    def __init__(self, out: Path):
        self.out = out

    def iterdir(self):
        return iter([self.out] if os.path.exists(self.out) else [])


@pytest.mark.parametrize("argv", [["train", "--seeds", "0-2", "--num-seeds", "2"]])
def test_conflicting_seed_options(argv, capsys, tmp_path):
    _check([*argv, "--out", str(tmp_path / "o")], capsys, tmp_path)


# #44: every float option checked after its float32 conversion, every integer option bounded
FLOAT_OPTIONS = {  # option -> an algorithm it applies to
    "gamma": "reinforce-baseline",
    "entropy-coef": "a2c",
    "gae-lambda": "ppo",
    "max-grad-norm": "reinforce-baseline",
    "epsilon-start": "dqn-ebu",
    "epsilon-end": "dqn-ebu",
    "ebu-beta": "dqn-ebu",
    "tau": "sac",
    "clip-eps": "ppo",
}
FLOAT32_BAD = st.one_of(
    st.floats(min_value=1e-320, max_value=1.1e-38),  # 0 or subnormal in float32
    st.floats(min_value=3.5e38, max_value=1e308),  # inf in float32
    st.just(math.inf),
).map(repr)
INT_OPTIONS = (
    "n-steps", "epochs", "buffer-episodes", "warmup-episodes", "replay-ratio", "target-every",
    "epsilon-episodes", "eval-every", "eval-episodes",
)  # fmt: skip


@settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(option=st.sampled_from(sorted(FLOAT_OPTIONS)), value=FLOAT32_BAD)
def test_float_options_that_float32_would_change_are_refused(option, value, capsys):
    algo = FLOAT_OPTIONS[option]
    env = "gymnax:Pendulum-v1" if algo == "sac" else "gymnax:CartPole-v1"
    with tempfile.TemporaryDirectory() as d:
        argv = ["train", "--env", env, "--algo", algo, "--order", "forward", f"--{option}", value]
        _check([*argv, "--episodes", "1", "--out", str(Path(d) / "o")], capsys, Path(d))


@settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(
    option=st.sampled_from(INT_OPTIONS),
    value=st.one_of(st.integers(2**31 - 1, 2**80), st.sampled_from(["1_0", "\u0661\u0662"])),
)
def test_integer_options_past_their_bound_or_in_other_digits_are_refused(option, value, capsys):
    with tempfile.TemporaryDirectory() as d:
        argv = ["train", "--env", "gymnax:CartPole-v1", f"--{option}", str(value)]
        _check([*argv, "--episodes", "1", "--out", str(Path(d) / "o")], capsys, Path(d))


def test_the_refusal_names_the_option_and_the_range():
    from bcrl.config import INT_RANGES, TrainConfig
    from bcrl.errors import ConfigError

    with pytest.raises(ConfigError, match=r"gamma 1e-320 is 0.0 in float32.*give 0 or at least"):
        TrainConfig(gamma=1e-320)
    with pytest.raises(ConfigError, match=r"max-grad-norm 1e\+308 is inf in float32"):
        TrainConfig(max_grad_norm=1e308)
    with pytest.raises(ConfigError, match=r"entropy_coef must be in \[0.0, inf\]"):
        TrainConfig(algo="a2c", entropy_coef=math.nan)
    for name, (low, high) in INT_RANGES.items():
        TrainConfig(**{name: high})  # the bounds themselves are accepted
        with pytest.raises(
            ConfigError, match=rf"{name} must be an integer in \[{low:,}, {high:,}\]"
        ):
            TrainConfig(**{name: high + 1})
    TrainConfig(gamma=0.0, entropy_coef=0.0)  # zero itself stays allowed
