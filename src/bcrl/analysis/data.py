"""A run store read for a report: the runs of each figure's panels (`StoreData`), each as a
`PanelRun` (per-seed metrics, solve times, final averages, evaluation rows)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from bcrl.analysis import compare
from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments.spec import Experiment, Run
from bcrl.io import store
from bcrl.metrics import WINDOW, solved_episode


@dataclass
class PanelRun:
    label: str
    config: TrainConfig
    metrics: list[pd.DataFrame]  # one per seed
    threshold: float | None
    window: int = WINDOW  # episodes averaged by the "solved" rule (1: a single episode)
    evaluations: list | None = None  # per seed, its eval rows; None: not evaluated in training

    @property
    def final_eval(self) -> np.ndarray:
        """Per seed, the deterministic policy's mean return at its last evaluation point."""
        out = []
        for ev in self.evaluations or []:
            det = ev[ev["mode"] == "deterministic"]
            out.append(det.loc[det["episode"].idxmax(), "mean"])
        return np.array(out, float)

    def _solved(self) -> list[int | None]:
        return [
            solved_episode(m["return"].to_numpy(), self.threshold, self.window)
            for m in self.metrics
        ]

    @property
    def solve_unit(self) -> str:
        """What `solve` counts: 'episodes', or 'env steps' under a step budget."""
        return "episodes" if self.config.total_steps is None else "env steps"

    @property
    def solve(self) -> np.ndarray:
        """Episodes-to-solve per seed, an unsolved seed at the episode budget; under a step
        budget, the env steps until the solving episode's end, an unsolved seed at the budget
        (the episode cap of a step budget is not a budget any run reaches)."""
        if self.config.total_steps is None:
            return np.array(
                [self.config.episodes if e is None else e for e in self._solved()], float
            )
        return np.array(
            [
                self.config.total_steps if e is None else m["env_steps"].to_numpy()[e - 1]
                for e, m in zip(self._solved(), self.metrics, strict=True)
            ],
            float,
        )

    @property
    def learned(self) -> bool:
        """The arm learned (`compare.learned`: its last episodes clearly above its first)."""
        return compare.learned(
            [m["return"].to_numpy() for m in self.metrics], compare.learned_floor(self.config.env)
        )

    @property
    def solved_mask(self) -> np.ndarray:
        return np.array([e is not None for e in self._solved()])

    @property
    def solved_fraction(self) -> float:
        return float(self.solved_mask.mean())

    @property
    def first(self) -> np.ndarray:
        return np.array([m["return"].to_numpy()[:WINDOW].mean() for m in self.metrics])

    @property
    def final(self) -> np.ndarray:
        return np.array([m["return"].to_numpy()[-WINDOW:].mean() for m in self.metrics])

    @property
    def mean_return(self) -> np.ndarray:
        """Mean return over all episodes trained (the area under the learning curve)."""
        return np.array([m["return"].to_numpy().mean() for m in self.metrics])

    def mean_return_over(self, n: int) -> np.ndarray:
        """Mean return over the first n episodes (a diverged seed: over those it ran)."""
        return np.array([m["return"].to_numpy()[:n].mean() for m in self.metrics])

    @property
    def diverged(self) -> np.ndarray:
        """Per seed: the run ended before its budget (episodes, or env steps where set)."""
        budget = self.config.total_steps
        return np.array(
            [
                len(m) < self.config.episodes
                and (budget is None or int(m["env_steps"].iloc[-1]) < budget)
                for m in self.metrics
            ]
        )


class StoreData:
    """The runs of some experiments, read from the store, looked up by figure, panel, label."""

    def __init__(self, root: Path, experiments: list[Experiment], seeds, solved_rule=None):
        """solved_rule(env id, stored threshold) -> (window, threshold) of "solved"; default:
        the 100-episode average reaching the env's threshold."""
        self.root, self.experiments = Path(root), {e.name: e for e in experiments}
        self.seeds = list(seeds)
        self.cache: dict = {}
        self.solved_rule = solved_rule or (lambda env, thr: (WINDOW, thr))

    def with_rule(self, solved_rule) -> StoreData:
        """The same runs (read once) under another definition of "solved"."""
        other = StoreData(self.root, list(self.experiments.values()), self.seeds, solved_rule)
        other.cache = self.cache
        return other

    def run(self, run: Run) -> PanelRun:
        if run.config not in self.cache:
            ms, evs, thr = [], [], None
            for s in self.seeds:
                got = store.read_run(self.root, run.config, s)
                if got is None:
                    continue
                thr = got[0]["env"]["solve_threshold"]
                ms.append(got[1])
                evs.append(store.read_evaluations(self.root, run.config, s))
            if not ms:
                raise KeyError(f"no finished runs of {store.config_key(run.config)}")
            evaluated = all(e is not None and len(e) for e in evs)
            self.cache[run.config] = (ms, thr, evs if evaluated else None)
        ms, thr, evs = self.cache[run.config]
        window, thr = self.solved_rule(run.config.env, thr)
        return PanelRun(run.label, run.config, ms, thr, window, evs)

    def _panel(self, figure: str, panel: str):
        for p in self.experiments[figure].panels:
            if p.id == panel:
                return p
        raise KeyError(f"{figure} panel {panel} is not finished")

    def panel_runs(self, figure: str, panel: str) -> dict[str, PanelRun]:
        p = self._panel(figure, panel)
        return {r.label: self.run(r) for r in p.runs}

    def reference(self, figure: str, panel: str) -> PanelRun | None:
        """The one-step-per-episode reference at its best rate (highest final IQM)."""
        from bcrl import stats

        p = self._panel(figure, panel)
        best = None
        for r in p.reference:
            try:
                pr = self.run(r)
            except KeyError:
                continue
            score = stats.iqm(pr.final)
            if best is None or score > best[0]:
                best = (score, pr)
        return best[1] if best else None

    def __call__(self, figure: str, panel: str, label: str) -> PanelRun:
        return self.panel_runs(figure, panel)[label]


def seeds_in_store(root: Path, experiments: list[Experiment]) -> list[int]:
    """The evaluation seeds with a finished run (tuning seeds are not evaluation seeds)."""
    from bcrl.experiments.tuning import stored_configs

    found = set()
    for exp in experiments:
        for cfg in stored_configs(root, exp):
            d = Path(root) / store.RUNS / store.config_key(cfg)
            found |= {
                int(p.name.split("_")[1]) for p in d.glob("seed_*") if (p / "run.json").is_file()
            }
    found -= {s for e in experiments if e.tune for s in e.tune.seeds}
    if not found:
        raise ConfigError(f"no finished runs in {root}; run `bcrl reproduce ... --out {root}`")
    return sorted(found)
