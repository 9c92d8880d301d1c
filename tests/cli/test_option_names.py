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
