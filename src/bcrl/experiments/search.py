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

One module (~420 lines) for one job, a search: its spec's parsing and the trial loop over the
study and the store, which share the `Search` record and the study's encoding of choices
(indices). Its report is `analysis.search_report`.
"""

from __future__ import annotations

import importlib.util
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bcrl import envs
from bcrl.config import TrainConfig, check_fields, parse_seeds
from bcrl.errors import ConfigError
from bcrl.experiments.spec import read_toml
from bcrl.experiments.tuning import DEFAULT_SEEDS, SCORES
from bcrl.io import store

SAMPLERS = ("grid", "random", "tpe")
PRUNERS = ("none", "median")
MANIFEST = "search.json"
DATABASE = "search.db"
_FIELDS = {f for f in TrainConfig.__dataclass_fields__ if f != "seeds"}
_NOT_RESULTS = {"episodes_per_call", "seed_batch"}


@dataclass(frozen=True)
class Range:
    low: float
    high: float
    log: bool = False
    integer: bool = False


@dataclass(frozen=True)
class Search:
    name: str
    base: dict
    fields: dict  # field -> Range | tuple of choices
    sampler: str
    trials: int
    seeds: tuple[int, ...]
    score: str
    pruner: str
    seed: int

    def config(self, params: dict, seeds=None) -> TrainConfig:
        values = {k: list(v) if isinstance(v, tuple) else v for k, v in params.items()}
        label = ", ".join(f"{k}={v}" for k, v in params.items())
        return TrainConfig.from_mapping(
            {**self.base, **values, "seeds": list(seeds or self.seeds)},
            where=f"search {self.name} ({label})",
        )

    def check_disjoint(self, eval_seeds) -> None:
        both = sorted(set(self.seeds) & set(eval_seeds))
        if both:
            raise ConfigError(
                f"evaluation seeds {both} are also the search's tuning seeds "
                f"{list(self.seeds)}; a trial must not be scored on the seeds it was chosen on"
            )


def _range(where: str, name: str, d: dict) -> Range:
    check_fields(f"{where} {name}", d, {"low", "high", "log", "int"})
    low, high = d.get("low"), d.get("high")
    integer = d.get("int", False)
    log = d.get("log", False)
    kind = int if integer else int | float
    for v in (low, high):
        if isinstance(v, bool) or not isinstance(v, kind) or not math.isfinite(v):  # type: ignore[arg-type]
            what = "integers" if integer else "numbers"
            raise ConfigError(
                f"{where} {name}: low and high must be finite {what}, got {low!r} and {high!r}"
            )
    if not low < high:  # type: ignore[operator]
        raise ConfigError(f"{where} {name}: low must be below high, got {low!r} and {high!r}")
    if log and not low > 0:  # type: ignore[operator]
        raise ConfigError(f"{where} {name}: a log range needs low > 0, got {low!r}")
    if not isinstance(log, bool) or not isinstance(integer, bool):
        raise ConfigError(f"{where} {name}: log and int are true or false")
    return Range(float(low), float(high), log, integer)  # type: ignore[arg-type]


def parse(doc: dict, source: str) -> Search:
    check_fields(source, doc, {"name", "base", "search"})
    base, spec = doc.get("base", {}), doc.get("search")
    if not isinstance(base, dict):
        raise ConfigError(f"{source}: base must be a table ([base] with fields)")
    if not isinstance(spec, dict):
        raise ConfigError(f"{source}: no [search] table; give one with [search.fields]")
    check_fields(f"{source} [base]", base, _FIELDS)
    where = f"{source} [search]"
    check_fields(where, spec, {"sampler", "trials", "seeds", "score", "pruner", "seed", "fields"})
    fields = _fields(where, spec.get("fields"), base)
    sampler = spec.get("sampler", "tpe")
    if sampler not in SAMPLERS:
        raise ConfigError(f"{where}: unknown sampler {sampler!r}; allowed: {', '.join(SAMPLERS)}")
    if sampler == "grid" and any(isinstance(v, Range) for v in fields.values()):
        raise ConfigError(f"{where}: the grid sampler needs choices (lists), not ranges")
    grid_size = math.prod(len(v) for v in fields.values()) if sampler == "grid" else None
    trials = spec.get("trials", grid_size)
    if isinstance(trials, bool) or not isinstance(trials, int) or not 1 <= trials <= 10_000:
        raise ConfigError(f"{where}: trials must be an integer in [1, 10000], got {trials!r}")
    if grid_size is not None and trials > grid_size:
        raise ConfigError(f"{where}: trials {trials} exceeds the grid's {grid_size} points")
    try:
        seeds = parse_seeds(spec.get("seeds", list(DEFAULT_SEEDS)))
    except ConfigError as e:
        raise ConfigError(f"{where}: {e}") from None
    score = spec.get("score", "mean_return")
    if score not in SCORES:
        raise ConfigError(f"{where}: unknown score {score!r}; allowed: {', '.join(SCORES)}")
    pruner = spec.get("pruner", "median")
    if pruner not in PRUNERS:
        raise ConfigError(f"{where}: unknown pruner {pruner!r}; allowed: {', '.join(PRUNERS)}")
    seed = spec.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**31:
        raise ConfigError(f"{where}: seed must be an integer in [0, 2^31), got {seed!r}")
    name = doc.get("name", Path(source).stem)
    if not isinstance(name, str) or not name.strip():
        raise ConfigError(f"{source}: name must be a non-empty string, got {name!r}")
    out = Search(name, dict(base), fields, sampler, trials, tuple(seeds), score, pruner, seed)

    probe = {k: v[0] if isinstance(v, tuple) else v.low for k, v in fields.items()}
    probe = {
        k: (int(v) if isinstance(fields[k], Range) and fields[k].integer else v)
        for k, v in probe.items()
    }
    envs.resolve(out.config(probe).env)  # a bad base or field fails before any work
    for k, v in fields.items():  # every choice must make a valid config
        if isinstance(v, tuple):
            for choice in v:
                out.config({**probe, k: choice})
        else:
            out.config({**probe, k: int(v.high) if v.integer else v.high})
    return out


def _fields(where: str, raw, base: dict) -> dict:
    """[search.fields]: field -> Range, or a tuple of choices (lists as tuples)."""
    if not isinstance(raw, dict) or not raw:
        raise ConfigError(f"{where}: [search.fields] must name at least one config field")
    check_fields(f"{where}.fields", raw, _FIELDS)
    fields: dict = {}
    for name, v in raw.items():
        if name in _NOT_RESULTS:
            raise ConfigError(f"{where}.fields: {name} does not change results; set it in [base]")
        if name in base:
            raise ConfigError(f"{where}.fields: {name} is also in [base]; give it in one place")
        if isinstance(v, list):
            if not v or len({repr(x) for x in v}) != len(v):
                raise ConfigError(f"{where}.fields: {name} must list distinct choices, got {v!r}")
            fields[name] = tuple(tuple(x) if isinstance(x, list) else x for x in v)
        elif isinstance(v, dict):
            fields[name] = _range(f"{where}.fields", name, v)
        else:
            raise ConfigError(
                f"{where}.fields: {name} must be a list of choices or a range "
                f"{{ low = ..., high = ... }}, got {v!r}"
            )
    return fields


def load(path: str | Path) -> Search:
    path = Path(path)
    doc = read_toml(path, "search")
    return parse(doc, path.name)


def check_available() -> None:
    if importlib.util.find_spec("optuna") is None:
        raise ConfigError("bcrl search needs Optuna: pip install -e '.[search]'")


def claim_folder(root: Path, search: Search, text: str, write: bool = True) -> None:
    """DIR holds one search: its spec text is recorded; another spec is refused (the
    evaluation seeds may differ between runs)."""
    record = {"name": search.name, "spec": text}
    store.claim_folder(root, MANIFEST, "search", record, lambda old: old.get("spec") == text, write)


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
