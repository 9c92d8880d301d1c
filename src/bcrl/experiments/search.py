"""Search over any config fields, with pruning: a spec with `[search]` instead of a sweep's
`[grid]`, sampled by Optuna (the `search` extra), every trial a stored run.

    name = "baseline-search"
    [base]                          # fields every trial shares
    env = "gymnax:CartPole-v1"
    algo = "reinforce-baseline"
    episodes = 300
    [search]
    sampler = "tpe"                 # grid | random | tpe
    trials = 16                     # finished trials (complete or pruned) to run
    seeds = [100, 101, 102, 103, 104]   # tuning seeds: never the evaluation seeds
    score = "mean_return"           # as [tune]'s
    pruner = "median"               # none | median: Optuna's MedianPruner
    seed = 0                        # the sampler's
    [search.fields]
    lr = { low = 1e-5, high = 1e-3, log = true }    # a range (float, or int with int = true)
    order = ["forward", "backward"]                 # choices

A trial trains its config on the tuning seeds one at a time; after each seed its score so far
(the IQM of the finished seeds' scores, as [tune] scores a rate) goes to the pruner, which may
stop it. The best trial is then trained on the evaluation seeds (0-9 by default).

Resuming: the study lives in DIR/search.db (SQLite) beside the run store DIR/runs. A rerun
never retrains a finished trial; a trial a kill interrupted is marked failed and its
parameters are asked again first, its stored seeds read back, not retrained. The sampler is
seeded afresh before each ask with `seed` plus the number of finished trials, so a resumed
search asks what an uninterrupted one would have.

This module is the trial loop over the study and the store; the spec's parsing (the `Search`
record, `parse`, `load`) is `search_spec.py`, the report `analysis.search_report`.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
from pathlib import Path

import numpy as np

from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments.search_spec import Search
from bcrl.experiments.tuning import SCORES
from bcrl.io import files, store

MANIFEST = "search.json"
DATABASE = "search.db"


def check_available() -> None:
    if importlib.util.find_spec("optuna") is None:
        raise ConfigError("bcrl search needs Optuna: pip install -e '.[search]'")


def claim_folder(root: Path, search: Search, text: str, write: bool = True) -> None:
    """DIR holds one search: its spec text is recorded; another spec is refused (the
    evaluation seeds may differ between runs)."""
    record = {"name": search.name, "spec": text}
    files.claim_folder(root, MANIFEST, "search", record, lambda old: old.get("spec") == text, write)


def _sampler(search: Search, finished: int):
    import optuna

    seed = search.seed + finished
    if search.sampler in ("grid", "random"):  # grid points come enqueued (_next_grid_point)
        return optuna.samplers.RandomSampler(seed=seed)
    return optuna.samplers.TPESampler(seed=seed, n_startup_trials=min(5, search.trials))


def _next_grid_point(search: Search, study) -> dict | None:
    """The grid sampler: every point once, in an order shuffled by `seed`. Written here, not
    Optuna's GridSampler, which calls Study.stop, allowed only inside Study.optimize, while a
    resumable search asks and tells one trial at a time."""

    import optuna

    points = list(itertools.product(*(range(len(v)) for v in search.fields.values())))
    order = np.random.default_rng(search.seed).permutation(len(points))
    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    seen = {
        tuple(t.params[k] for k in search.fields)
        for t in study.get_trials(deepcopy=False)
        if t.state in states or t.state == optuna.trial.TrialState.WAITING
    }
    for i in order:
        if points[i] not in seen:
            return dict(zip(search.fields, points[i], strict=True))
    return None


def _suggest(trial, search: Search) -> dict:
    """A trial's parameters; choices are suggested by index (Optuna stores plain values)."""
    params = {}
    for k, v in search.fields.items():
        if isinstance(v, tuple):
            params[k] = v[trial.suggest_categorical(k, list(range(len(v))))]
        elif v.integer:
            params[k] = trial.suggest_int(k, int(v.low), int(v.high), log=v.log)
        else:
            params[k] = trial.suggest_float(k, v.low, v.high, log=v.log)
    return params


def _study(root: Path, search: Search):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    pruner = (
        optuna.pruners.MedianPruner(n_startup_trials=2)
        if search.pruner == "median"
        else optuna.pruners.NopPruner()
    )
    return optuna.create_study(
        study_name=search.name,
        storage=f"sqlite:///{root / DATABASE}",
        direction="maximize",
        pruner=pruner,
        load_if_exists=True,
    )


def seed_score(root: Path, cfg: TrainConfig, seed: int, score: str) -> float | None:
    """A stored tuning run's score (a diverged run scores -inf, as [tune] never picks it)."""
    got = store.read_run(root, cfg, seed)
    if got is None:
        return None
    rec, m = got
    if rec.get("status") == "diverged":
        return -math.inf
    return SCORES[score](m["return"].to_numpy())


def run(
    root: Path,
    search: Search,
    *,
    seed_batch: int | None = None,
    log=print,
    train_seed=None,
) -> None:
    """Run the search's trials into `root` until `trials` have finished. `train_seed(cfg,
    seed)` trains one run into the store (default: the runner's run_config)."""
    import optuna

    from bcrl import stats
    from bcrl.experiments.runner import run_config

    train_seed = train_seed or (lambda cfg, seed: run_config(root, cfg, [seed], None, seed_batch))
    root.mkdir(parents=True, exist_ok=True)
    study = _study(root, search)
    running = [t for t in study.trials if t.state == optuna.trial.TrialState.RUNNING]
    for t in running:  # a kill interrupted them: asked again, first, with the same parameters
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
        study.enqueue_trial(t.params, skip_if_exists=False)
        log(f"trial {t.number} was interrupted: its parameters are tried again first")
    done_states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    while True:
        finished = sum(t.state in done_states for t in study.get_trials(deepcopy=False))
        if finished >= search.trials:
            break
        study.sampler = _sampler(search, finished)
        waiting = any(
            t.state == optuna.trial.TrialState.WAITING for t in study.get_trials(deepcopy=False)
        )
        if search.sampler == "grid" and not waiting:
            point = _next_grid_point(search, study)
            if point is None:
                break
            study.enqueue_trial(point)
        trial = study.ask()
        params = _suggest(trial, search)
        cfg = search.config(params, seeds=(search.seeds[0],))
        scores: list[float] = []
        pruned = False
        for k, seed in enumerate(search.seeds):
            s = seed_score(root, cfg, seed, search.score)
            if s is None:
                train_seed(cfg, seed)
                s = seed_score(root, cfg, seed, search.score)
            scores.append(-math.inf if s is None else s)
            value = _trial_value(scores, stats)
            trial.report(value, step=k)
            if k + 1 < len(search.seeds) and trial.should_prune():
                pruned = True
                break
        label = ", ".join(f"{k}={param_text(v)}" for k, v in params.items())
        if pruned:
            study.tell(trial, state=optuna.trial.TrialState.PRUNED)
            log(f"trial {trial.number} ({label}): pruned after {len(scores)} seed(s), {value:.1f}")
        else:
            study.tell(trial, value)
            log(f"trial {trial.number} ({label}): {value:.1f}")


def _trial_value(scores: list[float], stats) -> float:
    finite = np.array([s for s in scores if math.isfinite(s)])
    if len(finite) < len(scores):  # a diverged seed: the trial is never the best
        return -1e30
    return float(stats.iqm(finite))


def param_text(v) -> str:
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def trials(root: Path, search: Search) -> list[dict]:
    """The finished trials (number, state, parameters, value, seeds scored), read from the
    study and checked against the store: a trial's score is recomputed from its stored runs."""
    import optuna

    if not (root / DATABASE).is_file():
        return []
    study = _study(root, search)
    out = []
    for t in study.trials:
        if t.state not in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED):
            continue
        params = {}
        for k, v in search.fields.items():
            params[k] = v[t.params[k]] if isinstance(v, tuple) else t.params[k]
        cfg = search.config(params, seeds=(search.seeds[0],))
        scores = [seed_score(root, cfg, s, search.score) for s in search.seeds]
        scored = [s for s in scores if s is not None]
        out.append(
            {
                "number": t.number,
                "state": "pruned" if t.state == optuna.trial.TrialState.PRUNED else "complete",
                "params": params,
                "config": cfg,
                "value": t.value
                if t.value is not None
                else t.intermediate_values.get(max(t.intermediate_values, default=0)),
                "scores": scored,
            }
        )
    return out


def best(rows: list[dict]) -> dict:
    complete = [r for r in rows if r["state"] == "complete"]
    if not complete:
        raise ConfigError("no trial of this search completed (every one was pruned)")
    return max(complete, key=lambda r: (r["value"], -r["number"]))


def evaluate_best(root: Path, search: Search, eval_seeds, seed_batch=None, log=print) -> dict:
    """Train the best complete trial on the evaluation seeds (stored seeds are read back)."""
    from bcrl.experiments.runner import missing_seeds, run_config

    search.check_disjoint(eval_seeds)
    top = best(trials(root, search))
    cfg = top["config"]
    todo = missing_seeds(root, cfg, list(eval_seeds))
    if todo:
        log(f"best trial {top['number']}: training it on evaluation seeds {seed_span(todo)}")
        run_config(root, cfg, todo, None, seed_batch)
    return top


def seed_span(seeds) -> str:
    s = list(seeds)
    return f"{s[0]}-{s[-1]}" if s == list(range(s[0], s[0] + len(s))) else ",".join(map(str, s))
