"""Learning-rate tuning inside an experiment spec: every arm of a panel gets the same grid and
budget, is tuned on seeds it is never scored on, and is evaluated at its own best rate.

Protocol (one definition, used by the runner and the report):
  1. each arm trains at every rate of the grid on the tuning seeds, for `episodes` episodes
     (default: the panel's budget; a shorter one only where the report's ranking check shows
     the ranking of rates at that length predicts it at the full budget);
  2. a run's score is SCORES[score] of its returns; a rate's score is the IQM of its runs'
     scores across the tuning seeds; a rate at which a tuning seed diverged is not chosen
     unless every rate diverged;
  3. the arm's rate is the argmax (ties: the smaller rate); when it is the largest or the
     smallest rate tried, the grid is extended one step on the 1-3-10 ladder in that
     direction, trained on the tuning seeds and the choice made again, at most
     `extend` times per arm (which is per side: the best of a grown grid is the new rate or
     the old, now interior, so an arm never turns to the other edge);
  4. the arm trains at its chosen rate on the evaluation seeds, which the tuning seeds never
     overlap;
  5. where the runner-up rate is not clearly apart from the chosen one on the tuning seeds
     (`near_tie`; at the tuning budget, or at the full budget where the tuning budget was
     shorter and the full-budget runs on the tuning seeds are stored), the report flags a
     near-tie: a verdict at the chosen rate is fragile
     until the runner-up is evaluated too: the runner trains it on the evaluation seeds after
     the panel's chosen configs, and the report gives each verdict at the runner-up as well.
Every step reads the store only, so a killed tuning resumes where it stopped.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from bcrl.config import KERNELS, TrainConfig, check_fields, parse_seeds
from bcrl.errors import ConfigError
from bcrl.io import store

DEFAULT_SEEDS = (100, 101, 102, 103, 104)
SCORES = {
    # the area under the learning curve: also ranks runs that never reach the threshold
    "mean_return": lambda r: float(np.mean(r)),
    "final_return": lambda r: float(np.mean(r[-100:])),
}


@dataclass(frozen=True)
class Tune:
    lrs: tuple[float, ...]
    seeds: tuple[int, ...] = DEFAULT_SEEDS
    score: str = "mean_return"
    extend: int = 1  # grid steps an arm may add at an edge of the grid
    episodes: int | None = None  # the tuning runs' budget; None: the panel's
    kernel: str | None = None  # the tuning runs' kernel; None: the arm's

    @classmethod
    def parse(cls, where: str, d: dict) -> Tune:
        check_fields(
            f"{where} [tune]", d, {"lrs", "seeds", "score", "extend", "episodes", "kernel"}
        )
        lrs = d.get("lrs")
        if not isinstance(lrs, list) or not lrs:
            raise ConfigError(f"{where} [tune]: lrs must be a non-empty list of rates, got {lrs!r}")
        for lr in lrs:
            if isinstance(lr, bool) or not isinstance(lr, int | float) or not lr > 0:
                raise ConfigError(f"{where} [tune]: rates must be positive numbers, got {lr!r}")
            if not math.isfinite(lr):
                raise ConfigError(f"{where} [tune]: rates must be finite, got {lr!r}")
        if len(set(lrs)) != len(lrs):
            raise ConfigError(f"{where} [tune]: lrs repeat a rate: {lrs!r}")
        try:
            seeds = parse_seeds(d.get("seeds", list(DEFAULT_SEEDS)))
        except ConfigError as e:
            raise ConfigError(f"{where} [tune]: {e}") from None
        score = d.get("score", "mean_return")
        if score not in SCORES:
            raise ConfigError(
                f"{where} [tune]: unknown score {score!r}; allowed: {', '.join(SCORES)}"
            )
        extend = d.get("extend", 1)
        if isinstance(extend, bool) or not isinstance(extend, int) or not 0 <= extend <= 4:
            raise ConfigError(
                f"{where} [tune]: extend must be an integer in [0, 4], got {extend!r}"
            )
        episodes = d.get("episodes")
        if episodes is not None and (
            isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1
        ):
            raise ConfigError(
                f"{where} [tune]: episodes must be a positive integer (the tuning runs' "
                f"budget), got {episodes!r}"
            )
        kernel = d.get("kernel")
        if kernel is not None and kernel not in KERNELS:
            raise ConfigError(
                f"{where} [tune]: unknown kernel {kernel!r}; allowed: {', '.join(KERNELS)}"
            )
        lrs_ = tuple(float(x) for x in sorted(lrs))
        return cls(lrs_, tuple(seeds), score, extend, episodes, kernel)

    def run_config(self, arm: TrainConfig, lr: float) -> TrainConfig:
        """The tuning run of an arm at a rate: the rate, the tuning budget if shorter, and the
        tuning kernel if one is set (the fused kernel computes what the JAX path does, to
        float32 rounding; only the chosen rate carries over to the evaluation runs)."""
        cfg = with_lr(arm, lr)
        if self.episodes is not None and self.episodes < cfg.episodes:
            cfg = cfg.replace(episodes=self.episodes)
        if self.kernel is not None:
            cfg = cfg.replace(kernel=self.kernel)
        return cfg

    def check_disjoint(self, eval_seeds) -> None:
        both = sorted(set(self.seeds) & set(eval_seeds))
        if both:
            raise ConfigError(
                f"evaluation seeds {both} are also tuning seeds {list(self.seeds)}; "
                "an arm must not be scored on the seeds its rate was chosen on"
            )


def with_lr(cfg: TrainConfig, lr: float) -> TrainConfig:
    """An arm at another rate: lr and, where the arm sets one, value_lr move together."""
    return cfg.replace(lr=lr, value_lr=None if cfg.value_lr is None else lr)


def ladder_step(lr: float, up: bool) -> float:
    """The next rate on the 1-3-10 ladder (1e-4 -> 3e-4 -> 1e-3), rounded to 3 digits."""
    k = math.floor(math.log10(lr) + 1e-9)
    m = lr / 10**k
    if up:
        nxt = 3 * 10**k if m < 2 else 10 ** (k + 1)
    else:
        nxt = 10 ** (k - 1) * 3 if m < 2 else 10**k
    return float(f"{nxt:.3g}")


@dataclass(frozen=True)
class ArmTuning:
    """One arm's tuning as read from the store."""

    arm: TrainConfig  # the arm's config at its spec rate (the rate is replaced)
    rates: tuple[float, ...]  # tried so far, ascending
    scores: dict  # rate -> per-seed scores (np.ndarray) of the finished tuning runs
    diverged: dict  # rate -> any tuning seed diverged
    missing: tuple[tuple[TrainConfig, tuple[int, ...]], ...]  # tuning runs still to train
    chosen: float | None  # None while runs are missing or an extension is due
    tune: Tune | None = None  # the protocol it was tuned by (its panel's)
    # rate -> per-seed scores at the arm's own budget, where the tuning budget was shorter
    # and those runs are stored for every tuning seed without a divergence (the ranking check's)
    full: dict = field(default_factory=dict)

    def config(self) -> TrainConfig:
        if self.chosen is None:
            raise ValueError("no rate chosen yet: tuning runs are missing")
        return with_lr(self.arm, self.chosen)


def rate_score(per_seed: np.ndarray) -> float:
    from bcrl.stats import iqm

    return iqm(per_seed)


def choose(rates, scores: dict, diverged: dict) -> float:
    """argmax of the rate scores (ties: the smaller rate), diverged rates last."""
    ok = [r for r in rates if not diverged[r]] or list(rates)
    return max(sorted(ok), key=lambda r: (rate_score(scores[r]), -r))


def near_tie(t: ArmTuning) -> tuple[float, str] | None:
    """(the runner-up rate, "tuning budget" or "full budget") when the runner-up is not clearly
    apart from the chosen rate on the tuning seeds (the 95% BCa interval of IQM(chosen) -
    IQM(runner-up) reaches 0, exact: `stats.clearly_above`), at the tuning budget or, where
    that was shorter, at the full budget's stored runs; else None. A near-tie: a verdict at
    the chosen rate may not hold at the runner-up's."""
    from bcrl.stats import clearly_above

    if t.chosen is None:
        return None
    budgets: tuple[tuple[dict, dict, str], ...] = (
        (t.scores, t.diverged, "tuning budget"),
        (t.full, {}, "full budget"),
    )
    for scores, diverged, budget in budgets:
        ok = [r for r in scores if r != t.chosen and not diverged.get(r, False)]
        if t.chosen not in scores or not ok:
            continue
        second = max(sorted(ok), key=lambda r: (rate_score(scores[r]), -r))
        if not clearly_above(scores[t.chosen], scores[second]):
            return second, budget
    return None


def runner_up_tie(t: ArmTuning) -> float | None:
    """The near-tie runner-up rate (`near_tie`), or None."""
    tie = near_tie(t)
    return None if tie is None else tie[0]


def runner_ups(tunings: dict) -> dict[TrainConfig, TrainConfig]:
    """chosen config -> the same arm at its near-tie runner-up rate, for every arm of a tuned
    experiment's tunings (arm -> ArmTuning) that has one."""
    out = {}
    for t in tunings.values():
        tie = runner_up_tie(t)
        if tie is not None:
            out[t.config()] = with_lr(t.arm, tie)
    return out


def run_score(root, cfg: TrainConfig, seed: int, score: str) -> tuple[float, bool] | None:
    got = store.read_run(root, cfg, seed)
    if got is None:
        return None
    rec, metrics = got
    return SCORES[score](metrics["return"].to_numpy()), rec["status"] == "diverged"


def tune_arm(root, arm: TrainConfig, tune: Tune) -> ArmTuning:
    rates = list(tune.lrs)
    extensions = 0
    while True:
        scores, diverged, missing = {}, {}, []
        for lr in rates:
            cfg = tune.run_config(arm, lr)
            got = {s: run_score(root, cfg, s, tune.score) for s in tune.seeds}
            todo = tuple(s for s, v in got.items() if v is None)
            if todo:
                missing.append((cfg, todo))
                continue
            done = {s: v for s, v in got.items() if v is not None}
            scores[lr] = np.array([done[s][0] for s in tune.seeds])
            diverged[lr] = any(done[s][1] for s in tune.seeds)
        if missing:
            return ArmTuning(arm, tuple(rates), scores, diverged, tuple(missing), None, tune)
        best = choose(rates, scores, diverged)
        edge = best == rates[-1] or best == rates[0]
        if edge and len(rates) > 1 and extensions < tune.extend:
            rates = sorted([*rates, ladder_step(best, up=best == rates[-1])])
            extensions += 1
            continue
        full = _full_budget_scores(root, arm, tune, rates)
        return ArmTuning(arm, tuple(rates), scores, diverged, (), best, tune, full)


def _full_budget_scores(root, arm: TrainConfig, tune: Tune, rates) -> dict:
    """rate -> per-seed scores of the arm's tuning runs at its own budget, where the tuning
    budget is shorter, for the rates stored on every tuning seed with no divergence."""
    if tune.episodes is None or tune.episodes >= arm.episodes:
        return {}
    out = {}
    for lr in rates:
        cfg = tune.run_config(arm, lr).replace(episodes=arm.episodes)
        got = [run_score(root, cfg, s, tune.score) for s in tune.seeds]
        if all(g is not None and not g[1] for g in got):
            out[lr] = np.array([g[0] for g in got if g is not None])
    return out


def tune_experiment(root, exp) -> dict:
    """arm config -> its ArmTuning, for every arm of a tuned experiment (each arm once, by
    its panel's protocol)."""
    return {arm: tune_arm(root, arm, t) for arm, t in exp.arm_tunes().items()}


def resolve(exp, tunings: dict):
    """The experiment with every arm at its chosen rate: the panels whose arms are all
    chosen (a panel still tuning is left out), or None while no panel is ready."""
    panels = []
    for p in exp.panels:
        if any(tunings[r.config].chosen is None for r in p.runs + p.reference):
            continue
        runs = tuple(replace(r, config=tunings[r.config].config()) for r in p.runs)
        ref = tuple(
            type(r)(
                f"one step per episode, lr {tunings[r.config].chosen:g}", tunings[r.config].config()
            )
            for r in p.reference
        )
        panels.append(replace(p, runs=runs, reference=ref))
    return replace(exp, panels=tuple(panels), resolved=True) if panels else None


def owned_runs(root, exp, seeds=None) -> dict[TrainConfig, set[int] | None]:
    """`stored_configs` with the seeds each is trained on for `exp`: a tuning run's tuning
    seeds, an evaluated config's `seeds` (None: any seed)."""
    every = None if seeds is None else set(seeds)
    if exp.resolved:
        return {c: every for c in exp.configs()}
    out: dict[TrainConfig, set[int] | None] = {}

    def add(cfg, these):
        have = out.get(cfg, set())
        out[cfg] = None if these is None or have is None else have | set(these)

    tunings = tune_experiment(root, exp)
    for t in tunings.values():
        tune = t.tune or exp.tune
        for lr in t.rates:
            add(tune.run_config(t.arm, lr), tune.seeds)
        if t.chosen is not None:
            add(t.config(), every)
    for cfg in runner_ups(tunings).values():
        add(cfg, every)
    return out


def stored_configs(root, exp) -> list[TrainConfig]:
    """Every config an experiment trains: a tuned one's tuning runs tried so far and its
    chosen configs, a plain one's runs."""
    if exp.resolved:
        return exp.configs()
    out: dict[TrainConfig, None] = {}
    tunings = tune_experiment(root, exp)
    for t in tunings.values():
        for lr in t.rates:
            out.setdefault((t.tune or exp.tune).run_config(t.arm, lr), None)
        if t.chosen is not None:
            out.setdefault(t.config(), None)
    for cfg in runner_ups(tunings).values():
        out.setdefault(cfg, None)
    return list(out)
