"""The subcommands: each one call into `bcrl.api`, and the printing of what it returns."""

from __future__ import annotations

import sys
from pathlib import Path

from bcrl.cli.options import (
    EXEC_SWEEP,
    _agent_seeds,
    _config,
    _exec,
    _positive_rate,
    _seed_list,
    shows_progress,
)
from bcrl.config import TrainConfig, parse_seeds

# What a Ctrl-C should say: the last episode done and where a resume would start from.
_INTERRUPT: dict = {"episode": None, "checkpoint": None}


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
        if shows_progress(args):
            if not bar:  # created on the first report: train() knows the total
                bar.extend(_progress_bar(cfg.order, total, "step" if cfg.total_steps else "ep"))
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
            overwrite=args.overwrite,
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
        make_progress=_progress_bar if shows_progress(args) else None,
    )
    print("\n".join(result.lines))
    figures = sorted(p.name for p in result.report.parent.glob("compare*.png"))
    print(f"wrote {result.report} and {', '.join(figures)}")
    return 1 if result.failures else 0


def _progress_bar(label: str, total: int, unit: str = "ep"):
    """A tqdm bar counting episodes, or env steps (unit "step") under a step budget."""
    from tqdm import tqdm

    bar = tqdm(total=total, desc=label, unit=unit, file=sys.stderr, dynamic_ncols=True)
    first_seen: list[int] = []

    def progress(done, total, ma):
        if total != bar.total:  # a task of several seed batches counts all of theirs
            bar.total = total
        if not first_seen:
            # The first call follows compilation (and, resumed, the checkpoint's episodes):
            # the bar starts there, so its rate and ETA count training only.
            first_seen.append(done)
            bar.initial = bar.n = done
            bar.start_t = bar.last_print_t = bar._time()
            bar.refresh()
        else:
            bar.update(done - bar.n)
        window = "100 episodes" if unit == "step" else f"{min(done, 100)} episodes"
        bar.set_postfix_str(f"mean return of the last {window} {ma:.1f}")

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
        make_progress=_progress_bar if shows_progress(args) else None,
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
    print(f"wrote {path}" + (f" and {', '.join(figures)}" if figures else ""))
    return 0


def cmd_verify(args) -> int:
    from bcrl import api
    from bcrl.algos import fused
    from bcrl.io.provenance import machine

    runs = None if args.all else (args.runs if args.runs is not None else 3)
    build = fused.build()

    def start(chosen: int, stored: int) -> None:
        drawn = "" if chosen == stored else f", drawn with --sample-seed {args.sample_seed}"
        print(
            f"bcrl verify: {chosen} of {_count(stored, 'run')} of {args.dir}{drawn}, trained "
            f"again on {machine()['cpu']} (the fused kernel's {build} build where it applies)",
            file=sys.stderr,
        )

    outcomes = api.verify(
        args.dir,
        runs,
        sample_seed=args.sample_seed,
        on_start=start,
        on_outcome=lambda o: print(o.line(), flush=True),
    )
    same = sum(o.identical for o in outcomes)
    print(f"{same} of {_count(len(outcomes), 'checked run')} bit-identical")
    return 0 if same == len(outcomes) else 1


def cmd_evaluate(args) -> int:
    from bcrl import api

    agent_seed, seed = _agent_seeds(args)
    policy, ev = api.evaluate_agent(
        args.path, env=args.env, episodes=args.episodes, deterministic=args.deterministic,
        seed=seed, agent_seed=agent_seed, trust_unsealed=args.trust_unsealed,
    )  # fmt: skip
    s, env_id = ev.summary(), args.env or policy.env.id
    ran = ev.env_id if ev.env_id == env_id else f"{ev.env_id} (Gymnasium's, for {env_id})"
    how = "deterministic" if args.deterministic else "sampled actions; --deterministic for greedy"
    line = (
        f"{ran}, seed {policy.seed}'s policy, {s['episodes']} episodes ({how}): "
        f"mean {s['mean']:.1f}, "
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
        trust_unsealed=args.trust_unsealed,
    )  # fmt: skip
    returns = ", ".join(f"{r:.1f}" for r in rec.returns)
    print(
        f"wrote {rec.path}: {sum(rec.steps)} frames, {len(rec.steps)} episode(s) of seed "
        f"{policy.seed}'s policy on {args.env or policy.env.id}, returns {returns}"
    )
    return 0


def cmd_export_agent(args) -> int:
    from bcrl import api

    policy = api.export_agent(
        args.path, args.out, format=args.format, agent_seed=args.agent_seed,
        trust_unsealed=args.trust_unsealed,
        say=lambda line: print(f"bcrl export-agent: {line}", file=sys.stderr, flush=True),
    )  # fmt: skip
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
        make_progress=_progress_bar if shows_progress(args) else None,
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
