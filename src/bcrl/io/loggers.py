"""Live training curves, in any combination (`Loggers`): TensorBoard (one event file per seed,
DIR/seed_<k>, tensorboardX, no TensorFlow needed), Weights & Biases (one run per seed) and a CSV
file (one row per point); one point per episode, written as each block of episodes finishes.

The x-axis is env steps, as SB3's and CleanRL's curves are (their `global_step`): each point's
step is the seed's env steps at the end of that episode, and `episode/index` carries the
episode beside it. An episode past a seed's `--total-steps` budget (its batch trains on) is
not logged: the metrics do not keep it either."""

from __future__ import annotations

import csv
import netrc
import os
from pathlib import Path

import numpy as np

from bcrl.metrics import DIAGNOSTIC_COLUMNS

# metric column -> TensorBoard tag
TAGS = {
    "return": "episode/return",
    "length": "episode/length",
    "policy_loss": "loss/policy",
    "value_loss": "loss/value",
    "policy_grad_norm": "grad_norm/policy",
    "value_grad_norm": "grad_norm/value",
    "updates": "train/optimizer_steps",
}
EPISODE_TAG = "episode/index"
# bcrl's tag -> (Stable-Baselines3's nearest name, CleanRL's), for users who search for theirs
# ("": no counterpart). SB3's rollout/ names are means over its last 100 episodes; bcrl logs
# every episode, as CleanRL's charts/ do. The x-axis of all three is env steps.
PEER_NAMES = {
    "episode/return": ("rollout/ep_rew_mean", "charts/episodic_return"),
    "episode/length": ("rollout/ep_len_mean", "charts/episodic_length"),
    "loss/policy": ("train/policy_gradient_loss (PPO), train/policy_loss (A2C)",
                    "losses/policy_loss"),
    "loss/value": ("train/value_loss (PPO, A2C), train/loss (DQN)",
                   "losses/value_loss (PPO), losses/td_loss (DQN)"),
    "grad_norm/policy": ("", ""),
    "grad_norm/value": ("", ""),
    "train/optimizer_steps": ("train/n_updates", ""),
    EPISODE_TAG: ("time/episodes", ""),
    "eval/deterministic/return_mean": ("eval/mean_reward", ""),
}  # fmt: skip


def peer_names_table() -> list[str]:
    """PEER_NAMES as the agents guide shows it (a test keeps the two equal)."""
    rows = ["| bcrl | Stable-Baselines3 | CleanRL |", "|---|---|---|"]
    for tag, (sb3, cleanrl) in PEER_NAMES.items():
        rows.append(f"| `{tag}` | {sb3 or '-'} | {cleanrl or '-'} |")
    return rows


def episode_points(seeds, first_episode: int, columns: dict, diverged: set[int]):
    """Per seed of a block, its (episode, env steps or None, {column: value}) points: each seed
    up to the episode at which it diverged (added to `diverged`; later blocks give it none),
    none past its step budget (env steps NaN), non-finite values left out. Loggers and
    callbacks (`bcrl.callbacks`) read a block through this one function."""
    steps = columns.get("env_steps")  # NaN: past the seed's step budget
    names = [c for c in columns if c not in ("env_steps", "diverged")]
    for j, seed in enumerate(seeds):
        if seed in diverged:
            continue
        died = columns["diverged"][j].astype(bool)
        n = int(np.argmax(died)) + 1 if died.any() else len(died)
        if died.any():
            diverged.add(seed)  # the diverging episode is the last one given
        points = []
        for i in range(n):
            if steps is not None and not np.isfinite(steps[j][i]):
                continue
            values = {c: float(columns[c][j][i]) for c in names if np.isfinite(columns[c][j][i])}
            step = int(steps[j][i]) if steps is not None else None
            points.append((first_episode + i, step, values))
        yield seed, points


class EpisodeSink:
    """A `bcrl.train` metrics sink: one point per seed, episode and TAGS entry, each seed
    stopping after the episode at which it diverged. Subclasses say where a point goes."""

    def __init__(self):
        self.diverged: set[int] = set()  # seeds whose run ended; later episodes are not logged

    def write(self, seed: int, values: dict[str, float], episode: int, step: int | None) -> None:
        """One point: `step` is the seed's env steps (None where not known: the x-axis is then
        the episode)."""
        raise NotImplementedError

    def flush(self, seed: int) -> None:
        pass

    def __call__(self, seeds, first_episode: int, columns: dict) -> None:
        tags = {**TAGS, **{c: f"diagnostics/{c}" for c in DIAGNOSTIC_COLUMNS if c in columns}}
        for seed, points in episode_points(seeds, first_episode, columns, self.diverged):
            for episode, step, values in points:
                named = {tags[c]: v for c, v in values.items() if c in tags}
                named[EPISODE_TAG] = float(episode)
                self.write(seed, named, episode, step)
            self.flush(seed)

    def evaluation(self, rows: list[dict]) -> None:
        """Evaluation during training: eval/<mode>/<statistic> at the training episode count
        (and the env steps trained, where the row has them)."""
        for r in rows:
            values = {f"eval/{r['mode']}/return_{k}": r[k] for k in ("mean", "std", "min", "max")}
            values[f"eval/{r['mode']}/length"] = r["length"]
            step = r.get("env_steps")
            self.write(r["seed"], values, r["episode"], None if step is None else int(step))
        for seed in {r["seed"] for r in rows}:
            self.flush(seed)

    def close(self) -> None:
        pass


class TensorBoardSink(EpisodeSink):
    """`train(cfg, log=TensorBoardSink(DIR))`: an event file per seed; close() when done."""

    def __init__(self, directory: str | Path):
        super().__init__()
        self.directory = Path(directory)
        self.writers: dict = {}  # seed -> tensorboardX SummaryWriter

    def _writer(self, seed: int):
        if seed not in self.writers:
            from tensorboardX import SummaryWriter

            self.writers[seed] = SummaryWriter(str(self.directory / f"seed_{seed}"))
        return self.writers[seed]

    def write(self, seed, values, episode, step):
        w = self._writer(seed)
        for tag, value in values.items():
            w.add_scalar(tag, value, episode if step is None else step)

    def flush(self, seed):
        self._writer(seed).flush()

    def close(self) -> None:
        for w in self.writers.values():
            w.close()


def wandb_usable() -> str | None:
    """Why a W&B run cannot start here, or None: online mode needs a login (WANDB_API_KEY or
    a `wandb login` entry in ~/.netrc); WANDB_MODE=offline or disabled needs none. Checked
    before training: wandb.init raises UsageError only once the first episode is logged."""

    if os.environ.get("WANDB_MODE", "").lower() in ("offline", "disabled", "dryrun"):
        return None
    if os.environ.get("WANDB_API_KEY"):
        return None
    host = os.environ.get("WANDB_BASE_URL", "https://api.wandb.ai").split("://")[-1]
    try:
        if netrc.netrc().authenticators(host.split("/")[0]):
            return None
    except (OSError, netrc.NetrcParseError):
        pass
    return (
        "`wandb` needs a W&B login (`wandb login`, or WANDB_API_KEY) or WANDB_MODE=offline "
        "to keep the runs on disk"
    )


class WandbSink(EpisodeSink):
    """`--wandb PROJECT`: one Weights & Biases run per seed (named seed_<k>, grouped by the
    config's store key, the config as its run config), the same keys as TensorBoard, with env
    steps as the step. WANDB_MODE=offline (or no login) keeps everything on disk."""

    def __init__(self, project: str, cfg=None, directory: str | Path | None = None):
        super().__init__()
        self.project, self.cfg, self.directory = project, cfg, directory
        self.runs: dict = {}  # seed -> wandb run

    def _run(self, seed: int):
        if seed not in self.runs:
            import wandb

            from bcrl.io import store

            self.runs[seed] = wandb.init(
                project=self.project,
                name=f"seed_{seed}",
                group=store.config_key(self.cfg),
                config={**self.cfg.to_dict(), "seed": seed},
                dir=None if self.directory is None else str(self.directory),
                reinit="create_new",
            )
        return self.runs[seed]

    def write(self, seed, values, episode, step):
        self._run(seed).log(values, step=episode if step is None else step)

    def close(self) -> None:
        for run in self.runs.values():
            run.finish()


class CsvSink(EpisodeSink):
    """`--csv FILE`: the points TensorBoard gets, one row each (seed, episode, env_steps,
    metric, value), flushed per block, so the file is readable while training runs and after a
    crash. Long form because evaluation points come at other episodes than training ones; for
    a wide table, `pd.read_csv(FILE).pivot_table(index=["seed", "episode"], columns="metric")`.
    Written through the csv module (quoting), not by hand."""

    COLUMNS = ("seed", "episode", "env_steps", "metric", "value")

    def __init__(self, path: str | Path, append: bool = False):
        super().__init__()
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fresh = not (append and self.path.is_file())
        # a log begun before env steps were logged goes on in its own four columns
        self.with_steps = fresh or "env_steps" in self.path.open().readline()
        self.file = open(self.path, "w" if fresh else "a", newline="")  # noqa: SIM115
        self.writer = csv.writer(self.file)
        if fresh:
            self.writer.writerow(self.COLUMNS)

    def write(self, seed, values, episode, step):
        for metric, value in values.items():
            if metric == EPISODE_TAG:
                continue  # the episode has its column
            row = (
                (seed, episode, "" if step is None else step)
                if self.with_steps
                else (seed, episode)
            )
            self.writer.writerow((*row, metric, repr(float(value))))

    def flush(self, seed):
        self.file.flush()

    def close(self) -> None:
        self.file.close()


class Loggers(EpisodeSink):
    """Several sinks at once (`--tensorboard DIR --wandb PROJECT --csv FILE`): every point goes
    to each, in the order given."""

    def __init__(self, sinks: list[EpisodeSink]):
        super().__init__()
        self.sinks = list(sinks)

    def __call__(self, seeds, first_episode, columns) -> None:
        for s in self.sinks:
            s(seeds, first_episode, columns)

    def evaluation(self, rows) -> None:
        for s in self.sinks:
            s.evaluation(rows)

    def close(self) -> None:
        for s in self.sinks:
            s.close()
