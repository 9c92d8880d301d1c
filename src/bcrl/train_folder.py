"""Training as the API runs it: `watched_train` (`bcrl.train`: a progress bar where someone
watches, the loggers, the callbacks) and a train folder (`bcrl train --out DIR`,
`bcrl.train_to`: every input checked before any folder is made, one writer per folder (the
store lock), checkpoints and resume, snapshots of the policies, the loggers, then the metrics
and agent written when training ends)."""

from __future__ import annotations

import contextlib
import importlib.util
import shutil
import sys
from collections.abc import Callable
from pathlib import Path

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import paths


def train_to(
    out,
    cfg: TrainConfig,
    *,
    save=None,
    save_every: int | None = None,
    tensorboard=None,
    wandb: str | None = None,
    csv=None,
    checkpoint_every: int | None = None,
    resume: bool = False,
    restart: bool = False,
    overwrite: bool = False,
    progress=None,
    env=None,
    say: Callable[[str], None] = print,
):
    """What `bcrl train --out OUT` does: train `cfg` into the folder `out` (metrics.parquet,
    config.json, eval.parquet), each seed's policy into `save` (and every `save_every`
    episodes into save/episode_N/), with any of the loggers (TensorBoard folder, W&B project,
    CSV file) and checkpoints every `checkpoint_every` episodes; `resume` goes on from them
    (also with a larger budget), `restart` discards them; a folder holding another config's
    run is refused unless `overwrite`. Every input is checked before any folder is made.
    Returns the TrainResult, or None where `out` already holds this finished run (resume).
    `say` gets the lines about resuming; `progress` is `train`'s."""
    for name, v in (("checkpoint_every", checkpoint_every), ("save_every", save_every)):
        if v is not None and v < 1:
            raise ConfigError(f"`{name}` must be a positive integer, got {v}")
    cfg.check_intervals(checkpoint_every=checkpoint_every, save_every=save_every)
    if save_every and not save:
        raise ConfigError("`save_every` needs `save` DIR (where the policies go)")
    if resume and not checkpoint_every:
        raise ConfigError("`resume` needs `checkpoint_every` N (the run's checkpoint interval)")
    if resume and restart:
        raise ConfigError("give `resume` or `restart`, not both")
    from bcrl.training import make_plan

    plan = make_plan(cfg, env)  # an algorithm that does not fit the env fails here
    cfg, spec = plan.cfg, plan.spec
    if cfg.init_from is not None:  # the saved agent fits this config, for every seed
        from bcrl.io.agent import starting_policies

        starting_policies(cfg, spec, cfg.seeds)
    for folder in (out, save, tensorboard):
        if folder is not None:
            paths.check_out_dir(folder)
    from bcrl.io.checkpoint import check_train_folder

    replace = check_train_folder(
        Path(out), cfg, overwrite=overwrite, resume=resume, own=(save, tensorboard, csv)
    )
    if csv:
        if Path(csv).suffix.lower() != ".csv":
            raise ConfigError(f"`csv` {str(csv)!r}: write a .csv file")
        paths.check_out_file(csv, "csv")
    if wandb:
        if len(wandb) > 128 or any(c in wandb for c in "/\\#?%:"):
            raise ConfigError(
                f"`wandb` {wandb[:40]!r}{'...' if len(wandb) > 40 else ''}: a W&B project name "
                "has at most 128 characters and none of / \\ # ? % :"
            )

        if importlib.util.find_spec("wandb") is None:
            raise ConfigError("`wandb` needs wandb: pip install -e '.[wandb]'")
        from bcrl.io.loggers import wandb_usable

        if (why := wandb_usable()) is not None:
            raise ConfigError(why)

    from bcrl.io.files import StoreLock

    out = Path(out)
    with contextlib.ExitStack() as held:  # one writer per train folder (and agent folder)
        for folder in dict.fromkeys(Path(f) for f in (out, save) if f):
            held.enter_context(StoreLock(folder))
        if replace:
            from bcrl.io.checkpoint import clear_train_folder

            clear_train_folder(out)
        return _train_locked(
            out, plan, save, save_every, (tensorboard, wandb, csv), checkpoint_every,
            resume, restart, progress, say,
        )  # fmt: skip


def _train_locked(out: Path, plan, save, save_every, logs, every, resume, restart, progress, say):

    from bcrl.io.checkpoint import Checkpointer, checkpointed_episode, finished_run
    from bcrl.training import Snapshots

    cfg, spec = plan.cfg, plan.spec
    saved = checkpointed_episode(out / "checkpoints")
    if saved is not None and not resume:
        if not restart:
            raise ConfigError(
                f"{out} has checkpoints at episode {saved}: add `resume` to go on from "
                "them, or `restart` to discard them"
            )
        shutil.rmtree(out / "checkpoints")
    if resume and finished_run(out, cfg):
        say(f"{out} holds a finished run of this config; nothing to resume")
        return None
    if resume and saved is not None:
        say(f"resuming at episode {saved} of {cfg.episodes}")
    # kept after the run: resume with a larger budget trains on from them
    ckpt = Checkpointer(out / "checkpoints", every, strict=True, keep=True) if every else None
    snapshots = None
    if save_every:
        from bcrl.algos import acting_network
        from bcrl.io import agent

        def snapshot(seeds, episodes_done, state):
            agent.save(
                Path(save) / f"episode_{episodes_done}",
                cfg,
                spec,
                state.params[acting_network(cfg)],
                seeds,
                episodes=episodes_done,
            )

        snapshots = Snapshots(save_every, snapshot)
    log = _loggers(cfg, logs, append=resume)
    try:
        result = watched_train(plan, progress, ckpt, resume, log, snapshots)
    finally:
        if log:
            log.close()
    result.save(out)
    if save:
        result.save_agent(save)
    return result


def _loggers(cfg, logs: tuple, append: bool):
    """TensorBoard, W&B and a CSV log, any of them together; None without any."""
    from bcrl.io import loggers

    tensorboard, wandb, csv = logs
    sinks: list[loggers.EpisodeSink] = []
    if tensorboard:
        sinks.append(loggers.TensorBoardSink(tensorboard))
    if wandb:
        sinks.append(loggers.WandbSink(wandb, cfg))
    if csv:  # a resumed run appends: exact resume repeats equal points, if any
        sinks.append(loggers.CsvSink(csv, append=append))
    return loggers.Loggers(sinks) if sinks else None


def watched_train(
    cfg, progress=None, checkpoint=None, resume=False, log=None, snapshots=None, env=None,
    loggers=None, callbacks=None,
):  # fmt: skip
    """`bcrl.train` (its docstring says what)."""

    from bcrl import training

    plan = cfg if isinstance(cfg, training.TrainPlan) else training.make_plan(cfg, env)
    sinks = _sinks(plan.cfg, loggers, log)
    if progress is None:
        progress = sys.stderr.isatty() or "ipykernel" in sys.modules
    close = None
    if progress is True:
        from tqdm.auto import tqdm

        bar = tqdm(total=plan.episodes, desc=plan.cfg.order, unit="ep", dynamic_ncols=True)

        def show(done, total, ma):
            bar.n = done
            bar.set_postfix_str(f"mean return of the last 100 episodes {ma:.1f}", refresh=False)
            bar.refresh()

        progress, close = show, bar.close
    elif progress is False:
        progress = None
    try:
        return training.train(plan, progress, checkpoint, resume, sinks, snapshots, None, callbacks)
    finally:
        if close is not None:
            close()
        if loggers:
            for sink in loggers:
                sink.close()


def _sinks(cfg, loggers, log):
    """`log` and the `loggers` list as one metrics sink (None without either); a W&B sink made
    without a config gets the run's."""
    if not loggers:
        return log
    from bcrl.io.loggers import EpisodeSink, Loggers, WandbSink

    loggers = list(loggers)
    for sink in loggers:
        if not isinstance(sink, EpisodeSink):
            raise TypeError(
                f"loggers take bcrl.io.loggers sinks (TensorBoardSink, WandbSink, CsvSink), "
                f"got {sink!r}"
            )
        if isinstance(sink, WandbSink) and sink.cfg is None:
            sink.cfg = cfg
    return Loggers(loggers + ([log] if log is not None else []))
