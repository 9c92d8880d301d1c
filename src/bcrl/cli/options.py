"""The command line's options: argparse that refuses in one line, the option tables built from
`TrainConfig`'s and `ExecOptions`' fields, and argv's values turned into checked ones (seeds,
rates, the old forms with their notices), before anything heavy loads."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from pathlib import Path

from bcrl.config import MAX_SEEDS, ExecOptions, TrainConfig, parse_hidden, parse_seeds
from bcrl.errors import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it

PARAMETER = re.compile(r"`([a-z][a-z0-9_]*)`")  # how an error below the CLI names one


def option_names(parser: argparse.ArgumentParser) -> dict[str, str]:
    """Each parameter an option sets (its dest) -> the option, over every subcommand:
    checkpoint_every -> --checkpoint-every."""
    names: dict[str, str] = {}
    todo = [parser]
    while todo:
        p = todo.pop(0)
        for a in p._actions:
            if isinstance(a, argparse._SubParsersAction):
                todo.extend(a.choices.values())
            elif a.option_strings:
                names.setdefault(a.dest, next(s for s in a.option_strings if s[:2] == "--"))
    return names


def in_flags(message: str, names: dict[str, str]) -> str:
    """An error raised below the CLI names parameters as a Python caller passes them
    (`checkpoint_every`); on the command line it names the options (--checkpoint-every)."""
    return PARAMETER.sub(lambda m: names.get(m.group(1), m.group(0)), message)


class _Help(argparse.HelpFormatter):
    """Every option's help ends with its default (unless it has none or says it already)."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if (
            "%(default)" in text
            or d is None
            or d is False
            or d is argparse.SUPPRESS
            or d == []
            or d == ""
            or not action.option_strings
        ):  # identity, not ==: 0 and 0.0 are defaults worth showing (0.0 == False)
            return text
        return f"{text} (default: %(default)s)".lstrip()


class _Parser(argparse.ArgumentParser):
    """argparse that exits with code 2 and a one-line message (its default exit code is 2 too,
    but it prints the whole usage), and shows each option's default in --help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Help)
        # no prefix of an option stands for it: "--seed" was taken for "--seeds" until an
        # option beginning the same way made it ambiguous (an added option broke command lines)
        kwargs.setdefault("allow_abbrev", False)
        super().__init__(*args, **kwargs)

    def error(self, message):
        print(f"bcrl: error: {message}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT)


def _version() -> str:
    from bcrl.io.provenance import versions

    v = versions()
    libs = ", ".join(f"{k} {v[k]}" for k in ("jax", "gymnax", "gymnasium", "flax", "optax"))
    return f"bcrl {v['bcrl']} (commit {v['git_commit'] or 'unknown'}); {libs}"


def _notice(text: str) -> None:
    print(f"bcrl: notice: {text}", file=sys.stderr)


def _float(text: str) -> float:
    """A number in ASCII (float() also takes '1_0' and other scripts' digits)."""
    try:
        if not text.isascii() or "_" in text:
            raise ValueError
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number in digits 0-9: {text!r}") from None


def _int(text: str) -> int:
    """An integer in ASCII digits, with an optional sign (int() also takes '1_0' and other
    scripts' digits); its range is the option's own check."""
    body = text[1:] if text[:1] in "+-" else text
    if not (body.isascii() and body.isdigit()):
        raise argparse.ArgumentTypeError(f"not a whole number in digits 0-9: {text!r}")
    return int(text)


def _whole(text: str, least: int) -> int:
    """A whole number written in ASCII digits (int() also takes '1_0' and other scripts'
    digits), at least `least`."""
    if not (text.isascii() and text.isdigit()) or int(text) < least:
        raise argparse.ArgumentTypeError(
            f"write a whole number of at least {least} in digits 0-9, got {text!r}"
        )
    return int(text)


def _positive_int(text: str) -> int:
    return _whole(text, 1)


def _count_int(text: str) -> int:
    return _whole(text, 0)


# Options with a command-line form of their own: hidden sizes as text, seeds as text or a
# count, and the order, which `compare` replaces by --orders.
_OWN_FORM = ("hidden", "seeds", "order")


def _rates(text: str) -> float | dict[str, float]:
    """compare's --lr / --value-lr: one rate for every order ('1e-4'), or one per order
    ('forward=3e-5,backward=1e-4'), for comparing at rates known from a tuning."""
    if "=" not in text:
        return _float(text)
    rates = {}
    for part in text.split(","):
        order, sep, value = part.partition("=")
        if not sep or not order.strip():
            raise argparse.ArgumentTypeError(
                f"write ORDER=RATE,... (e.g. forward=3e-5), got {text!r}"
            )
        rates[order.strip()] = _float(value)
    return rates


def _add_train_options(p: argparse.ArgumentParser, with_order: bool = True) -> None:
    """One option per TrainConfig field, with the field's default and help (prefixed by the
    algorithms it applies to where it does not apply to all)."""
    from bcrl.config import ALGOS

    for f in dataclasses.fields(TrainConfig):
        if f.name == "order" and not with_order:
            continue
        flag = "--" + f.name.replace("_", "-")
        text = TrainConfig.help(f.name)
        applies = TrainConfig.applies(f.name)
        if applies != ALGOS:
            text = f"[{', '.join(applies)}] {text}"
        if f.name == "hidden":
            p.add_argument(flag, default=",".join(map(str, TrainConfig().hidden)), help=text)
        elif f.name == "seeds":
            # compare: None, so --tune can default to 0-9
            p.add_argument(flag, default="0" if with_order else None, help=text)
            p.add_argument(
                "--num-seeds",
                type=_int,
                default=None,
                help="N seeds, 0 .. N-1 (instead of --seeds)",
            )
            if with_order:  # train: one seed, as SB3 and CleanRL spell it
                p.add_argument(
                    "--seed", type=_int, default=None, help="one seed N (the same as --seeds N)"
                )
        elif str(f.type) == "bool":
            p.add_argument(flag, action="store_true", help=text)
        elif f.name == "total_steps":  # also under the name SB3's learn() gives it
            p.add_argument(flag, "--total-timesteps", type=_int, default=None, help=text)
        elif f.name in ("lr", "value_lr") and not with_order:  # compare: a rate per order
            p.add_argument(
                flag,
                type=_rates,
                default=f.default,
                help=f"{text}; or one per order: forward=3e-5,backward=1e-4",
            )
        else:
            p.add_argument(flag, type=_argv_type(f), default=f.default, help=text)
    _add_progress_options(p)


def _add_progress_options(p: argparse.ArgumentParser) -> None:
    """The progress bar shows where someone watches (stderr a terminal), as bcrl.train does;
    --progress shows it anyway (a log file), --no-progress never."""
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--progress",
        action="store_true",
        help="a progress bar even when stderr is not a terminal (default: only on a terminal)",
    )


def shows_progress(args) -> bool:
    return not args.no_progress and (args.progress or sys.stderr.isatty())


def _config(args, **override) -> TrainConfig:
    fields = {
        f.name: getattr(args, f.name)
        for f in dataclasses.fields(TrainConfig)
        if f.name not in _OWN_FORM
    }
    fields.update(order=args.order, hidden=parse_hidden(args.hidden), seeds=_train_seeds(args))
    fields.update(override)
    cfg = TrainConfig(**fields)
    for name in cfg.ignored_options():
        flag = "--" + name.replace("_", "-")
        _notice(
            f"{flag} applies to {', '.join(TrainConfig.applies(name))}, not to algo "
            f"{cfg.algo}; ignored"
        )
    return cfg


def _train_seeds(args) -> tuple[int, ...]:
    seed = getattr(args, "seed", None)
    if seed is not None:
        if args.num_seeds is not None or args.seeds not in ("0", None):
            raise ConfigError("give one of --seed, --seeds and --num-seeds")
        return parse_seeds(str(seed))
    if args.num_seeds is None:
        return parse_seeds(args.seeds)
    if args.seeds not in ("0", None):
        raise ConfigError("give --seeds or --num-seeds, not both")
    return _num_seeds(args.num_seeds)


def _positive_rate(flag: str, text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not v > 0 or v == float("inf"):
        raise ConfigError(f"{flag} takes positive rates, comma-separated; got {text!r}")
    return v


def _num_seeds(n: int) -> tuple[int, ...]:
    if not 1 <= n <= MAX_SEEDS:
        raise ConfigError(f"--num-seeds must be in [1, {MAX_SEEDS:,}], got {n}")
    return tuple(range(n))


def _seed_list(args, default: tuple[int, ...]) -> tuple[int, ...]:
    """reproduce's evaluation seeds: --num-seeds N, or --seeds as a range or list ('0-4',
    '0,3'), as in `train`; a bare number is the old count form ('10': seeds 0..9)."""
    if args.num_seeds is not None:
        if args.seeds is not None:
            raise ConfigError("give --seeds or --num-seeds, not both")
        return _num_seeds(args.num_seeds)
    text = args.seeds
    if text is None:
        return default
    if text.isascii() and text.isdigit():
        if int(text) < 1:
            raise ConfigError(f"--seeds must be at least 1, got {text!r}")
        _notice(
            f"--seeds {text} is read as a count (seeds 0-{int(text) - 1}), as before; write "
            f"--num-seeds {text}, or --seeds {text}-{text} for seed {text} alone"
        )
        return _num_seeds(int(text))
    return parse_seeds(text)


def _agent_seeds(args) -> tuple[int | None, int]:
    """(trained seed, RNG seed) from --agent-seed/--seed, and the old --seed/--eval-seed."""
    if args.eval_seed is not None:
        _notice("--eval-seed is now --seed (the episodes' RNG); --agent-seed picks the policy")
        if args.seed is not None and args.agent_seed is None:
            return args.seed, args.eval_seed  # the old pair: --seed was the trained seed
        return args.agent_seed, args.eval_seed
    if args.seed is not None and args.agent_seed is None and args.seed in _saved_seeds(args.path):
        # only where the old meaning (a trained seed's policy) could have been meant
        _notice(
            f"--seed {args.seed} seeds the episodes' RNG; to pick a trained seed's policy, "
            "use --agent-seed (--seed did that before)"
        )
    return args.agent_seed, 0 if args.seed is None else args.seed


def _saved_seeds(folder) -> list[int]:
    """The seeds a saved agent holds, read only to decide on a notice (load verifies them)."""
    import json

    try:
        seeds = json.loads((Path(folder) / "agent.json").read_text()).get("seeds", [])
    except (OSError, ValueError, AttributeError):
        return []
    return seeds if isinstance(seeds, list) and len(seeds) > 1 else []


def _argv_type(f: dataclasses.Field):
    """How argv's text becomes a field's value: by the field's annotation (an optional field
    as its type; a missing option keeps the default)."""
    base = str(f.type).removesuffix(" | None")
    try:
        return {"str": str, "int": _int, "float": _float}[base]
    except KeyError:
        raise TypeError(f"no command-line type for {f.name}: {f.type}") from None


FLAG, REQUIRED, INT = {"action": "store_true"}, {"required": True}, {"type": _int, "default": None}
AGENT = ("path", "a folder given to `train --save`")
AGENT_SEED = ("--agent-seed", "which trained seed's policy (default: first)", INT)
EXEC_SWEEP = ("backend", "address", "workers", "max_configs", "seed_batch")


def _add(p: argparse.ArgumentParser, *options: tuple) -> None:
    """Options as (flags, help) or (flags, help, argparse keywords)."""
    for flags, text, *kw in options:
        p.add_argument(*flags.split(), help=text, **(kw[0] if kw else {}))


def _add_exec_options(p: argparse.ArgumentParser, *names: str, **defaults) -> None:
    """One option per named ExecOptions field, with its default (or the command's own) and
    help; `seed_batch` also brings --no-progress and --progress."""
    for f in dataclasses.fields(ExecOptions):
        if f.name in names:
            kind = _argv_type(f)
            default = defaults.get(f.name, f.default)
            text = defaults.get(f.name + "_help", ExecOptions.help(f.name))
            p.add_argument("--" + f.name.replace("_", "-"), type=kind, default=default, help=text)
    if "seed_batch" in names:
        _add_progress_options(p)


def _exec(args, *names: str) -> dict:
    return {n: getattr(args, n) for n in names}
