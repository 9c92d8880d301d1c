"""`bcrl` command line: parsing and printing only; the work is in the Python API.

One job: turning argv into calls of the Python API and results into lines. It is one module
(~870 lines) because the subcommands share one parser built from `TrainConfig`'s fields, the
shared option helpers and the error contract (one line, exit 2, before any work), and must
import nothing heavy (`bcrl --help` in 0.06 s); a module per subcommand would spread that
shared parser over files that each need all of it. The work itself (training, reproduce,
report, sweep, export) lives in `bcrl.training`, `bcrl.api`, `bcrl.io` and
`bcrl.analysis`; every subcommand is one call into `bcrl.api`. Most of the length is
`build_parser` (~245 lines of options) and the printing of results."""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

from bcrl.config import MAX_SEEDS, TrainConfig, parse_hidden, parse_seeds
from bcrl.errors import ConfigError

EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report it
MAX_SWEEP_CONFIGS = 10_000  # a larger grid is most likely a mistake: ask for --max-configs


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


# evaluate plays its episodes one after another on the host; render keeps every frame
MAX_EVAL_EPISODES, MAX_RENDER_EPISODES = 100_000, 100


def _count(n: int, noun: str) -> str:
    return f"{n:,} {noun}{'' if n == 1 else 's'}"


def _at_most(flag: str, value: int, limit: int) -> None:
    if value > limit:
        raise ConfigError(f"{flag} must be at most {limit:,}, got {value:,}")


def _check_out_file(path, option: str = "--out") -> None:
    from bcrl.io.paths import check_out_file

    check_out_file(path, option)


def _positive(name: str, value) -> None:
    if value is not None and value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value}")


def _non_negative(name: str, value) -> None:
    if not 0 <= value <= 2**31 - 1:
        raise ConfigError(f"{name} must be an integer in [0, 2^31), got {value}")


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
        workers=args.workers,
        seed_batch=args.seed_batch,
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
    from bcrl.io.agent import load
    from bcrl.tools.evaluate import evaluate

    _positive("--episodes", args.episodes)
    _at_most("--episodes", args.episodes, MAX_EVAL_EPISODES)
    agent_seed, rng_seed = _agent_seeds(args)
    _non_negative("--seed", rng_seed)
    policy = load(args.path, seed=agent_seed)
    env_id = args.env or policy.env.id
    ev = evaluate(policy, env_id, args.episodes, args.deterministic, rng_seed)
    s = ev.summary()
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
    from bcrl.io.agent import load
    from bcrl.tools.render import render

    _positive("--episodes", args.episodes)
    _at_most("--episodes", args.episodes, MAX_RENDER_EPISODES)
    _positive("--fps", args.fps)
    agent_seed, rng_seed = _agent_seeds(args)
    _non_negative("--seed", rng_seed)
    if Path(args.out).suffix.lower() not in (".gif", ".mp4"):
        raise ConfigError(f"--out {args.out!r}: write a .gif or an .mp4 file")
    _check_out_file(args.out)
    policy = load(args.path, seed=agent_seed)
    env_id = args.env or policy.env.id
    rec = render(policy, env_id, args.out, args.episodes, args.deterministic, rng_seed, args.fps)
    returns = ", ".join(f"{r:.1f}" for r in rec.returns)
    print(
        f"wrote {rec.path}: {sum(rec.steps)} frames, {len(rec.steps)} episode(s) of seed "
        f"{policy.seed}'s policy on {env_id}, returns {returns}"
    )
    return 0


def cmd_export_agent(args) -> int:
    from bcrl.tools import export_onnx

    if args.format not in export_onnx.FORMATS:
        raise ConfigError(f"--format {args.format!r}: allowed: {', '.join(export_onnx.FORMATS)}")
    if Path(args.out).suffix.lower() != ".onnx":
        raise ConfigError(f"--out {args.out!r}: write an .onnx file")
    _check_out_file(args.out)
    export_onnx.check_available()
    from bcrl.io.agent import load

    policy = load(args.path, seed=args.agent_seed)
    export_onnx.export(policy, args.out)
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
        workers=args.workers,
        seed_batch=args.seed_batch,
        backend=args.backend,
        address=args.address,
        max_configs=args.max_configs,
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


def build_parser() -> argparse.ArgumentParser:
    defaults = TrainConfig()
    parser = _Parser(prog="bcrl", description="Backward curriculum reinforcement learning")
    parser.add_argument(
        "--version", action="store_true", help="bcrl, its commit and its main libraries' versions"
    )
    sub = parser.add_subparsers(dest="command", parser_class=_Parser, metavar="COMMAND")

    p = sub.add_parser("train", help="train one config over a batch of seeds")
    _add_train_options(p)
    p.add_argument("--out", required=True, help="folder for metrics.parquet and config.json")
    p.add_argument("--save", default=None, help="also save each seed's final policy in this folder")
    p.add_argument(
        "--save-every",
        type=int,
        default=None,
        help="with --save: also save the policies every N episodes, in SAVE/episode_N",
    )
    p.add_argument(
        "--tensorboard",
        default=None,
        help="log per-episode return, length, losses and gradient norms here, per seed",
    )
    p.add_argument(
        "--wandb",
        default=None,
        metavar="PROJECT",
        help="log the same per-episode keys to Weights & Biases, one run per seed "
        "(WANDB_MODE=offline keeps them on disk)",
    )
    p.add_argument(
        "--csv",
        default=None,
        metavar="FILE",
        help="log the same keys to a CSV file, one row per seed, episode and metric (with "
        "--tensorboard and --wandb or alone)",
    )
    p.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        help="save parameters, optimizer state, RNG and metrics to OUT/checkpoints "
        "every N episodes",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue from OUT/checkpoints; the metrics equal an uninterrupted run; with a "
        "larger --episodes, a finished run trains on",
    )
    p.add_argument(
        "--restart",
        action="store_true",
        help="discard OUT/checkpoints and train from the start",
    )
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("evaluate", help="evaluate a policy saved with `train --save`")
    p.add_argument("path", help="a folder given to `train --save`")
    _add_agent_options(p, episodes=100, what="evaluation episodes")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("render", help="record a saved policy playing, as a GIF or MP4")
    p.add_argument("path", help="a folder given to `train --save`")
    p.add_argument("--out", default="agent.gif", help="a .gif or .mp4 file")
    _add_agent_options(p, episodes=1, what="recorded episodes")
    p.add_argument("--fps", type=int, default=30, help="frames per second of the video")
    p.set_defaults(func=cmd_render)

    p = sub.add_parser(
        "export-agent", help="a saved policy as an ONNX model (obs -> output, greedy action)"
    )
    p.add_argument("path", help="a folder given to `train --save`")
    p.add_argument("--out", required=True, help="the model file, FILE.onnx")
    p.add_argument("--format", default="onnx", help="onnx (the only one; the `onnx` extra)")
    p.add_argument(
        "--agent-seed", type=int, default=None, help="which trained seed's policy (default: first)"
    )
    p.set_defaults(func=cmd_export_agent)

    p = sub.add_parser("plot", help="learning curves of finished `train` runs")
    p.add_argument(
        "dirs", nargs="+", help="folders given to `bcrl train --out`, or run stores (runs/)"
    )
    p.add_argument(
        "--group-by", default=None, help="a store: one curve per value of this config field"
    )
    p.add_argument(
        "--where",
        action="append",
        default=[],
        help="a store: only configs with FIELD=VALUE (repeatable)",
    )
    p.add_argument("--out", default="curves.png", help="the figure (.png, .pdf, .svg, .jpg)")
    p.add_argument("--title", default="", help="the figure's title")
    p.add_argument(
        "--eval",
        default=None,
        help="draw the evaluation returns of runs trained with --eval-every instead: "
        "sampled | deterministic",
    )
    p.set_defaults(func=cmd_plot)

    p = sub.add_parser(
        "compare", help="the orders side by side, at given rates or each at its own tuned rate"
    )
    _add_train_options(p, with_order=False)
    p.add_argument(
        "--orders",
        default=None,
        help="the orders to compare, comma-separated (default: forward,backward; with --tune "
        "forward,backward,random)",
    )
    p.add_argument(
        "--tune",
        action="store_true",
        help="tune every arm's rate on its own (tuning seeds, grid, extension at an edge, as "
        "the reports' [tune] tables), then evaluate each at its chosen rate on --seeds "
        "(default with --tune: 0-9)",
    )
    p.add_argument(
        "--tune-lrs",
        default=None,
        help="--tune's grid, comma-separated (default: the 1-3-10 grid around --lr: "
        "3e-5,1e-4,3e-4)",
    )
    p.add_argument("--tune-seeds", default="100-104", help="--tune's seeds, never --seeds")
    p.add_argument(
        "--tune-extend",
        type=int,
        default=3,
        help="--tune: grid steps an arm may add where its best rate is at an edge",
    )
    p.add_argument(
        "--reference-lr",
        type=_float,
        default=None,
        help="also compare with the standard update (one optimizer step per episode) at this "
        "rate (--tune: tuned, for reinforce and reinforce-baseline, unless --no-reference)",
    )
    p.add_argument(
        "--no-reference", action="store_true", help="--tune: leave the standard update out"
    )
    p.add_argument(
        "--workers", type=int, default=1, help="seed batches trained at once (2 uses both cores)"
    )
    p.add_argument(
        "--out",
        required=True,
        help="the comparison's run store (resumable; report.md and compare.png in it)",
    )
    p.set_defaults(func=cmd_compare, order=defaults.order)

    p = sub.add_parser("reproduce", help="run the paper's figures into a resumable run store")
    p.add_argument(
        "figure",
        help="fig2 | fig3 | fig4 | fig5 | all (the paper) | fig2-tuned | fig3-tuned | "
        "fig5-tuned | tuned (every arm at its own tuned rate) | mechanism | mechanism-tuned | "
        "mechanism-lunarlander | beyond | "
        "beyond-algorithms | beyond-sparse | beyond-schedules | beyond-sac | beyond-navix | "
        "beyond-num-envs | a spec file",
    )
    p.add_argument(
        "--seeds",
        default=None,
        help="evaluation seeds: a range or list (0-9, 0,4,7); a bare number N is the old "
        "count form, seeds 0 .. N-1 (default: 0-9; --quick: 0-1)",
    )
    p.add_argument("--num-seeds", type=int, default=None, help="N evaluation seeds, 0 .. N-1")
    p.add_argument("--quick", action="store_true", help="tiny profile: 2 seeds, 12 episodes")
    _add_batch_options(p, 2, "seeds per vmapped batch (results do not depend on it)")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        help="seed batches trained at once in separate processes (2 uses both cores)",
    )
    p.add_argument("--out", required=True, help="the run store")
    p.set_defaults(func=cmd_reproduce)

    p = sub.add_parser("sweep", help="run a grid of configs x seeds from a TOML spec")
    p.add_argument("spec", help="a sweep TOML file ([base], [grid], seeds)")
    p.add_argument("--out", required=True, help="the run store")
    p.add_argument("--backend", default="local", help="local | ray")
    p.add_argument(
        "--address",
        default=None,
        help="ray: a cluster to join ('auto': the running one); none starts a local one",
    )
    p.add_argument(
        "--workers", type=int, default=1, help="seed batches trained at once (2 uses both cores)"
    )
    p.add_argument(
        "--max-configs",
        type=int,
        default=MAX_SWEEP_CONFIGS,
        help="refuse a grid of more configs than this",
    )
    _add_batch_options(
        p, None, "seeds per vmapped batch (default: 2 for gymnax and navix envs on a CPU, else all)"
    )
    p.set_defaults(func=cmd_sweep)

    p = sub.add_parser(
        "search", help="search over any config fields with pruning, from a [search] spec (Optuna)"
    )
    p.add_argument(
        "spec", help="a TOML file with [base] and [search] (see bcrl.experiments.search)"
    )
    p.add_argument("--out", required=True, help="the run store (its study: OUT/search.db)")
    p.add_argument(
        "--seeds", default="0-9", help="evaluation seeds of the best trial (default: 0-9)"
    )
    p.add_argument("--no-evaluate", action="store_true", help="do not train the best trial on them")
    p.add_argument("--seed-batch", type=int, default=None, help="seeds per vmapped batch")
    p.set_defaults(func=cmd_search)

    p = sub.add_parser(
        "export", help="one long table of a store's (or a train folder's) runs, as CSV or Parquet"
    )
    p.add_argument(
        "dir",
        help="a run store (`bcrl sweep`, `reproduce`, `compare`) or a `bcrl train --out` folder",
    )
    p.add_argument("--out", required=True, help="FILE.csv or FILE.parquet")
    p.add_argument(
        "--table",
        default="episodes",
        help="episodes (one row per training episode) | eval (one row per evaluation point "
        "and mode, of runs trained with --eval-every)",
    )
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("report", help="write DIR/report.md and its figures, for any run store")
    p.add_argument("dir", help="a run store written by `bcrl reproduce` or `bcrl sweep`")
    p.add_argument(
        "--out",
        default=None,
        help="write report.md and its figures here instead (a store you cannot write)",
    )
    p.set_defaults(func=cmd_report)
    return parser


def _commands(parser) -> list[tuple[str, str]]:
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [(c.dest, c.help or "") for c in sub._choices_actions]


def _add_batch_options(p, default: int | None, help_text: str) -> None:
    """--seed-batch and --no-progress, shared by train, compare, reproduce and sweep."""
    p.add_argument("--seed-batch", type=int, default=default, help=help_text)
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _add_agent_options(p, episodes: int, what: str) -> None:
    p.add_argument("--env", default=None, help="default: the env it was trained on")
    p.add_argument("--episodes", type=int, default=episodes, help=f"number of {what}")
    p.add_argument("--deterministic", action="store_true", help="take the most likely action")
    p.add_argument(
        "--agent-seed", type=int, default=None, help="which trained seed's policy (default: first)"
    )
    p.add_argument("--seed", type=int, default=None, help=f"seed of the {what} (default: 0)")
    p.add_argument("--eval-seed", type=int, default=None, help=argparse.SUPPRESS)  # old name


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
