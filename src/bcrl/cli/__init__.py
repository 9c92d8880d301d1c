"""`bcrl` command line: parsing and printing only; the work is in the Python API.

One job: turning argv into calls of `bcrl.api` and results into lines, importing nothing
heavy (`bcrl --help` in 0.06 s). `options` holds argparse, the option tables built from
`TrainConfig`'s and `ExecOptions`' fields and the error contract (one line, exit 2, before any
work); `commands` the subcommands, each one call into `bcrl.api` and its printing; `parser`
the table of subcommands; this module `main`, with Ctrl-C, full disks and skipped runs."""

from __future__ import annotations

import sys
from pathlib import Path

from bcrl.cli.commands import _INTERRUPT, _progress_bar
from bcrl.cli.options import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    _agent_seeds,
    _rates,
    _seed_list,
    _train_seeds,
    _version,
    in_flags,
    option_names,
)
from bcrl.cli.parser import _commands, build_parser
from bcrl.errors import ConfigError
from bcrl.io import skipped

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_INTERRUPTED",
    "_agent_seeds",
    "_progress_bar",
    "_rates",
    "_seed_list",
    "_train_seeds",
    "build_parser",
    "main",
]


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        print(_version())
        return 0
    if args.command is None:
        print("usage: bcrl COMMAND [options]   (bcrl COMMAND --help for each)\n\ncommands:")
        for name, help_text in _commands(parser):
            print(f"  {name:<10} {help_text}")
        return 0
    skipped.reset()  # what an earlier call in this process skipped is not this one's
    previous = _on_sigterm()
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"bcrl: error: {in_flags(str(e), option_names(parser))}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as e:  # Ctrl-C, or SIGTERM (Terminated): workers stop with it
        terminated = isinstance(e, Terminated)
        print(_interrupted_line(args.command, terminated), file=sys.stderr)
        return EXIT_TERMINATED if terminated else EXIT_INTERRUPTED
    except OSError as e:
        import errno

        if e.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EFBIG):
            raise
        where = f" writing {e.filename}" if e.filename else ""
        print(
            f"bcrl: error: {e.strerror}{where}; files are written whole or not at all, so "
            "what was stored before is intact",
            file=sys.stderr,
        )
        return 1
    finally:
        _restore_sigterm(previous)
        _say_skipped()


EXIT_TERMINATED = 143  # 128 + SIGTERM


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so it stops as Ctrl-C does: the line, the exit
    code, worker processes stopped and their resources released."""


def _on_sigterm():
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None  # signal handlers belong to the main thread only

    def raise_terminated(signum, frame):
        raise Terminated()

    return signal.signal(signal.SIGTERM, raise_terminated)


def _restore_sigterm(previous) -> None:
    import signal

    if previous is not None:
        signal.signal(signal.SIGTERM, previous)


def _say_skipped() -> None:
    """One closing line on the runs skipped as damaged (each was also named as it was met)."""
    line = skipped.summary()
    if line:
        print(line, file=sys.stderr)
    skipped.reset()  # per command, where main is called more than once


def _interrupted_line(command: str | None = None, terminated: bool = False) -> str:
    what = "terminated (SIGTERM)" if terminated else "interrupted"
    if command in ("sweep", "reproduce", "compare", "search"):
        return (
            f"bcrl: {what}; every finished run is stored (a batch in flight resumes from its "
            "checkpoint); rerun the same command to do the rest"
        )
    if command != "train":
        return f"bcrl: {what}"
    where = f" at episode {_INTERRUPT['episode']}" if _INTERRUPT["episode"] is not None else ""
    ckpt = _INTERRUPT["checkpoint"]
    if ckpt is not None and Path(ckpt).is_dir() and any(Path(ckpt).iterdir()):
        return (
            f"bcrl: {what}{where}; checkpoint in {ckpt}; rerun the same command with "
            "--resume to go on"
        )
    return f"bcrl: {what}{where}; nothing was saved (--checkpoint-every N saves as it goes)"
