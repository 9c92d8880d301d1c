"""`bcrl` command line: parsing and printing only; the work is in the Python API.

One job: turning argv into calls of `bcrl.api` and results into lines. It is one module
(~720 lines for 12 subcommands) because they share one parser built from `TrainConfig`'s and
`ExecOptions`' fields, the option tables and the error contract (one line, exit 2, before any
work), and must import nothing heavy (`bcrl --help` in 0.06 s). Every subcommand is one call
into `bcrl.api`; what is left here is argparse, the old forms' notices and the printing."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from bcrl.config import MAX_SEEDS, ExecOptions, TrainConfig, parse_hidden, parse_seeds
from bcrl.errors import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it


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
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None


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
                "--num-seeds", type=int, default=None, help="N seeds, 0 .. N-1 (instead of --seeds)"
            )
        elif isinstance(f.default, bool):
            p.add_argument(flag, action="store_true", help=text)
        elif isinstance(f.default, str) or f.name == "init_from":
            p.add_argument(flag, default=f.default, help=text)
        elif isinstance(f.default, int) or f.name in ("seed_batch", "total_steps"):
            p.add_argument(flag, type=int, default=f.default, help=text)
        elif f.name in ("lr", "value_lr") and not with_order:  # compare: a rate per order
            p.add_argument(
                flag,
                type=_rates,
                default=f.default,
                help=f"{text}; or one per order: forward=3e-5,backward=1e-4",
            )
        else:  # numbers, and the optional ones (value_lr, max_grad_norm)
            p.add_argument(flag, type=_float, default=f.default, help=text)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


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
    if args.num_seeds is None:
        return parse_seeds(args.seeds)
    if args.seeds not in ("0", None):
        raise ConfigError("give --seeds or --num-seeds, not both")
    return _num_seeds(args.num_seeds)


def _count(n: int, noun: str) -> str:
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def _solved_text(ep, threshold) -> str:
    if threshold is None:
        return "no threshold"
    return f"episode {ep}" if ep is not None else "not solved"


def cmd_train(args) -> int:
    cfg = _config(args)  # every option checked before JAX, Flax or pandas load (~1 s)
    from bcrl import api

    _INTERRUPT.update(
        episode=None, checkpoint=Path(args.out) / "checkpoints" if args.checkpoint_every else None
    )
    bar: list = []

    def progress(done, total, ma):
        _INTERRUPT["episode"] = done
        if not args.no_progress:
            if not bar:  # created on the first report: train() knows the total
                bar.extend(_progress_bar(cfg.order, total))
            bar[0](done, total, ma)

    try:
        result = api.train_to(
            args.out,
            cfg,
            save=args.save,
            save_every=args.save_every,
            tensorboard=args.tensorboard,
            wandb=args.wandb,
            csv=args.csv,
            checkpoint_every=args.checkpoint_every,
            resume=args.resume,
            restart=args.restart,
            progress=progress,
        )
    finally:
        if bar:
            bar[1]()
    if result is not None:
        _print_trained(args, cfg, result)
    return 0


def _print_trained(args, cfg: TrainConfig, result) -> None:
    if args.save:
        every = f", and every {args.save_every} episodes in episode_N/" if args.save_every else ""
        print(f"saved the policy of each seed in {args.save}{every}")
    if args.tensorboard:
        print(f"TensorBoard logs in {args.tensorboard} (tensorboard --logdir {args.tensorboard})")
    if args.csv:
        print(f"CSV log in {args.csv} (seed, episode, metric, value per row)")
    from bcrl.analysis import summary

    thr = result.spec.solve_threshold
    print(
        f"{cfg.env} {cfg.algo} order={cfg.order} granularity={cfg.granularity}: "
        f"{_count(cfg.episodes, 'episode')} x {_count(len(cfg.seeds), 'seed')} in "
        f"{result.wall_time_s:.1f}s, kernel {result.kernel}"
    )
    if thr is not None:
        print(f"first episode with 100-episode average >= {thr:g}:")
    for seed, ep in result.solved().items():
        status = result.status[seed]
        extra = f"  ({status})" if status != "done" else ""
        if thr is not None:
            print(f"  seed {seed}: {_solved_text(ep, thr)}{extra}")
        elif extra:
            print(f"  seed {seed}:{extra}")
    print("\n".join(summary.lines({cfg.order: result})))
    files = ["metrics.parquet"] + (["eval.parquet"] if cfg.eval_every else []) + ["config.json"]
    wrote = [str(Path(args.out) / f) for f in files]
    print(f"wrote {', '.join(wrote[:-1])} and {wrote[-1]}")


def cmd_compare(args) -> int:
    """The orders side by side, at the given rates or each at its own tuned rate (--tune)."""
    from bcrl import api

    orders = None if args.orders is None else args.orders.split(",")
    if args.seeds is None and args.num_seeds is None:
        args.seeds = "0-9" if args.tune else "0"
    cfg = _config(
        args,
        order="forward",
        lr=TrainConfig().lr if isinstance(args.lr, dict) else args.lr,
        value_lr=None if isinstance(args.value_lr, dict) else args.value_lr,
    )
    tune_lrs = None
    if args.tune_lrs is not None:
        tune_lrs = [_positive_rate("--tune-lrs", x) for x in args.tune_lrs.split(",")]
    result = api.compare(
        cfg,
        args.out,
        orders,
        lr=args.lr,
        value_lr=args.value_lr if isinstance(args.value_lr, dict) else None,
        tune=args.tune,
        tune_lrs=tune_lrs,
        tune_seeds=parse_seeds(args.tune_seeds),
        tune_extend=args.tune_extend,
        reference=False if args.no_reference else (True if args.reference_lr else None),
        reference_lr=args.reference_lr,
        workers=args.workers,
        make_progress=None if args.no_progress else _progress_bar,
    )
    print("\n".join(result.lines))
    figures = sorted(p.name for p in result.report.parent.glob("compare*.png"))
    print(f"wrote {result.report} and {', '.join(figures)}")
    return 1 if result.failures else 0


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


def _progress_bar(label: str, total: int):
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit="ep", file=sys.stderr, dynamic_ncols=True)
    first_seen: list[int] = []

    def progress(done, total, ma):
        if not first_seen:
            # The first call follows compilation (and, resumed, the checkpoint's episodes):
            # the bar starts there, so its rate and ETA count training only.
            first_seen.append(done)
            bar.initial = bar.n = done
            bar.start_t = bar.last_print_t = bar._time()
            bar.refresh()
        else:
            bar.update(done - bar.n)
        bar.set_postfix_str(f"mean return of the last {min(done, 100)} episodes {ma:.1f}")

    return progress, bar.close


def cmd_reproduce(args) -> int:
    from bcrl import api
    from bcrl.experiments import spec

    seeds = _seed_list(
        args, tuple(range(spec.QUICK["seeds"] if args.quick else spec.DEFAULT_SEEDS))
    )
    summary = api.reproduce(
        args.figure,
        args.out,
        seeds,
        quick=args.quick,
        **_exec(args, "workers", "seed_batch"),
        make_progress=None if args.no_progress else _progress_bar,
    )
    for name, t in summary["timings"].items():
        print(f"{name}: {t:.0f} s of training in total")
    print(f"ran {summary['runs']} runs in {summary['wall_time_s']:.0f} s; store: {args.out}")
    print(f"wrote {summary['report']}")
    return 0


def cmd_report(args) -> int:
    from bcrl import api

    path = api.report(args.dir, args.out)
    figures = sorted(p.name for p in path.parent.glob("*.png"))
    print(f"wrote {path} and {', '.join(figures)}")
    return 0


def cmd_evaluate(args) -> int:
    from bcrl import api

    agent_seed, seed = _agent_seeds(args)
    policy, ev = api.evaluate_agent(
        args.path, env=args.env, episodes=args.episodes, deterministic=args.deterministic,
        seed=seed, agent_seed=agent_seed,
    )  # fmt: skip
    s, env_id = ev.summary(), args.env or policy.env.id
    ran = ev.env_id if ev.env_id == env_id else f"{ev.env_id} (Gymnasium's, for {env_id})"
    line = (
        f"{ran}, seed {policy.seed}'s policy, {s['episodes']} episodes"
        f"{' (deterministic)' if args.deterministic else ''}: mean {s['mean']:.1f}, "
        f"std {s['std']:.1f}, min {s['min']:.1f}, max {s['max']:.1f}"
    )
    if "at_or_above_threshold" in s:
        line += f", {s['at_or_above_threshold']:.0%} at or above {ev.threshold:g}"
    print(line)
    return 0


def cmd_render(args) -> int:
    from bcrl import api

    agent_seed, seed = _agent_seeds(args)
    policy, rec = api.render_agent(
        args.path, args.out, env=args.env, episodes=args.episodes,
        deterministic=args.deterministic, seed=seed, agent_seed=agent_seed, fps=args.fps,
    )  # fmt: skip
    returns = ", ".join(f"{r:.1f}" for r in rec.returns)
    print(
        f"wrote {rec.path}: {sum(rec.steps)} frames, {len(rec.steps)} episode(s) of seed "
        f"{policy.seed}'s policy on {args.env or policy.env.id}, returns {returns}"
    )
    return 0


def cmd_export_agent(args) -> int:
    from bcrl import api

    policy = api.export_agent(args.path, args.out, format=args.format, agent_seed=args.agent_seed)
    print(
        f"wrote {args.out}: seed {policy.seed}'s {policy.config.algo} policy on {policy.env.id} "
        f"(input obs: batch x {policy.env.obs_dim} float32; outputs: output, action)"
    )
    return 0


def cmd_plot(args) -> int:
    from bcrl import api

    api.plot(
        args.dirs, args.out, group_by=args.group_by, where=args.where, eval=args.eval,
        title=args.title,
    )  # fmt: skip
    print(f"wrote {args.out}")
    return 0


def cmd_export(args) -> int:
    from bcrl import api

    table = api.export(args.dir, args.out, table=args.table)
    runs = table.groupby(["config", "seed"]).ngroups
    print(f"wrote {args.out}: {len(table)} rows ({runs} runs); columns: {', '.join(table.columns)}")
    return 0


def cmd_sweep(args) -> int:
    from bcrl import api

    summary = api.sweep(
        args.spec,
        args.out,
        **_exec(args, *EXEC_SWEEP),
        make_progress=None if args.no_progress else _progress_bar,
    )
    print(
        f"{summary['name']}: {summary['runs']} runs trained now, {summary['planned']} in the "
        f"sweep, {len(summary['failures'])} configs failed; store: {args.out}"
    )
    for key, err in summary["failures"].items():
        print(f"  FAILED {key}: {err}")
    return 1 if summary["failures"] else 0


def cmd_search(args) -> int:
    from bcrl import api
    from bcrl.config import parse_seeds

    seeds = None if args.no_evaluate else parse_seeds(args.seeds)
    path = api.search(args.spec, args.out, eval_seeds=seeds, seed_batch=args.seed_batch)
    print(f"wrote {path}")
    return 0


FLAG, REQUIRED, INT = {"action": "store_true"}, {"required": True}, {"type": int, "default": None}
AGENT = ("path", "a folder given to `train --save`")
AGENT_SEED = ("--agent-seed", "which trained seed's policy (default: first)", INT)
EXEC_SWEEP = ("backend", "address", "workers", "max_configs", "seed_batch")


def _add(p: argparse.ArgumentParser, *options: tuple) -> None:
    """Options as (flags, help) or (flags, help, argparse keywords)."""
    for flags, text, *kw in options:
        p.add_argument(*flags.split(), help=text, **(kw[0] if kw else {}))


def _add_exec_options(p: argparse.ArgumentParser, *names: str, **defaults) -> None:
    """One option per named ExecOptions field, with its default (or the command's own) and
    help; `seed_batch` also brings --no-progress."""
    for f in dataclasses.fields(ExecOptions):
        if f.name in names:
            kind = str if f.name in ("backend", "address") else int
            default = defaults.get(f.name, f.default)
            text = defaults.get(f.name + "_help", ExecOptions.help(f.name))
            p.add_argument("--" + f.name.replace("_", "-"), type=kind, default=default, help=text)
    if "seed_batch" in names:
        p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _exec(args, *names: str) -> dict:
    return {n: getattr(args, n) for n in names}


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
    )  # fmt: skip
    agent = (
        ("--env", "default: the env it was trained on"),
        ("--deterministic", "take the most likely action", FLAG),
        AGENT_SEED,
        ("--eval-seed", argparse.SUPPRESS, INT),  # the old name of --seed
    )
    command(
        "evaluate", "evaluate a policy saved with `train --save`", cmd_evaluate, AGENT, *agent,
        ("--episodes", "number of evaluation episodes", {"type": int, "default": 100}),
        ("--seed", "seed of the evaluation episodes (default: 0)", INT),
    )  # fmt: skip
    command(
        "render", "record a saved policy playing, as a GIF or MP4", cmd_render, AGENT, *agent,
        ("--out", "a .gif or .mp4 file", {"default": "agent.gif"}),
        ("--episodes", "number of recorded episodes", {"type": int, "default": 1}),
        ("--seed", "seed of the recorded episodes (default: 0)", INT),
        ("--fps", "frames per second of the video", {"type": int, "default": 30}),
    )  # fmt: skip
    command(
        "export-agent", "a saved policy as an ONNX model (obs -> output, greedy action)",
        cmd_export_agent, AGENT, ("--out", "the model file, FILE.onnx", REQUIRED),
        ("--format", "onnx (the only one; the `onnx` extra)", {"default": "onnx"}), AGENT_SEED,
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
         "edge", {"type": int, "default": 3}),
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
        ("--seeds", "evaluation seeds of the best trial (default: 0-9)", {"default": "0-9"}),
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
        "report", "write DIR/report.md and its figures, for any run store", cmd_report,
        ("dir", "a run store written by `bcrl reproduce` or `bcrl sweep`"),
        ("--out", "write report.md and its figures here instead (a store you cannot write)"),
    )  # fmt: skip
    return parser


def _commands(parser) -> list[tuple[str, str]]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [(c.dest, c.help or "") for c in sub._choices_actions]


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
    if (st := sys.modules.get("bcrl.io.store")) is not None:
        st.SKIPPED.clear()  # what an earlier call in this process skipped is not this one's
    try:
        return args.func(args)
    except ConfigError as e:
        print(f"bcrl: error: {e}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(_interrupted_line(), file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as e:
        import errno

        if e.errno not in (errno.ENOSPC, errno.EDQUOT, errno.EROFS):
            raise
        where = f" writing {e.filename}" if e.filename else ""
        print(
            f"bcrl: error: {e.strerror}{where}; files are written whole or not at all, so "
            "what was stored before is intact",
            file=sys.stderr,
        )
        return 1
    finally:
        _say_skipped()


def _say_skipped() -> None:
    """One closing line on the runs skipped as damaged (each was also named as it was met)."""
    st = sys.modules.get("bcrl.io.store")  # never imported just for this
    line = st.skipped_summary() if st is not None else None
    if line:
        print(line, file=sys.stderr)
    if st is not None:
        st.SKIPPED.clear()  # per command, where main is called more than once


# What a Ctrl-C should say: the last episode done and where a resume would start from.
_INTERRUPT: dict = {"episode": None, "checkpoint": None}


def _interrupted_line() -> str:
    where = f" at episode {_INTERRUPT['episode']}" if _INTERRUPT["episode"] is not None else ""
    ckpt = _INTERRUPT["checkpoint"]
    if ckpt is not None and Path(ckpt).is_dir() and any(Path(ckpt).iterdir()):
        return (
            f"bcrl: interrupted{where}; checkpoint in {ckpt}; rerun the same command with "
            "--resume to go on"
        )
    return f"bcrl: interrupted{where}; nothing was saved (--checkpoint-every N saves as it goes)"


if __name__ == "__main__":
    sys.exit(main())
