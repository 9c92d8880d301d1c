"""The tuning protocol of #8: same grid and budget per arm, disjoint seeds, argmax of the
stated score, grid extension at an edge, resumable."""

import numpy as np
import pandas as pd
import pytest
from scipy.stats import trim_mean

from bcrl.cli import main
from bcrl.config import TrainConfig
from bcrl.errors import ConfigError
from bcrl.experiments import runner, spec, tuning
from bcrl.io import store
from conftest import SMALL

TUNED = (
    SMALL.replace('name = "small"', 'name = "tiny-tuned"')
    .replace("[defaults]", "[tune]\nlrs = [1e-3, 1e-2]\nseeds = [100, 101]\nextend = 0\n[defaults]")
    .replace("episodes = 6", "episodes = 5")
    + 'reference = { algo = "reinforce-baseline" }\n'
)


@pytest.fixture
def tiny(tmp_path):
    path = tmp_path / "tiny.toml"
    path.write_text(TUNED)
    return spec.load(str(path))


def _mean_return(root, cfg, seeds):
    return np.array([store.read_metrics(root, cfg, s)["return"].to_numpy().mean() for s in seeds])


def _finished(root, cfg):
    return sorted(
        int(p.parent.name.split("_")[1])
        for p in (root / store.RUNS / store.config_key(cfg)).glob("seed_*/run.json")
    )


def test_tuning_then_evaluation_on_disjoint_seeds(tiny, tmp_path):
    root = tmp_path / "store"
    summary = runner.reproduce([tiny], root, [0, 1], log=lambda s: None)
    tunings = tuning.tune_experiment(root, tiny)
    ties = {arm: tuning.runner_up_tie(t) for arm, t in tunings.items()}
    # 3 arms x 2 rates x 2 tuning seeds, then 3 arms x 2 evaluation seeds, and each near-tie's
    # runner-up on the 2 evaluation seeds
    assert summary["runs"] == 12 + 6 + 2 * sum(t is not None for t in ties.values())
    assert len(tunings) == 3
    for arm, t in tunings.items():
        # the same grid and budget for every arm
        assert t.rates == (1e-3, 1e-2) and arm.episodes == 5
        scores = {lr: _mean_return(root, tuning.with_lr(arm, lr), [100, 101]) for lr in t.rates}
        best = max(t.rates, key=lambda lr: (trim_mean(scores[lr], 0.25), -lr))
        assert t.chosen == best  # the argmax of the stated score, by hand
        for lr in t.rates:
            cfg = tuning.with_lr(arm, lr)
            seeds = _finished(root, cfg)
            # evaluation seeds only at the chosen rate and a near-tie's runner-up
            evaluated = lr == best or lr == ties[arm]
            assert seeds == ([0, 1, 100, 101] if evaluated else [100, 101])
    resolved = tuning.resolve(tiny, tunings)
    assert {r.config.lr for p in resolved.panels for r in p.runs + p.reference} <= {1e-3, 1e-2}
    # a rerun trains nothing new
    assert runner.reproduce([tiny], root, [0, 1], log=lambda s: None)["runs"] == 0


def test_a_near_tie_evaluates_the_runner_up_and_the_report_says_whether_the_verdict_holds(
    tiny, tmp_path
):
    root = tmp_path / "store"
    args = ["reproduce", str(tmp_path / "tiny.toml"), "--seeds", "0-4", "--out", str(root)]
    assert main([*args, "--no-progress"]) == 0
    tunings = tuning.tune_experiment(root, tiny)
    ups = tuning.runner_ups(tunings)
    assert ups, "2 tuning seeds: some arm must be a near-tie"
    for chosen, up in ups.items():
        assert up.lr != chosen.lr and _finished(root, up)[:5] == [0, 1, 2, 3, 4]
    text = (root / "report.md").read_text()
    rows = [r for r in text.splitlines() if r.startswith("| tiny-tuned") and " vs " in r]
    # every runner-up is evaluated: each verdict resting on one says whether it holds there
    assert rows and not any("near-tie untested" in r for r in rows)
    assert any("holds at the runner-up rates" in r or "**fragile**" in r for r in rows)
    # the provenance counts every run the report reads: tuning, chosen rates, runner-ups
    every = list(root.glob("runs/*/seed_*/run.json"))
    tuning_runs = [p for p in every if int(p.parent.name.removeprefix("seed_")) >= 100]
    assert tuning_runs and f"- {len(every)} finished runs (config x seed)" in text
    assert (
        f"{len(every) - len(tuning_runs)} on the evaluation seeds, {len(tuning_runs)} on " in text
    )


def test_killed_between_tuning_and_evaluation_resumes(tiny, tmp_path):
    root = tmp_path / "store"
    runner.reproduce([tiny], root, [0, 1], log=lambda s: None)
    arm = tiny.panels[0].runs[1].config
    chosen = tuning.tune_arm(root, arm, tiny.tune).config()
    before = store.read_metrics(root, chosen, 0)
    for s in (0, 1):  # as if killed after tuning, before the evaluation runs
        for f in store.seed_dir(root, chosen, s).iterdir():
            f.unlink()
    assert runner.reproduce([tiny], root, [0, 1], log=lambda s: None)["runs"] == 2
    after = store.read_metrics(root, chosen, 0)
    pd.testing.assert_frame_equal(
        after.drop(columns="wall_time_s"), before.drop(columns="wall_time_s")
    )


def _fake_run(root, cfg, seed, mean):
    m = pd.DataFrame({"return": np.full(cfg.episodes, float(mean))})
    rec = {"config": cfg.to_dict(), "seed": seed, "status": "done"}
    store.write_run(root, cfg, seed, m, rec)


def test_a_best_rate_at_the_edge_extends_the_grid(tmp_path):
    arm = TrainConfig(env="gymnax:CartPole-v1", episodes=3, hidden=(8,))
    tune = tuning.Tune(lrs=(1e-4, 3e-4), seeds=(100, 101), extend=1)
    for lr, score in ((1e-4, 10), (3e-4, 20)):
        for s in tune.seeds:
            _fake_run(tmp_path, tuning.with_lr(arm, lr), s, score + s)
    t = tuning.tune_arm(tmp_path, arm, tune)
    assert t.chosen is None  # 3e-4 is at the top edge: 1e-3 is tried first
    assert [(c.lr, s) for c, s in t.missing] == [(1e-3, (100, 101))]
    for s in tune.seeds:
        _fake_run(tmp_path, tuning.with_lr(arm, 1e-3), s, 15)
    t = tuning.tune_arm(tmp_path, arm, tune)
    assert t.rates == (1e-4, 3e-4, 1e-3) and t.chosen == 3e-4


def test_extension_goes_one_way_up_to_extend_steps(tmp_path):
    """#19 asks for at most `extend` extensions a side. Counting per arm is the same rule: a
    grid only grows at the edge holding the best rate, and the best of the grown grid is
    either the new rate (the same edge again) or the old one (now interior), so an arm never
    turns to the other side."""
    arm = TrainConfig(env="gymnax:CartPole-v1", episodes=3, hidden=(8,))
    tune = tuning.Tune(lrs=(1e-4, 3e-4), seeds=(100,), extend=3)
    for lr in (1e-4, 3e-4, 1e-3, 3e-3, 1e-2, 3e-2):
        _fake_run(tmp_path, tuning.with_lr(arm, lr), 100, 1e4 * lr)  # higher is better
    t = tuning.tune_arm(tmp_path, arm, tune)
    assert t.rates == (1e-4, 3e-4, 1e-3, 3e-3, 1e-2) and t.chosen == 1e-2  # 3 steps, then edge
    low = tmp_path / "low"
    for lr in (1e-5, 3e-5, 1e-4, 3e-4):
        _fake_run(low, tuning.with_lr(arm, lr), 100, -abs(lr - 3e-5))  # best 3e-5
    t = tuning.tune_arm(low, arm, tune)
    assert t.rates == (1e-5, 3e-5, 1e-4, 3e-4) and t.chosen == 3e-5  # down twice: interior


def test_a_diverged_rate_is_not_chosen(tmp_path):
    arm = TrainConfig(env="gymnax:CartPole-v1", episodes=3, hidden=(8,))
    tune = tuning.Tune(lrs=(1e-4, 3e-4), seeds=(100,), extend=0)
    _fake_run(tmp_path, tuning.with_lr(arm, 1e-4), 100, 5)
    cfg = tuning.with_lr(arm, 3e-4)
    m = pd.DataFrame({"return": [50.0]})
    rec = {"config": cfg.to_dict(), "seed": 100, "status": "diverged"}
    store.write_run(tmp_path, cfg, 100, m, rec)
    assert tuning.tune_arm(tmp_path, arm, tune).chosen == 1e-4


def test_ladder():
    assert [tuning.ladder_step(x, True) for x in (1e-5, 3e-5, 1e-4)] == [3e-5, 1e-4, 3e-4]
    assert [tuning.ladder_step(x, False) for x in (1e-5, 3e-5, 1e-4)] == [3e-6, 1e-5, 3e-5]


@pytest.mark.parametrize(
    "table, message",
    [
        ("lrs = []", "lrs must be a non-empty list"),
        ("lrs = [1e-3, -1.0]", "rates must be positive"),
        ("lrs = [1e-3]\nseeds = [1, 1]", "seeds must be a list of distinct"),
        ("lrs = [1e-3]\nscore = 'luck'", "unknown score 'luck'"),
        ("lrs = [1e-3]\ncolour = 1", "unknown field 'colour'"),
    ],
)
def test_bad_tune_tables(tmp_path, table, message):
    path = tmp_path / "bad.toml"
    path.write_text(TUNED.replace("lrs = [1e-3, 1e-2]\nseeds = [100, 101]\nextend = 0", table))
    with pytest.raises(ConfigError, match=message):
        spec.load(str(path))


def test_evaluation_seeds_that_are_tuning_seeds_are_refused(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TUNED)
    out = tmp_path / "store"
    assert main(["reproduce", str(path), "--seeds", "99-100", "--out", str(out)]) == 2
    assert "also tuning seeds" in capsys.readouterr().err
    assert not (out / "runs").exists()


def test_packaged_tuned_spec_gives_every_arm_the_same_grid():
    exp = spec.load("fig2-tuned")
    assert exp.tunes == "fig2" and not exp.resolved
    assert set(exp.tune.seeds).isdisjoint(range(spec.DEFAULT_SEEDS))
    for p in exp.panels:
        budgets = {r.config.episodes for r in p.runs + p.reference}
        assert len(budgets) == 1 or p.id == "c"
    # at lr 1e-4 the tuned arms are the reproduction's configs: its stored runs are reused
    fig2 = spec.load("fig2")
    paper = {store.config_key(c) for c in fig2.configs()}
    arms = [r.config for r in exp.panels[0].runs if r.label in ("forward", "backward")]
    assert {store.config_key(tuning.with_lr(a, 1e-4)) for a in arms} <= paper


# ---- claims at tuned rates, under both readings of "solved" --------------------------------


def _panel_run(curves, threshold=475.0, window=100, episodes=None):
    from bcrl.analysis.data import PanelRun

    ms = [pd.DataFrame({"return": np.asarray(c, float)}) for c in curves]
    n = episodes or max(len(c) for c in curves)
    return PanelRun("x", TrainConfig(env="gymnax:CartPole-v1", episodes=n), ms, threshold, window)


def test_the_two_solve_definitions_disagree_where_they_should():
    from bcrl.analysis import claims

    # one episode scores 500 at episode 50; the 100-episode average reaches 475 at 250
    curve = np.r_[np.full(49, 100.0), 500.0, np.full(150, 300.0), np.full(300, 500.0)]
    window, thr = claims.paper_solved("gymnax:CartPole-v1", 475.0)
    assert (window, thr) == (1, 500.0)
    assert _panel_run([curve], thr, window).solve[0] == 50
    ma = _panel_run([curve]).solve[0]
    assert (
        ma > 200
        and ma == 1 + np.argmax(np.convolve(curve, np.ones(100), "valid") / 100 >= 475) + 99
    )
    # LunarLander's words are an average: the same rule as the default
    assert claims.paper_solved("LunarLander-v3", 200.0) == (100, 200.0)


def test_better_falls_back_to_the_final_average_when_neither_solves():
    from bcrl import stats
    from bcrl.analysis import claims

    low = [np.full(300, 20.0 + s) for s in range(10)]
    high = [np.full(300, 200.0 + s) for s in range(10)]
    data = lambda fig, panel, label: _panel_run(high if label == "with" else low)  # noqa: E731
    check = claims.Check("better", "fig4", "c", "with", "without")
    verdict, text = claims.evaluate_check(check, data)
    assert verdict == stats.SUPPORTED and text.startswith("neither solves; final 100-episode")
    assert "mean return with - without = 180" in text
    # the other way round it is contradicted, not inconclusive
    check = claims.Check("better", "fig4", "c", "without", "with")
    assert claims.evaluate_check(check, data)[0] == stats.CONTRADICTED


def test_tuned_claims_read_the_tuned_figure():
    from bcrl.analysis import claims

    seen = []
    data = lambda fig, panel, label: seen.append(fig) or _panel_run([np.full(200, 1.0)])  # noqa: E731
    view = claims.Retargeted(data, {"fig2": "fig2-tuned"})
    claims.evaluate(claims.CLAIMS[0], view)
    assert set(seen) == {"fig2-tuned"}
    verdict, text = claims.evaluate(claims.CLAIMS[3], view)  # C4: fig3, not tuned
    assert verdict == "inconclusive" and "no tuned version" in text[0]


# ---- one IQM (#10's bug): plot and report agree ------------------------------------------------


def test_plot_and_report_compute_the_same_iqm():
    from bcrl import stats
    from bcrl.tools.plots import iqm_by_column

    x = np.array([1, 1, 2, 3, 5, 8, 13, 21, 34, 55], float)[:, None]
    assert iqm_by_column(x)[0] == pytest.approx(stats.iqm(x[:, 0])) == pytest.approx(8.6667, 1e-4)
    assert stats.iqm_band(x)[0][0] == pytest.approx(iqm_by_column(x)[0])


@pytest.mark.parametrize("n_seeds, episodes", [(1, 300), (2, 300), (3, 300), (2, 50)])
def test_plots_always_draw_a_line(tmp_path, n_seeds, episodes):
    from bcrl.tools.plots import plot_learning_curves

    rng = np.random.default_rng(0)
    m = pd.DataFrame(
        {
            "seed": np.repeat(np.arange(n_seeds), episodes),
            "episode": np.tile(np.arange(episodes), n_seeds),
            "return": rng.normal(100, 10, n_seeds * episodes),
        }
    )
    drawn = plot_learning_curves({"run": m}, tmp_path / "p.png")
    x, y = drawn["run"]
    assert np.isfinite(y).sum() >= episodes // 2  # a line, not an empty chart
    assert (tmp_path / "p.png").stat().st_size > 0


def test_shorter_tuning_budget_tunes_short_and_evaluates_at_the_panel_budget(tmp_path):
    path = tmp_path / "short.toml"
    path.write_text(TUNED.replace("extend = 0", "extend = 0\nepisodes = 3"))
    exp = spec.load(str(path))
    root = tmp_path / "store"
    assert main(["reproduce", str(path), "--seeds", "1", "--out", str(root), "--no-progress"]) == 0
    for arm, t in tuning.tune_experiment(root, exp).items():
        assert arm.episodes == 5
        for lr in t.rates:  # tuning runs are 3 episodes long, on the tuning seeds only
            short = exp.tune.run_config(arm, lr)
            assert short.episodes == 3 and _finished(root, short) == [100, 101]
            assert len(store.read_metrics(root, short, 100)) == 3
        assert t.config().episodes == 5 and _finished(root, t.config()) == [0]
    # the report states the budget and checks it (no group of 3 rates here: unchecked)
    text = (root / "report.md").read_text()
    assert "for 3 episodes each" in text
    assert "the 3-episode tuning budget is unchecked" in text


def _stored_curve(root, cfg, seed, returns):
    m = pd.DataFrame({"episode": np.arange(len(returns)), "return": returns})
    store.write_run(root, cfg, seed, m, {"status": "done", "seed": seed, "config": cfg.to_dict()})


def test_ranking_check_against_hand_ranking(tmp_path):
    from bcrl.analysis.tuning_report import ranking_check

    base = TrainConfig(env="gymnax:CartPole-v1", algo="reinforce", episodes=4, seeds=[0])
    # lr 1e-3 leads early and falls behind later: the short ranking disagrees with the full
    curves = {1e-4: [0, 0, 9, 9], 1e-3: [5, 5, 0, 0], 1e-2: [1, 1, 1, 1]}
    for lr, r in curves.items():
        for s in range(3):
            _stored_curve(tmp_path, base.replace(lr=lr), s, np.array(r, float) + s)
    (c,) = ranking_check(tmp_path, "gymnax:CartPole-v1", 2, "mean_return")
    assert list(c["lrs"]) == [1e-4, 1e-3, 1e-2]
    np.testing.assert_allclose(c["short"], [1, 6, 2])  # IQM of 0+s, 5+s, 1+s over s=0,1,2
    np.testing.assert_allclose(c["full"], [5.5, 3.5, 2])
    assert not c["same_best"] and c["tau"] == pytest.approx(-1 / 3)
    assert ranking_check(tmp_path, "gymnax:CartPole-v1", 4, "mean_return") == []  # not longer


def test_tuning_budget_refused_when_not_a_positive_integer(tmp_path):
    for bad in ("0", "1.5", "true"):
        path = tmp_path / "bad.toml"
        path.write_text(TUNED.replace("extend = 0", f"extend = 0\nepisodes = {bad}"))
        with pytest.raises(ConfigError, match="episodes must be a positive integer"):
            spec.load(str(path))


def test_a_panel_tuned_but_not_evaluated_does_not_hide_the_evaluated_ones(tmp_path):
    """The report showed a tuned spec as 'Not run yet' as a whole while one of its panels was
    tuned but its evaluation runs were not trained yet."""
    two = TUNED + (
        '[[panels]]\nid = "b"\nepisodes = 5\n'
        'runs = [{ label = "forward", order = "forward", algo = "reinforce" },'
        ' { label = "backward", order = "backward", algo = "reinforce" }]\n'
    )
    path = tmp_path / "two.toml"
    path.write_text(two)
    out = tmp_path / "store"
    assert (
        main(["reproduce", str(path), "--num-seeds", "1", "--out", str(out), "--no-progress"]) == 0
    )
    exp = spec.load(str(path))
    for arm, t in tuning.tune_experiment(out, exp).items():
        if arm.algo == "reinforce":  # as if stopped after panel b's tuning
            for f in store.seed_dir(out, t.config(), 0).iterdir():
                f.unlink()
    assert main(["report", str(out)]) == 0
    text = (out / "report.md").read_text()
    assert "**tiny-tuned**: panel a is tuned and evaluated" in text
    assert "Not run yet" not in text and "| backward | 1 |" in text


def test_an_iqm_mixing_solved_and_unsolved_seeds_is_not_printed_as_a_count():
    """The claims table printed 'IQM episodes-to-solve 666667395' when some seeds solved."""
    from bcrl.analysis.claims import _episodes
    from bcrl.stats import NEVER, iqm

    mixed = iqm(np.array([900, 1500, 2000, 2500] + [NEVER] * 6))
    assert _episodes(mixed, 3000) == "> 3000"
    assert _episodes(iqm(np.array([NEVER] * 10)), 3000) == "never"
    assert _episodes(1234.4, 3000) == "1234"


def test_a_spec_tuned_but_not_evaluated_shows_its_tuning_tables(tiny, tmp_path):
    """Before, such a spec's section was one progress line ('33 of 33 tuning runs finished')
    and its chosen rates were nowhere in the report."""
    from bcrl.analysis.report import write_report

    root = tmp_path / "store"
    runner.reproduce([tiny], root, [0, 1], log=lambda s: None)
    for panel in tuning.resolve(tiny, tuning.tune_experiment(root, tiny)).panels:
        for r in panel.runs + panel.reference:  # as if killed before any evaluation run
            for s in (0, 1):
                for f in store.seed_dir(root, r.config, s).iterdir():
                    f.unlink()
    text = write_report(root, [tiny], [0, 1]).read_text()
    assert "the evaluation at the chosen rates is not run yet" in text
    assert "### Tuning (tiny-tuned)" in text and "| chosen |" in text
    assert (root / "tiny-tuned-tuning.png").stat().st_size > 5_000


def test_a_half_evaluated_panel_says_how_many_evaluation_runs_are_stored(tiny, tmp_path):
    """With one arm of a panel evaluated and the other not, the report said the evaluation
    was 'not run yet' (fig5-tuned after its forward arm's 10 runs)."""
    from bcrl.analysis.report import write_report

    root = tmp_path / "store"
    runner.reproduce([tiny], root, [0, 1], log=lambda s: None)
    panels = tuning.resolve(tiny, tuning.tune_experiment(root, tiny)).panels
    kept = removed = 0
    for panel in panels:
        for i, r in enumerate(panel.runs + panel.reference):
            if i == 0:
                kept += 2
                continue
            for s in (0, 1):
                for f in store.seed_dir(root, r.config, s).iterdir():
                    f.unlink()
                removed += 1
    text = write_report(root, [tiny], [0, 1]).read_text()
    assert "not run yet" not in text
    assert f"{kept} of {kept + removed} evaluation runs stored" in text


def test_figure_4s_claims_are_not_waiting_for_a_tuned_run():
    """C7-C9 are about the rates Figure 4 sweeps; no tuned spec re-runs it, so their tuned
    column said 'not tuned yet' for ever."""
    import types

    from bcrl.analysis import claims
    from bcrl.analysis.sections import claims_lines

    data = types.SimpleNamespace(experiments={})
    data.with_rule = lambda rule: data
    rows = [r for r in claims_lines(data, [], [], list(range(10))) if r.startswith("| C")]
    cell = {r.split(" | ")[0][2:]: r.split(" | ")[5] for r in rows}
    fig4 = {c.id for c in claims.CLAIMS if c.checks[0].figure == "fig4"}
    assert fig4 == {"C7", "C8", "C9"}
    assert all(cell[c] == "none: the claim names its rates" for c in fig4)
    assert all(cell[c.id] == "not tuned yet" for c in claims.CLAIMS if c.id not in fig4)


def test_tuning_scores_of_returns_below_one_keep_their_digits():
    """navix's and DeepSea's returns lie in [0, 1]: the tuning table printed them as
    '0 [0, 1]' and '1 [1, 1]', hiding which rate won."""
    import types

    from bcrl.analysis.tuning_report import tuning_lines

    def arm(scores):
        return types.SimpleNamespace(
            scores={r: np.array(v) for r, v in scores.items()},
            rates=sorted(scores),
            chosen=max(scores, key=lambda r: np.mean(scores[r])),
            diverged=dict.fromkeys(scores, False),
            full={},
        )

    runs = [types.SimpleNamespace(label="backward", config="b")]
    panel = types.SimpleNamespace(id="a", title="(a)", runs=runs, reference=[])
    t = types.SimpleNamespace(lrs=[1e-4, 3e-4], seeds=[100, 101, 102], score="", extend=0)
    t.episodes = t.kernel = None
    exp = types.SimpleNamespace(name="x", tune=t, panels=[panel], tune_of=lambda p: t)
    tunings = {"b": arm({1e-4: [0.81, 0.83, 0.85], 3e-4: [0.12, 0.1, 0.14]})}
    row = next(r for r in tuning_lines(exp, tunings, None) if r.startswith("| backward"))
    assert "**0.830 [" in row and "0.120 [" in row
    tunings = {"b": arm({1e-4: [120.0, 130.0, 140.0], 3e-4: [-50.0, -40.0, -30.0]})}
    row = next(r for r in tuning_lines(exp, tunings, None) if r.startswith("| backward"))
    assert "**130 [" in row and "| -40 [" in row


def test_ranking_check_keeps_a_group_whose_rates_ran_on_other_seeds_too(tmp_path):
    """Runs of the same config at more rates on other seeds (full-budget tuning runs beside the
    evaluation runs) must not hide the group: each seed set with 3+ rates is checked."""
    from bcrl.analysis.tuning_report import ranking_check

    base = TrainConfig(env="gymnax:CartPole-v1", algo="reinforce", episodes=4, seeds=[0])
    for lr, r in {1e-4: [0, 0, 9, 9], 1e-3: [5, 5, 0, 0], 1e-2: [1, 1, 1, 1]}.items():
        for s in range(3):  # the evaluation seeds
            _stored_curve(tmp_path, base.replace(lr=lr), s, np.array(r, float) + s)
    for lr, r in {1e-5: [0, 1, 2, 3], 1e-4: [1, 1, 1, 1], 1e-3: [3, 3, 3, 3]}.items():
        for s in (100, 101, 102):  # the tuning seeds, partly other rates
            _stored_curve(tmp_path, base.replace(lr=lr), s, np.array(r, float))
    checks = ranking_check(tmp_path, "gymnax:CartPole-v1", 2, "mean_return")
    by_seeds = {c["seed_set"]: c for c in checks}
    assert sorted(by_seeds) == [(0, 1, 2), (100, 101, 102)]
    assert list(by_seeds[(0, 1, 2)]["lrs"]) == [1e-4, 1e-3, 1e-2]
    assert list(by_seeds[(100, 101, 102)]["lrs"]) == [1e-5, 1e-4, 1e-3]
    assert by_seeds[(100, 101, 102)]["same_best"]


def test_a_tuning_kernel_trains_the_tuning_runs_only():
    from bcrl.experiments.tuning import ArmTuning, Tune

    t = Tune.parse("spec", {"lrs": [1e-4, 3e-4], "kernel": "fused"})
    arm = TrainConfig(env="gymnax:CartPole-v1", lr=1e-4, kernel="jax")
    assert t.run_config(arm, 3e-4) == arm.replace(lr=3e-4, kernel="fused")
    chosen = ArmTuning(arm, (1e-4, 3e-4), {}, {}, (), 3e-4).config()
    assert chosen.kernel == "jax" and chosen.lr == 3e-4  # the evaluation: the arm's kernel
    assert Tune.parse("spec", {"lrs": [1e-4]}).run_config(arm, 1e-4) == arm
    with pytest.raises(ConfigError, match="unknown kernel 'cuda'; allowed: auto, jax, fused"):
        Tune.parse("spec", {"lrs": [1e-4], "kernel": "cuda"})


TWO_PANELS = """
name = "two-panels"
env = "gymnax:CartPole-v1"
[tune]
lrs = [1e-3, 1e-2]
seeds = [100, 101]
extend = 0
kernel = "fused"
[defaults]
hidden = [8]
kernel = "jax"
[[panels]]
id = "a"
episodes = 4
tune = { kernel = "jax" }
runs = [{ label = "forward", order = "forward" }]
[[panels]]
id = "b"
episodes = 4
runs = [{ label = "forward", order = "forward", baseline = "frozen", algo = "reinforce-baseline" }]
"""


def test_a_panels_tune_table_sets_its_tuning_kernel_only(tmp_path):
    import tomllib

    exp = spec.parse(tomllib.loads(TWO_PANELS), "two.toml")
    a, b = exp.panels
    assert exp.tune_of(a).kernel == "jax" and exp.tune_of(b).kernel == "fused"
    assert exp.tune_of(a).lrs == exp.tune_of(b).lrs  # one grid for the whole spec
    root = tmp_path / "store"
    runner.reproduce([exp], root, [0], log=lambda s: None)
    tunings = tuning.tune_experiment(root, exp)
    kernels = {arm.baseline: {c.kernel for c in _tuning_configs(t)} for arm, t in tunings.items()}
    assert kernels == {"live": {"jax"}, "frozen": {"fused"}}
    for t in tunings.values():
        for cfg in _tuning_configs(t):
            # panel a tunes on its arm's own kernel, so its evaluated rates hold seed 0 too
            want = [100, 101] if cfg.kernel == "fused" else [0, 100, 101]
            assert _finished(root, cfg) in (want, [100, 101])
        assert 0 in _finished(root, t.config())  # the evaluation: the arm's own kernel
        assert t.config().kernel == "jax"
    assert set(tuning.stored_configs(root, exp)) >= {
        c for t in tunings.values() for c in _tuning_configs(t)
    }
    from bcrl.analysis import tuning_report

    text = "\n".join(tuning_report.tuning_lines(exp, tunings, None))
    assert (
        "This panel's own tune table: its tuning runs trained with the panel's budget, on "
        "the jax kernel" in text
    )


def _tuning_configs(t):
    return [t.tune.run_config(t.arm, lr) for lr in t.rates]


@pytest.mark.parametrize(
    "change, message",
    [
        ('tune = { kernel = "jax" }', None),
        ("tune = { lrs = [1e-4] }", "unknown field 'lrs'"),
        ('tune = { kernel = "cuda" }', "unknown kernel 'cuda'"),
        ('tune = "jax"', "tune must be a table"),
    ],
)
def test_a_panels_tune_table_is_checked(change, message):
    import tomllib

    text = TWO_PANELS.replace('tune = { kernel = "jax" }', change)
    if message is None:
        spec.parse(tomllib.loads(text), "two.toml")
        return
    with pytest.raises(ConfigError, match=message):
        spec.parse(tomllib.loads(text), "two.toml")


def test_a_panels_tune_table_needs_the_specs_and_agrees_across_shared_arms():
    import tomllib

    no_spec_tune = TWO_PANELS.split("[tune]")[0] + "[defaults]" + TWO_PANELS.split("[defaults]")[1]
    with pytest.raises(ConfigError, match="needs the spec's \\[tune\\] table"):
        spec.parse(tomllib.loads(no_spec_tune), "two.toml")
    # panel b's arm is panel a's, tuned on another kernel
    shared = TWO_PANELS.replace(', baseline = "frozen", algo = "reinforce-baseline"', "")
    with pytest.raises(ConfigError, match="panels a and b share the arm 'forward'"):
        spec.parse(tomllib.loads(shared), "two.toml")


def test_a_near_tie_at_the_full_budget_counts_where_the_tuning_budget_was_shorter(tmp_path):
    """A short tuning budget that sets two rates clearly apart does not settle a near-tie the
    stored full-budget runs on the same tuning seeds (the ranking check's) show: there the
    verdict at the chosen rate can still hang on the rate."""
    arm = TrainConfig(env="gymnax:CartPole-v1", episodes=4, hidden=(8,))
    tune = tuning.Tune(lrs=(1e-4, 3e-4, 1e-3), seeds=(100, 101, 102, 103, 104), episodes=2)
    spread = {100: 0.0, 101: 3.0, 102: -2.0, 103: 5.0, 104: -4.0}
    for lr, short, full in ((1e-4, 10, 20), (3e-4, 50, 21), (1e-3, 30, 0)):
        for s, d in spread.items():
            _fake_run(tmp_path, tune.run_config(arm, lr), s, short + d / 10)
            _fake_run(tmp_path, tuning.with_lr(arm, lr), s, full + d)
    t = tuning.tune_arm(tmp_path, arm, tune)
    assert t.chosen == 3e-4  # by the short budget, 20 clear of the runner-up
    assert tuning.near_tie(t) == (1e-4, "full budget")
    assert tuning.runner_up_tie(t) == 1e-4
    # without the full-budget runs the short budget's verdict stands: no near-tie
    bare = tmp_path / "bare"
    for lr, short in ((1e-4, 10), (3e-4, 50), (1e-3, 30)):
        for s, d in spread.items():
            _fake_run(bare, tune.run_config(arm, lr), s, short + d / 10)
    assert tuning.runner_up_tie(tuning.tune_arm(bare, arm, tune)) is None
