"""The verdict rule every report uses (analysis/compare.py): BCa and percentile intervals,
Holm-Bonferroni over a report's family, the three words, no verdict from too few seeds; and
the two report bugs of the second look (ranking agreement, C3 over unequal budgets)."""

import numpy as np
import pandas as pd

from bcrl import stats
from bcrl.analysis import claims, compare, tuning_report
from bcrl.analysis.data import PanelRun
from bcrl.config import TrainConfig

RNG = np.random.default_rng(0)
BASE = RNG.normal(0, 1, 10)


def test_holm_keeps_a_strong_effect_clear_and_demotes_a_marginal_one_in_a_large_family():
    strong = compare.difference(BASE + 5, BASE)
    # a shift whose 95% interval just excludes 0: clear alone, not among 30 comparisons
    marginal = compare.difference(BASE + 1.1, BASE)
    assert marginal.bca[0] > 0, "the fixture must exclude 0 at 95%"
    # 28 null comparisons of their own runs (the same one 28 times would be one test)
    nothing = [compare.difference(BASE, RNG.normal(0, 1, 10)) for _ in range(28)]
    alone = compare.holm([marginal])
    assert alone == [compare.CLEAR]
    family = compare.holm([strong, marginal, *nothing])
    assert family[0] == compare.CLEAR
    assert family[1] == compare.WEAK
    assert compare.verdict(marginal, family[1]) == "backward better (weak)"
    assert compare.verdict(strong, family[0]) == "backward better (clear)"


def test_no_verdict_word_from_fewer_than_five_seeds():
    d = compare.difference(BASE[:2] + 50, BASE[:2])
    [word] = compare.holm([d])
    assert word == compare.TOO_FEW
    assert compare.verdict(d, word) == "2 seeds: too few for a verdict"
    assert compare.family_size([d]) == 0


def test_a_difference_whose_intervals_disagree_shows_both():
    d = compare.difference(BASE + 0.9, BASE)
    d = compare.Difference(d.x, d.y, 0.9, (-0.1, 1.8), (0.1, 1.7), d.p_value, d.improvement)
    assert d.intervals_disagree
    assert compare.interval_text(d, 1) == "0.9 [-0.1, 1.8] (percentile [0.1, 1.7])"


def test_the_sweep_pairing_rule_needs_equal_rates_and_the_tuned_one_does_not():
    bwd = TrainConfig(order="backward", lr=1e-4)
    assert compare.order_pair(bwd, bwd.replace(order="forward", lr=3e-5))
    assert not compare.order_pair(bwd, bwd.replace(order="forward", lr=3e-5), False)
    assert compare.order_pair(bwd, bwd.replace(order="forward"), False)


def test_ranking_agreement_counts_a_tau_that_is_one_up_to_rounding(monkeypatch, tmp_path):
    """scipy's Kendall tau of two equal rankings can be 0.9999999999999999: `tau == 1.0`
    counted such a group as disagreeing (fig3-tuned said 1 of 4 where its table showed 2)."""
    check = {
        "config": TrainConfig(),
        "episodes": 3000,
        "seeds": 10,
        "lrs": np.array([1e-5, 3e-5, 1e-4]),
        "short": np.array([1.0, 2.0, 3.0]),
        "full": np.array([10.0, 20.0, 30.0]),
        "tau": 0.9999999999999999,
        "same_best": True,
    }
    monkeypatch.setattr(tuning_report, "ranking_check", lambda *a: [check])

    class Exp:
        env = "CartPole-v1"

        class tune:
            score = "mean_return"

    text = "\n".join(tuning_report.ranking_check_lines(tmp_path, Exp, 1000))
    assert "is the full budget's on 1 of 1 groups" in text


def _run(label, returns_per_seed, episodes, algo):
    metrics = [pd.DataFrame({"return": r, "episode": np.arange(len(r))}) for r in returns_per_seed]
    cfg = TrainConfig(algo=algo, order="backward", episodes=episodes)
    return PanelRun(label, cfg, metrics, threshold=475.0)


def test_c3_compares_mean_returns_over_the_same_episodes():
    """C3's 'with baseline' runs 1,000 episodes, REINFORCE 3,000: their mean returns over all
    episodes compare different stretches of training; over the shared first 1,000 they agree."""
    early = np.full(1000, 100.0)
    reinforce = [np.concatenate([early, np.full(2000, 400.0)]) for _ in range(10)]
    baseline = [early.copy() for _ in range(10)]
    runs = {
        "with baseline": _run("with baseline", baseline, 1000, "reinforce-baseline"),
        "REINFORCE": _run("REINFORCE", reinforce, 3000, "reinforce"),
    }

    class Data:
        def __call__(self, figure, panel, label):
            return runs[label]

        def panel_runs(self, figure, panel):
            return runs

    check = claims.Check("better", "fig2", "c", "with baseline", "REINFORCE")
    _, text = claims.evaluate_check(check, Data())
    assert "mean return with baseline - REINFORCE over the first 1000 episodes = 0 [0, 0]" in text


def test_a_runner_up_within_noise_of_the_chosen_rate_is_a_near_tie():
    from bcrl.experiments.tuning import ArmTuning, runner_up_tie

    def tuned(scores):
        rates = tuple(sorted(scores))
        best = max(rates, key=lambda r: stats.iqm(scores[r]))
        div = dict.fromkeys(rates, False)
        return ArmTuning(TrainConfig(), rates, scores, div, (), best)

    close = {1e-4: BASE + 10.0, 3e-4: BASE[::-1] + 10.2, 1e-3: BASE}
    apart = {1e-4: BASE + 10.0, 3e-4: BASE + 20.0, 1e-3: BASE}
    assert runner_up_tie(tuned(close)) == 1e-4
    assert runner_up_tie(tuned(apart)) is None


def test_a_comparison_of_the_same_runs_twice_is_one_test_of_the_family():
    rng = np.random.default_rng(3)
    a, b = rng.normal(1.0, 1.0, 10), rng.normal(0.0, 1.0, 10)
    d, again = compare.difference(a, b), compare.difference(a.copy(), b.copy())
    other = compare.difference(rng.normal(0, 1, 10), rng.normal(0, 1, 10))
    assert compare.family_size([d, again, other]) == 2
    pair = compare.holm([d, other])  # the family without the repeat
    assert compare.holm([d, again, other]) == [pair[0], pair[0], pair[1]]


def test_the_family_line_says_when_no_comparison_can_have_a_verdict():
    few = compare.difference(BASE[:2] + 1, BASE[:2])
    assert compare.family_line([few, few]) == (
        "No verdicts: every comparison has fewer than 5 seeds a side."
    )
    assert compare.family_line([compare.difference(BASE + 1, BASE)]) == (
        "Family: the 1 comparison of this table."
    )


def test_a_comparison_where_neither_arm_learned_gets_no_verdict_and_leaves_the_family():
    # two idle arms a few tenths apart with almost no spread (the A/A's false clears: A2C with
    # one-step targets at about 10.5 on every seed) would be clear; here they say nothing
    idle = compare.difference(10.5 + 0.01 * BASE + 0.3, 10.5 + 0.01 * BASE, (False, False))
    assert compare.holm([compare.difference(idle.x, idle.y)]) == [compare.CLEAR]
    marginal = compare.difference(BASE + 1.1, BASE, (True, True))
    words = compare.holm([marginal, idle])
    assert words == [compare.CLEAR, compare.NEITHER_LEARNED]
    assert words[0] == compare.holm([marginal])[0]  # the idle row does not grow the family
    assert compare.verdict(idle, words[1]) == "neither arm learned: no verdict"
    assert compare.family_size([marginal, idle]) == 1
    assert compare.family_line([marginal, idle]) == (
        "Family: the 1 comparison of this table, less 1 where neither arm learned (no verdict)."
    )
    assert compare.family_line([idle]) == (
        "No verdicts: in every comparison neither arm learned, or an arm has too few seeds."
    )
    # one arm that learned keeps the comparison in the family
    one = compare.difference(idle.x, idle.y, (True, False))
    assert compare.holm([one]) == [compare.CLEAR]


def test_an_arm_learned_when_its_last_episodes_are_clearly_above_its_first():
    rng = np.random.default_rng(1)
    rising = [np.linspace(20, 200, 300) + rng.normal(0, 5, 300) for _ in range(5)]
    flat = [np.full(300, 9.4) + rng.normal(0, 0.5, 300) for _ in range(5)]
    collapsed = [np.r_[np.linspace(20, 200, 150), np.full(150, 9.3)] for _ in range(5)]
    assert compare.learned(rising)
    assert not compare.learned(flat)
    assert not compare.learned(collapsed)  # ends below where it began
    # the windows: a fifth of the shortest run, so 10-episode runs compare 2 against 2
    assert compare.learned([np.r_[[10.0, 11.0], np.zeros(6), [50.0, 52.0]]] * 5)
    # per seed: 6 of 10 seeds that learn within 50 episodes beside 4 that never do is an arm
    # that learned (navix's backward arm), though IQM(last) - IQM(first) over seeds spans 0
    fast = np.r_[np.linspace(0, 0.95, 50), np.full(450, 0.95)] + rng.normal(0, 0.02, 500)
    bimodal = [fast] * 6 + [np.zeros(500)] * 4
    first, last = (
        np.array([x[s].mean() for x in bimodal]) for s in (slice(100), slice(-100, None))
    )
    assert stats.difference_ci(last, first)[1] < 0  # the unpaired interval reaches below 0
    assert compare.learned(bimodal)
    run = PanelRun("r", TrainConfig(), [pd.DataFrame({"return": r}) for r in rising], None)
    assert run.learned


def test_on_deepsea_an_arm_that_only_learns_to_avoid_the_move_cost_did_not_learn():
    avoid = [np.r_[np.full(100, -0.01), np.full(400, -0.0005)] for _ in range(5)]
    found = [np.r_[np.full(100, -0.01), np.full(400, 0.97)] for _ in range(5)]
    floor = compare.learned_floor("gymnax:DeepSea-bsuite?size=10")
    assert floor == 0.0
    assert compare.learned(avoid) and not compare.learned(avoid, floor)
    assert compare.learned(found, floor)
    assert compare.learned_floor("gymnax:CartPole-v1") is None
    frames = [pd.DataFrame({"return": r}) for r in avoid]
    cfg = TrainConfig(env="gymnax:DeepSea-bsuite?size=10")
    assert not PanelRun("r", cfg, frames, None).learned


def test_under_a_step_budget_to_solve_counts_env_steps_and_an_unsolved_seed_the_budget():
    cfg = TrainConfig(env="gymnax:CartPole-v1", episodes=100_000, total_steps=1_000)
    solves = pd.DataFrame({"return": [5.0, 7.0, 12.0, 13.0], "env_steps": [5, 12, 24, 37]})
    never = pd.DataFrame({"return": [5.0, 6.0, 4.0], "env_steps": [300, 650, 1_000]})
    run = PanelRun("r", cfg, [solves, never], threshold=10.0, window=1)
    assert run.solve_unit == "env steps"
    assert run.solve.tolist() == [24.0, 1_000.0]  # not the episode cap of 100,000
    by_episodes = PanelRun("r", cfg.replace(total_steps=None), [solves, never], 10.0, window=1)
    assert by_episodes.solve.tolist() == [3.0, 100_000.0]
