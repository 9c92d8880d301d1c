"""The `bcrl` parser: the subcommands, their options and help, in one table."""

from __future__ import annotations

import argparse

from bcrl.cli.commands import (
    cmd_compare,
    cmd_evaluate,
    cmd_export,
    cmd_export_agent,
    cmd_plot,
    cmd_render,
    cmd_report,
    cmd_reproduce,
    cmd_search,
    cmd_sweep,
    cmd_train,
    cmd_verify,
)
from bcrl.cli.options import (
    AGENT,
    AGENT_SEED,
    EXEC_SWEEP,
    FLAG,
    INT,
    REQUIRED,
    _add,
    _add_exec_options,
    _add_train_options,
    _count_int,
    _float,
    _int,
    _Parser,
    _positive_int,
)
from bcrl.config import TrainConfig

TRUST_UNSEALED = (
    "--trust-unsealed",
    "load an agent saved without a seal (before agents were sealed), unverified",
    FLAG,
)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="bcrl", description="Backward curriculum reinforcement learning")
    _add(parser, ("--version", "bcrl, its commit and its main libraries' versions", FLAG))
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    def command(name: str, text: str, func, *options: tuple, **defaults):
        p = sub.add_parser(name, help=text)
        _add(p, *options)
        p.set_defaults(func=func, **defaults)
        return p

    p = command("train", "train one config over a batch of seeds", cmd_train)
    _add_train_options(p)
    _add(
        p,
        ("--out", "folder for metrics.parquet and config.json", REQUIRED),
        ("--save", "also save each seed's final policy in this folder"),
        ("--save-every", "with --save: also save the policies every N episodes, in "
         "SAVE/episode_N", INT),
        ("--tensorboard", "log per-episode return, length, losses and gradient norms here, "
         "per seed"),
        ("--wandb", "log the same per-episode keys to Weights & Biases, one run per seed "
         "(WANDB_MODE=offline keeps them on disk)", {"metavar": "PROJECT"}),
        ("--csv", "log the same keys to a CSV file, one row per seed, episode and metric (with "
         "--tensorboard and --wandb or alone)", {"metavar": "FILE"}),
        ("--checkpoint-every", "save parameters, optimizer state, RNG and metrics to "
         "OUT/checkpoints every N episodes", INT),
        ("--resume", "continue from OUT/checkpoints; the metrics equal an uninterrupted run; "
         "with a larger --episodes, a finished run trains on", FLAG),
        ("--restart", "discard OUT/checkpoints and train from the start", FLAG),
        ("--overwrite", "replace the run of another config that OUT holds (refused without)",
         FLAG),
    )  # fmt: skip
    agent = (
        ("--env", "default: the env it was trained on"),
        (
            "--deterministic",
            "take the most likely action (without it actions are sampled "
            "from the policy; SB3's evaluate_policy is greedy by default)",
            FLAG,
        ),
        AGENT_SEED,
        TRUST_UNSEALED,
        ("--eval-seed", argparse.SUPPRESS, INT),  # the old name of --seed
    )
    command(
        "evaluate", "evaluate a policy saved with `train --save`", cmd_evaluate, AGENT, *agent,
        ("--episodes", "number of evaluation episodes", {"type": _int, "default": 100}),
        ("--seed", "seed of the evaluation episodes (default: 0)", INT),
    )  # fmt: skip
    command(
        "render", "record a saved policy playing, as a GIF or MP4", cmd_render, AGENT, *agent,
        ("--out", "a .gif or .mp4 file", {"default": "agent.gif"}),
        ("--episodes", "number of recorded episodes", {"type": _int, "default": 1}),
        ("--seed", "seed of the recorded episodes (default: 0)", INT),
        ("--fps", "frames per second of the video", {"type": _int, "default": 30}),
    )  # fmt: skip
    command(
        "export-agent", "a saved policy as an ONNX model (obs -> output, greedy action)",
        cmd_export_agent, AGENT, ("--out", "the model file, FILE.onnx", REQUIRED),
        ("--format", "onnx (the only one; the `onnx` extra)", {"default": "onnx"}), AGENT_SEED,
        TRUST_UNSEALED,
    )  # fmt: skip
    command(
        "plot", "learning curves of finished `train` runs", cmd_plot,
        ("dirs", "folders given to `bcrl train --out`, or run stores (runs/)", {"nargs": "+"}),
        ("--group-by", "a store: one curve per value of this config field"),
        ("--where", "a store: only configs with FIELD=VALUE (repeatable)",
         {"action": "append", "default": []}),
        ("--out", "the figure (.png, .pdf, .svg, .jpg)", {"default": "curves.png"}),
        ("--title", "the figure's title", {"default": ""}),
        ("--eval", "draw the evaluation returns of runs trained with --eval-every instead: "
         "sampled | deterministic"),
    )  # fmt: skip
    p = command(
        "compare", "the orders side by side, at given rates or each at its own tuned rate",
        cmd_compare,
        ("--orders", "the orders to compare, comma-separated (default: forward,backward; with "
         "--tune forward,backward,random)"),
        ("--tune", "tune every arm's rate on its own (tuning seeds, grid, extension at an "
         "edge, as the reports' [tune] tables), then evaluate each at its chosen rate on "
         "--seeds (default with --tune: 0-9)", FLAG),
        ("--tune-lrs", "--tune's grid, comma-separated (default: the 1-3-10 grid around --lr: "
         "3e-5,1e-4,3e-4)"),
        ("--tune-seeds", "--tune's seeds, never --seeds", {"default": "100-104"}),
        ("--tune-extend", "--tune: grid steps an arm may add where its best rate is at an "
         "edge", {"type": _int, "default": 3}),
        ("--reference-lr", "also compare with the standard update (one optimizer step per "
         "episode) at this rate (--tune: tuned, for reinforce and reinforce-baseline, unless "
         "--no-reference)", {"type": _float, "default": None}),
        ("--no-reference", "--tune: leave the standard update out", FLAG),
        ("--out", "the comparison's run store (resumable; report.md and compare.png in it)",
         REQUIRED),
        order=TrainConfig().order,
    )  # fmt: skip
    _add_train_options(p, with_order=False)
    _add_exec_options(p, "workers")
    p = command(
        "reproduce", "run the paper's figures into a resumable run store", cmd_reproduce,
        ("figure", "fig2 | fig3 | fig4 | fig5 | all (the paper) | fig2-tuned | fig3-tuned | "
         "fig5-tuned | tuned (every arm at its own tuned rate) | mechanism | mechanism-tuned | "
         "mechanism-lunarlander | beyond | beyond-algorithms | beyond-sparse | "
         "beyond-schedules | beyond-sac | beyond-navix | beyond-num-envs | a spec file"),
        ("--seeds", "evaluation seeds: a range or list (0-9, 0,4,7); a bare number N is the "
         "old count form, seeds 0 .. N-1 (default: 0-9; --quick: 0-1)"),
        ("--num-seeds", "N evaluation seeds, 0 .. N-1", INT),
        ("--quick", "tiny profile: 2 seeds, 12 episodes", FLAG),
        ("--out", "the run store", REQUIRED),
    )  # fmt: skip
    _add_exec_options(
        p, "workers", "seed_batch", seed_batch=2,
        seed_batch_help="seeds per vmapped batch (results do not depend on it)",
    )  # fmt: skip
    p = command(
        "sweep", "run a grid of configs x seeds from a TOML spec", cmd_sweep,
        ("spec", "a sweep TOML file ([base], [grid], seeds)"), ("--out", "the run store", REQUIRED),
    )  # fmt: skip
    _add_exec_options(p, *EXEC_SWEEP)
    command(
        "search", "search over any config fields with pruning, from a [search] spec (Optuna)",
        cmd_search, ("spec", "a TOML file with [base] and [search] (see bcrl.experiments.search)"),
        ("--out", "the run store (its study: OUT/search.db)", REQUIRED),
        ("--seeds", "evaluation seeds of the best trial", {"default": "0-9"}),
        ("--no-evaluate", "do not train the best trial on them", FLAG),
        ("--seed-batch", "seeds per vmapped batch", INT),
    )  # fmt: skip
    command(
        "export", "one long table of a store's (or a train folder's) runs, as CSV or Parquet",
        cmd_export,
        ("dir", "a run store (`bcrl sweep`, `reproduce`, `compare`) or a `bcrl train --out` "
         "folder"),
        ("--out", "FILE.csv or FILE.parquet", REQUIRED),
        ("--table", "episodes (one row per training episode) | eval (one row per evaluation "
         "point and mode, of runs trained with --eval-every)", {"default": "episodes"}),
    )  # fmt: skip
    command(
        "verify", "train a store's or train folder's runs again here and check each bit for "
        "bit against its record (exit 0 only if all match)", cmd_verify,
        ("dir", "a run store or a `bcrl train --out` folder"),
        ("--runs", "how many runs to check, drawn by --sample-seed (default: 3)",
         {"type": _positive_int, "default": None}),
        ("--all", "check every run", FLAG),
        ("--sample-seed", "the seed the sample is drawn with", {"type": _count_int,
         "default": 0}),
    )  # fmt: skip
    command(
        "report", "write DIR/report.md and its figures, for any run store", cmd_report,
        ("dir", "a run store written by `bcrl reproduce`, `sweep`, `compare` or `search`"),
        ("--out", "write report.md and its figures here instead (a store you cannot write)"),
    )  # fmt: skip
    return parser


def _commands(parser) -> list[tuple[str, str]]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [(c.dest, c.help or "") for c in sub._choices_actions]
