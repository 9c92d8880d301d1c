"""The paper's claims C1-C11 as checks on the run store, each with a stated verdict rule.

A claim is a list of checks; it is supported when every check is, contradicted when any is,
and inconclusive otherwise. Episodes-to-solve of an unsolved seed is its episode budget.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bcrl import stats
from bcrl.metrics import WINDOW


@dataclass(frozen=True)
class Check:
    kind: str  # better | within | beyond | no_difference | diverges
    figure: str
    panel: str
    x: str  # run label
    y: str | None = None  # run label compared with (better, no_difference)
    budget: float | None = None  # episodes (within, beyond)


@dataclass(frozen=True)
class Claim:
    id: str
    figure: str
    statement: str
    checks: tuple[Check, ...]


def C(id, fig, statement, *checks):
    return Claim(id, fig, statement, tuple(checks))


CLAIMS = (
    C(
        "C1",
        "2(a)",
        "CartPole, REINFORCE: backward outperforms forward and solves within 3,000 "
        "episodes. (Its 'no difference for the first ~1,000 episodes' is not checked.)",
        Check("better", "fig2", "a", "backward", "forward"),
        Check("within", "fig2", "a", "backward", budget=3000),
    ),
    C(
        "C2",
        "2(b)",
        "CartPole, REINFORCE with baseline: backward solves within ~250 episodes; "
        "forward needs more.",
        Check("within", "fig2", "b", "backward", budget=300),
        Check("better", "fig2", "b", "backward", "forward"),
    ),
    C(
        "C3",
        "2(c)",
        "CartPole: REINFORCE takes ~1,500 episodes to solve; with baseline, under 500. "
        "(Checked: the baseline part, and baseline faster than REINFORCE.)",
        Check("within", "fig2", "c", "with baseline", budget=500),
        Check("better", "fig2", "c", "with baseline", "REINFORCE"),
    ),
    C(
        "C4",
        "3(a)",
        "LunarLander, REINFORCE: backward reaches 200 within 2,000 episodes; forward within 3,000.",
        Check("within", "fig3", "a", "backward", budget=2000),
        Check("within", "fig3", "a", "forward", budget=3000),
    ),
    C(
        "C5",
        "3(b)",
        "LunarLander, REINFORCE with baseline: backward completes within 1,000 "
        "episodes; forward needs more than 2,500.",
        Check("within", "fig3", "b", "backward", budget=1000),
        Check("beyond", "fig3", "b", "forward", budget=2500),
    ),
    C(
        "C6",
        "3(c)",
        "LunarLander: backward REINFORCE and backward REINFORCE with baseline both "
        "reach the goal; the baseline version needs fewer samples.",
        Check("within", "fig3", "c", "REINFORCE", budget=3000),
        Check("within", "fig3", "c", "with baseline", budget=3000),
        Check("better", "fig3", "c", "with baseline", "REINFORCE"),
    ),
    C(
        "C7",
        "4(a)",
        "LunarLander, backward REINFORCE without normalization: some learning rates diverge.",
        Check("diverges", "fig4", "a", "*"),
    ),
    C(
        "C8",
        "4(b)",
        "With return normalization, lr 1e-4 solves within 3,000 episodes.",
        Check("within", "fig4", "b", "lr 1e-4", budget=3000),
    ),
    C(
        "C9",
        "4(c)",
        "At lr 1e-4, with normalization beats without.",
        Check("better", "fig4", "c", "with", "without"),
    ),
    C(
        "C10",
        "5(a)",
        "CartPole, deep network, REINFORCE with baseline: backward does not improve over forward.",
        Check("no_difference", "fig5", "a", "backward", "forward"),
    ),
    C(
        "C11",
        "5(b)",
        "CartPole: the shallow network solves in under 500 episodes; the deep one "
        "needs over 1,500.",
        Check("within", "fig5", "b", "shallow 2x128", budget=500),
        Check("beyond", "fig5", "b", "deep 3x256", budget=1500),
    ),
)

RULES = (
    "better (X needs fewer episodes than Y): supported when the 95% bootstrap CI of "
    "IQM(X) - IQM(Y) of episodes-to-solve lies below 0, contradicted when above 0, else "
    "inconclusive (unsolved seeds count at the budget). within N: supported when the 95% CI of "
    "the IQM episodes-to-solve lies at or below N, contradicted when it lies above N (unsolved "
    "seeds count as never; a contradiction resting on them needs a budget of at least N). "
    "beyond N: the mirror image. When neither run of a 'better' check solves a single seed, "
    "the check compares the final 100-episode averages instead (higher is better, same CI "
    "rule), and every 'better' check also reports the mean-return (area under the curve) "
    "difference. no_difference: "
    "contradicted when X is better by the 'better' rule, else supported (10 seeds cannot show "
    "a small effect). diverges: supported when some learning rate has a diverged seed or ends "
    "below its start (final 100-episode IQM lower than that of the first 100 episodes), "
    "contradicted when none does. A claim is supported when all its checks are, contradicted "
    "when any is, else inconclusive."
)


def evaluate_check(check: Check, data) -> tuple[str, str]:
    """data(figure, panel, label) -> PanelRun with .solve (episodes, per seed), .first, .final,
    .diverged. Returns (verdict, what was measured)."""
    try:
        x = data(check.figure, check.panel, check.x) if check.x != "*" else None
    except KeyError as e:
        return stats.INCONCLUSIVE, f"no data ({e})"
    if check.kind in ("within", "beyond"):
        assert x is not None and check.budget is not None, "names its run and budget"
        never = np.where(x.solved_mask, x.solve, stats.NEVER)
        v, (p, lo, hi) = stats.verdict_solve_time(
            never, check.kind, check.budget, x.config.episodes
        )
        word = "<=" if check.kind == "within" else ">"
        n = x.config.episodes
        return v, (
            f"{check.x}: IQM episodes-to-solve {_episodes(p, n)} [{_episodes(lo, n)}, "
            f"{_episodes(hi, n)}], {x.solved_fraction:.0%} of seeds solved in "
            f"{x.config.episodes} (claim {word} {check.budget:g})"
        )
    if check.kind in ("better", "no_difference"):
        assert x is not None, "a comparison names its run"  # only 'diverges' reads '*'
        y = data(check.figure, check.panel, check.y)
        rule = stats.verdict_better if check.kind == "better" else stats.verdict_no_difference
        # over the episodes both ran: C3 pits 1,000 episodes with baseline against 3,000
        n = min(x.config.episodes, y.config.episodes)
        auc = stats.difference_ci(x.mean_return_over(n), y.mean_return_over(n))
        over = f" over the first {n} episodes" if x.config.episodes != y.config.episodes else ""
        auc_text = f"; mean return {check.x} - {check.y}{over} = {_fmt(auc)}"
        if not x.solved_mask.any() and not y.solved_mask.any():
            # neither solves: episodes-to-solve are all the budget; compare final averages
            v, d = rule(-x.final, -y.final)
            return v, (
                f"neither solves; final 100-episode average {check.x} - {check.y} = "
                f"{_fmt((-d[0], -d[2], -d[1]))}{auc_text}"
            )
        v, d = rule(x.solve, y.solve)
        return v, f"IQM episodes-to-solve {check.x} - {check.y} = {_fmt(d)}{auc_text}"
    if check.kind == "diverges":
        runs = data.panel_runs(check.figure, check.panel)
        bad = [
            label
            for label, r in runs.items()
            if r.diverged.any() or stats.iqm(r.final) < stats.iqm(r.first)
        ]
        short = min(r.config.episodes for r in runs.values()) < 2 * WINDOW
        v = stats.SUPPORTED if bad else (stats.INCONCLUSIVE if short else stats.CONTRADICTED)
        return v, f"diverged or ended below their start: {', '.join(bad) or 'none'}"
    raise ValueError(f"unknown check kind {check.kind!r}")


def _fmt(d) -> str:
    return f"{d[0]:.0f} [{d[1]:.0f}, {d[2]:.0f}]"


def _episodes(v: float, budget: int) -> str:
    """An IQM of episodes-to-solve, where unsolved seeds count as never: "never" when the
    middle half is all unsolved, "> budget" when it mixes solved and unsolved seeds."""
    if v >= stats.NEVER:
        return "never"
    return f"> {budget}" if v > budget else f"{v:.0f}"


def _safe_check(check: Check, data) -> tuple[str, str]:
    try:
        return evaluate_check(check, data)
    except KeyError as e:
        return stats.INCONCLUSIVE, f"no data ({e})"


def evaluate(claim: Claim, data) -> tuple[str, list[str]]:
    results = [_safe_check(c, data) for c in claim.checks]
    verdicts = [v for v, _ in results]
    if all(v == stats.SUPPORTED for v in verdicts):
        overall = stats.SUPPORTED
    elif any(v == stats.CONTRADICTED for v in verdicts):
        overall = stats.CONTRADICTED
    else:
        overall = stats.INCONCLUSIVE
    return overall, [f"{m} ({v})" for v, m in results]


# "Solved" as the paper words it: CartPole "reaches a score of 500" (one episode scoring the
# maximum), LunarLander an "average score" of 200 (the 100-episode average, as in the default
# rule). Envs not listed keep the default rule.
PAPER_SOLVED = {"CartPole-v1": (1, 500.0), "LunarLander-v3": (WINDOW, 200.0)}
SOLVED_RULES = {
    "ma100": "the 100-episode moving average reaches the env's threshold (475 CartPole-v1, "
    "200 LunarLander-v3)",
    "paper": "the paper's words: CartPole, the first episode scoring 500; LunarLander, the "
    "100-episode average reaching 200",
}


def paper_solved(env: str, threshold):
    return PAPER_SOLVED.get(env.removeprefix("gymnax:"), (WINDOW, threshold))


class Retargeted:
    """Data whose figure names map to a tuned spec's (fig2 -> fig2-tuned): the same checks
    then read the tuned runs. A figure without a tuned version raises KeyError."""

    def __init__(self, data, names: dict[str, str]):
        self.data, self.names = data, names

    def _name(self, figure: str) -> str:
        if figure not in self.names:
            raise KeyError(f"{figure} has no tuned version yet")
        return self.names[figure]

    def __call__(self, figure, panel, label):
        return self.data(self._name(figure), panel, label)

    def panel_runs(self, figure, panel):
        return self.data.panel_runs(self._name(figure), panel)
