"""bcrl's Python API: each command is one call here (`train_to` is `bcrl train --out`,
`compare`, `reproduce`, `report`, `sweep`, `search`, `plot`, `export`, and `evaluate_agent`,
`render_agent`, `export_agent` for the saved-agent commands), and `train` is `bcrl.train`; the
CLI only parses and prints. Bad input raises `bcrl.ConfigError` before anything is written.

One job: the package's entry points, each a command's whole contract (its checks before any
folder is made, then one call below); `compare`, `reproduce`, `sweep` and `search` are
`bcrl.workflows`' (plan -> runner -> report), re-exported. The work lives below (`workflows`,
`train_folder`, `training`, `analysis`, `io`, `tools`). Heavy modules are imported inside the
functions so that `bcrl.api` loads only what a call needs."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.io import paths
from bcrl.train_folder import train_to as train_to  # bcrl train --out
from bcrl.workflows import compare as compare  # bcrl.compare
from bcrl.workflows import reproduce as reproduce  # bcrl.reproduce
from bcrl.workflows import search as search  # bcrl.search
from bcrl.workflows import sweep as sweep  # bcrl.sweep

if TYPE_CHECKING:  # for the signatures only: these modules load inside the functions
    import pandas as pd

    from bcrl.io.agent import Policy
    from bcrl.tools.evaluate import Evaluation
    from bcrl.tools.render import Recording
    from bcrl.training import TrainPlan, TrainResult


def train(
    cfg: TrainConfig | TrainPlan,
    progress=None,
    checkpoint=None,
    resume: bool = False,
    log=None,
    snapshots=None,
    env=None,
    loggers=None,
    callbacks=None,
) -> TrainResult:
    """`bcrl.train`: `training.train` (the same arguments; `cfg` a TrainConfig or its
    `training.make_plan`), with a progress bar where someone
    watches: progress=None shows one when stderr is a terminal or a notebook runs the code
    (tqdm.auto picks the widget), True always, False never; a callable(done, total, moving
    average) gets the progress instead. `loggers`: the sinks `bcrl train` writes through
    (`bcrl.io.loggers`: TensorBoardSink(DIR), WandbSink(PROJECT), CsvSink(FILE)), closed
    when training ends; `callbacks`: `bcrl.callbacks.Callback`s (StopAtReward(475), yours).
    Returns the TrainResult."""
    from bcrl import train_folder

    return train_folder.watched_train(
        cfg, progress, checkpoint, resume, log, snapshots, env, loggers, callbacks
    )


PLOT_FORMATS = (".png", ".pdf", ".svg", ".jpg", ".jpeg")


def plot(
    dirs: Sequence[str | Path],
    out: str | Path,
    *,
    group_by: str | None = None,
    where: Sequence[str] = (),
    eval: str | None = None,
    title: str | None = None,
) -> Path:
    """What `bcrl plot` draws: the learning curves (or, with `eval` "sampled" or
    "deterministic", the evaluation curves) of train folders and run stores, a store's configs
    filtered by `where` ("field=value") and grouped by `group_by`. Returns `out`."""
    import pandas as pd

    from bcrl.config import EVAL_MODES
    from bcrl.tools.plots import plot_eval_curves, plot_learning_curves

    out = Path(out)
    if out.suffix.lower() not in PLOT_FORMATS:
        raise ConfigError(f"`out` {str(out)!r}: write one of {', '.join(PLOT_FORMATS)}")
    if eval not in (None, *EVAL_MODES):
        raise ConfigError(f"`eval` {eval!r}: allowed: {', '.join(EVAL_MODES)}")
    paths.check_out_file(out)
    from bcrl.analysis import store_runs
    from bcrl.io import store

    wanted = store_runs.parse_where(list(where))
    name = store.EVAL if eval else "metrics.parquet"
    runs: dict[str, pd.DataFrame] = {}
    for d in map(Path, dirs):
        if (d / store.RUNS).is_dir():  # a run store: its configs, filtered and grouped
            found = store_runs.select(store_runs.configs_in(d), wanted)
            groups = (
                store_runs.grouped_evaluations(d, found, group_by, eval)
                if eval
                else store_runs.grouped_metrics(found, group_by)
            )
            for label, m in groups.items():
                runs[_unique(runs, label if len(dirs) == 1 else f"{d.name}: {label}")] = m
            continue
        path = d / name
        if not path.is_file():
            raise ConfigError(
                f"{d} holds no {name} (a folder given to `bcrl train --out`"
                + (" `eval_every` N" if eval else "")
                + ") and no runs/ (a store of `bcrl sweep` or `bcrl reproduce`)"
            )
        store.verified_folder(d)  # its record's seal and the tables' hashes
        try:
            m = pd.read_parquet(path)
        except Exception as e:  # noqa: BLE001 - pyarrow raises several kinds on damage
            raise ConfigError(f"{path} is damaged ({type(e).__name__}); train it again") from None
        need = {"seed", "episode", "mean" if eval else "return"} - set(m.columns)
        if need:
            raise ConfigError(f"{path} lacks the column(s) {', '.join(sorted(need))}")
        if eval:
            m = m[m["mode"] == eval]
        runs[_unique(runs, d.name, d)] = m
    title = title or ", ".join(Path(d).name for d in dirs) + (
        f" by {group_by}" if group_by else ""
    ) + "".join(f", {w}" for w in where)
    if eval:
        plot_eval_curves(runs, out, title=title, mode=eval)
    else:
        plot_learning_curves(runs, out, title=title)
    return out


def _unique(taken: dict, name: str, path: Path | None = None) -> str:
    """A curve label not used yet: folders of the same name (seed_0) get their parents'."""
    if name not in taken:
        return name
    if path is not None and f"{path.parent.name}/{name}" not in taken:
        return f"{path.parent.name}/{name}"
    i = 2
    while f"{name} ({i})" in taken:
        i += 1
    return f"{name} ({i})"


def export(directory: str | Path, out: str | Path, *, table: str = "episodes") -> pd.DataFrame:
    """What `bcrl export` writes: one long table of a run store's (or a train folder's) runs,
    `table` "episodes" (every metric per episode) or "eval" (the evaluation rows), as CSV or
    Parquet by `out`'s suffix. Returns the table (a DataFrame)."""
    from bcrl.analysis.store_runs import long_table, train_folder_table
    from bcrl.io import files, store

    out = Path(out)
    if out.suffix not in (".csv", ".parquet"):
        raise ConfigError(f"`out` {str(out)!r}: write a .csv or a .parquet file")
    folder = Path(directory)
    is_store = (folder / store.RUNS).is_dir()
    if not is_store and not (folder / "config.json").is_file():
        raise ConfigError(
            f"{directory} is neither a run store (no runs/) nor a train folder (no config.json)"
        )
    paths.check_out_file(out)
    if table not in ("episodes", "eval"):
        raise ConfigError(f"`table` {table!r}: allowed: episodes, eval")
    frame = (long_table if is_store else train_folder_table)(folder, table)
    if out.suffix == ".csv":
        files.write_text(out, frame.to_csv(index=False))
    else:
        files.write_parquet(out, frame)
    return frame


def verify(
    directory: str | Path,
    runs: int | None = 3,
    *,
    sample_seed: int = 0,
    on_start: Callable[[int, int], None] | None = None,
    on_outcome: Callable | None = None,
) -> list:
    """What `bcrl verify` does: train `runs` of a store's or train folder's runs again (drawn
    by `sample_seed`; None: all) from their recorded configs and compare each bit for bit
    with its record. Returns one `bcrl.tools.verify.Outcome` per run checked, each passed to
    `on_outcome` as it is made; `on_start(chosen, stored)` hears the counts before any run."""
    from bcrl.tools import verify as checker

    if runs is not None and (isinstance(runs, bool) or not isinstance(runs, int) or runs < 1):
        raise ConfigError(f"runs must be a positive integer or None (all), got {runs!r}")
    stored = checker.recorded_runs(directory)
    chosen = checker.sample(stored, runs, sample_seed)
    if not chosen:
        raise ConfigError(f"{directory} holds no finished run to verify")
    if on_start is not None:
        on_start(len(chosen), len(stored))
    out = []
    for run in chosen:
        out.append(checker.check(run))
        if on_outcome is not None:
            on_outcome(out[-1])
    return out


def report(directory: str | Path, out: str | Path | None = None) -> Path:
    """Write DIR/report.md (and its figures) from the store, a reproduction's or a sweep's;
    `out`: another folder for them (a store that cannot be written)."""
    from bcrl.analysis import reports

    return reports.report(Path(directory), Path(out) if out is not None else None)


# evaluate plays its episodes one after another on the host; render keeps every frame
MAX_EVAL_EPISODES, MAX_RENDER_EPISODES, MAX_FPS = 100_000, 100, 100


def _check_agent_run(episodes: int, limit: int, seed: int) -> None:
    if episodes < 1:
        raise ConfigError(f"`episodes` must be a positive integer, got {episodes}")
    if episodes > limit:
        raise ConfigError(f"`episodes` must be at most {limit:,}, got {episodes:,}")
    if not 0 <= seed <= 2**31 - 1:
        raise ConfigError(f"`seed` must be an integer in [0, 2^31), got {seed}")


def evaluate_agent(
    path: str | Path,
    *,
    env: str | None = None,
    episodes: int = 100,
    deterministic: bool = False,
    seed: int = 0,
    agent_seed: int | None = None,
    trust_unsealed: bool = False,
) -> tuple[Policy, Evaluation]:
    """What `bcrl evaluate` does: play `episodes` episodes of a saved agent's policy (the
    trained seed `agent_seed`, default the first) on `env` (default: the env it was trained
    on), the episodes' RNG seeded by `seed`. Returns (policy, Evaluation)."""
    _check_agent_run(episodes, MAX_EVAL_EPISODES, seed)
    from bcrl.io.agent import load
    from bcrl.tools.evaluate import evaluate

    policy = load(path, seed=agent_seed, trust_unsealed=trust_unsealed)
    return policy, evaluate(policy, env or policy.env.id, episodes, deterministic, seed)


def render_agent(
    path: str | Path,
    out: str | Path,
    *,
    env: str | None = None,
    episodes: int = 1,
    deterministic: bool = False,
    seed: int = 0,
    agent_seed: int | None = None,
    fps: int = 30,
    trust_unsealed: bool = False,
) -> tuple[Policy, Recording]:
    """What `bcrl render` does: record a saved agent's policy playing into a .gif or .mp4
    file. Returns (policy, Recording)."""
    _check_agent_run(episodes, MAX_RENDER_EPISODES, seed)
    if not 1 <= fps <= MAX_FPS:  # a GIF's frame lasts at least 10 ms: beyond 100 fps is 0
        raise ConfigError(f"`fps` must be an integer in [1, {MAX_FPS}], got {fps}")
    if Path(out).suffix.lower() not in (".gif", ".mp4"):
        raise ConfigError(f"`out` {str(out)!r}: write a .gif or an .mp4 file")
    paths.check_out_file(out)
    from bcrl.io.agent import load
    from bcrl.tools.render import render

    policy = load(path, seed=agent_seed, trust_unsealed=trust_unsealed)
    env_id = env or policy.env.id
    return policy, render(policy, env_id, out, episodes, deterministic, seed, fps)


def export_agent(
    path: str | Path,
    out: str | Path,
    *,
    format: str = "onnx",
    agent_seed: int | None = None,
    trust_unsealed: bool = False,
    say=None,
) -> Policy:
    """What `bcrl export-agent` does: a saved agent's policy as an ONNX model (input obs,
    outputs the network's output and the greedy action). Returns the policy. `say(line)`
    hears, once every input is checked, that the conversion (a minute or more) begins."""
    from bcrl.tools import export_onnx

    if format not in export_onnx.FORMATS:
        raise ConfigError(f"`format` {format!r}: allowed: {', '.join(export_onnx.FORMATS)}")
    if Path(out).suffix.lower() != ".onnx":
        raise ConfigError(f"`out` {str(out)!r}: write an .onnx file")
    paths.check_out_file(out)
    export_onnx.check_available()
    from bcrl.io.agent import load

    policy = load(path, seed=agent_seed, trust_unsealed=trust_unsealed)
    if say:
        say(f"converting seed {policy.seed}'s policy to ONNX (jax2onnx traces it: a while)")
    export_onnx.export(policy, out)
    return policy
