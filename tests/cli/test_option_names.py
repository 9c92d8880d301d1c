"""Names people type (#47 item 2): `--seed N` beside `--seeds`, `--total-timesteps` for
`--total-steps`, and no prefix of an option accepted (an option added later would make it
ambiguous, breaking command lines that worked)."""

import argparse

import pytest

from bcrl.cli import build_parser, main


def _subparsers(parser):
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices


def test_no_parser_takes_a_prefix_of_an_option():
    parser = build_parser()
    assert parser.allow_abbrev is False
    assert all(p.allow_abbrev is False for p in _subparsers(parser).values())


@pytest.mark.parametrize("argv", [["train", "--epi", "3", "--out", "o"],
                                  ["train", "--total", "5", "--out", "o"],
                                  ["sweep", "s.toml", "--out", "o", "--work", "2"]])  # fmt: skip
def test_a_prefix_is_refused_in_one_line(argv, capsys):
    with pytest.raises(SystemExit) as e:
        main(argv)
    assert e.value.code == 2
    assert "unrecognized arguments" in capsys.readouterr().err


def test_seed_and_total_timesteps(tmp_path, capsys):
    args = ["train", "--env", "gymnax:CartPole-v1", "--hidden", "8", "--no-progress"]
    assert main([*args, "--seed", "3", "--episodes", "2", "--out", str(tmp_path / "a")]) == 0
    assert "seed 3:" in capsys.readouterr().out
    assert main([*args, "--total-timesteps", "60", "--out", str(tmp_path / "b")]) == 0
    assert "(60 env steps)" in capsys.readouterr().out
    assert main([*args, "--seed", "3", "--seeds", "0-1", "--out", str(tmp_path / "c")]) == 2
    assert "give one of --seed, --seeds and --num-seeds" in capsys.readouterr().err
    assert not (tmp_path / "c").exists()


def test_no_help_line_gives_its_default_twice(capsys):
    for name, sub in _subparsers(build_parser()).items():
        text = sub.format_help()
        for line in text.split("  -")[1:]:
            assert line.count("(default:") <= 1, (name, line)
    report = _subparsers(build_parser())["report"].format_help()
    assert "compare" in report and "search" in report


def _messages_below_the_cli():
    """Every string constant inside a ConfigError(...) of a module below the CLI."""
    import ast
    from pathlib import Path

    import bcrl

    src = Path(bcrl.__file__).parent
    for path in sorted(src.rglob("*.py")):
        if path.relative_to(src).parts[0] == "cli":
            continue
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "ConfigError":
                inside = {id(c) for s in ast.walk(node) if isinstance(s, ast.JoinedStr)
                          for c in s.values}  # fmt: skip
                for sub in ast.walk(node):
                    if isinstance(sub, ast.JoinedStr):  # an f-string: its text, {} for values
                        yield (
                            path.name,
                            "".join(
                                v.value if isinstance(v, ast.Constant) else "{}" for v in sub.values
                            ),
                        )
                    elif (
                        isinstance(sub, ast.Constant)
                        and isinstance(sub.value, str)
                        and id(sub) not in inside
                    ):
                        yield path.name, sub.value


def test_errors_below_the_cli_name_parameters_and_the_cli_names_their_flags():
    """Below the CLI an error names a parameter as Python passes it (`checkpoint_every`), never
    a flag; each such name is one the CLI turns into its option (one mapping, from argparse)."""
    import re

    from bcrl.cli import build_parser
    from bcrl.cli.options import PARAMETER, in_flags, option_names

    names = option_names(build_parser())
    flags, unmapped = [], []
    for where, text in _messages_below_the_cli():
        outside_quotes = re.sub(r"`[^`]*\s[^`]*`", "", text)  # quoted command lines may say --x
        flags += [f"{where}: {text!r}" for _ in re.finditer(r"(?<![\w-])--[a-z]", outside_quotes)]
        unmapped += [f"{where}: {m}" for m in PARAMETER.findall(text) if m not in names]
    assert not flags, flags
    assert not unmapped, unmapped
    assert names["checkpoint_every"] == "--checkpoint-every"
    said = "`resume` needs `checkpoint_every` N; see `bcrl evaluate`"
    assert in_flags(said, names) == "--resume needs --checkpoint-every N; see `bcrl evaluate`"


def test_the_api_names_the_parameter_and_the_cli_the_flag(tmp_path, capsys):
    import pytest

    import bcrl
    from bcrl.cli import main
    from bcrl.errors import ConfigError

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=2, hidden=(8,))
    with pytest.raises(ConfigError, match=r"^`resume` needs `checkpoint_every` N "):
        bcrl.train_to(tmp_path / "a", cfg, resume=True)
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--resume"]
    assert main([*args, "--out", str(tmp_path / "b")]) == 2
    assert capsys.readouterr().err.startswith("bcrl: error: --resume needs --checkpoint-every N ")
    assert not (tmp_path / "a").exists() and not (tmp_path / "b").exists()
