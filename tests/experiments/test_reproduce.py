"""Experiment specs, the resumable runner, the report and the verdict rule."""

import json

import numpy as np
import pytest

from bcrl import stats
from bcrl.analysis import compare
from bcrl.cli import main
from bcrl.config import ExecOptions
from bcrl.errors import ConfigError
from bcrl.experiments import runner, spec
from bcrl.io import files, store
from conftest import SMALL


@pytest.fixture(autouse=True)
def few_bootstrap_reps(monkeypatch):
    monkeypatch.setattr(stats, "BOOTSTRAP_REPS", 100)


@pytest.mark.parametrize("name", spec.FIGURES)
def test_packaged_specs_load_and_validate(name):
    exp = spec.load(name)
    assert exp.panels and all(p.runs for p in exp.panels)
    for cfg in exp.configs():
        cfg.validate()
    assert spec.load(name, quick=True).configs()[0].episodes == spec.QUICK["episodes"]


def test_fig4_sweeps_the_papers_learning_rates():
    exp = spec.load("fig4")
    lrs = {r.config.lr for p in exp.panels for r in p.runs}
    assert {1e-2, 1e-3, 1e-4, 1e-5} <= lrs


def test_every_panel_with_forward_and_backward_has_the_one_step_reference():
    for name in spec.FIGURES:
        for p in spec.load(name).panels:
            labels = {r.label for r in p.runs}
            if {"forward", "backward"} <= labels:
                assert p.reference and all(r.config.granularity == "episode" for r in p.reference)


@pytest.mark.parametrize(
    "text, message",
    [
        (SMALL.replace('id = "a"', 'id = "a"\ncolour = "red"'), "unknown field 'colour'"),
        (SMALL.replace("hidden = [8]", "hidden = [8, 0]"), "hidden sizes must be positive"),
        (SMALL.replace("hidden = [8]", "lr = -1.0"), "lr must be a positive number"),
        (SMALL.replace('order = "forward"', 'order = "sideways"'), "unknown order"),
        (SMALL.replace("runs = [{ label", "runs = []\nx = [{ label"), "unknown field 'x'"),
        (SMALL.replace("episodes = 6", "episodes = 6\nruns2 = 1"), "unknown field 'runs2'"),
        ("name = ", "not valid TOML"),
    ],
)
def test_bad_specs_are_config_errors(tmp_path, text, message):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ConfigError, match=message):
        spec.load(str(path))


def test_unknown_experiment_name():
    with pytest.raises(ConfigError, match="unknown experiment 'fig9'"):
        spec.load("fig9")


def test_a_rerun_after_a_partial_run_does_only_the_missing_runs(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    exp = [spec.load(str(path))]
    root = tmp_path / "store"
    runner.reproduce(exp, root, [0, 1], log=lambda s: None)
    assert runner.plan(exp, root, [0, 1]) == []
    cfgs = exp[0].configs()
    kept = store.seed_dir(root, cfgs[0], 0) / "metrics.parquet"
    before = kept.stat().st_mtime_ns
    # a crash mid-way: one seed's files missing, another's run.json never written
    (store.seed_dir(root, cfgs[1], 1) / "run.json").unlink()
    assert runner.plan(exp, root, [0, 1]) == [(cfgs[1], [1])]
    summary = runner.reproduce(exp, root, [0, 1], log=lambda s: None)
    assert summary["runs"] == 1
    assert kept.stat().st_mtime_ns == before  # finished runs untouched
    # asking for more seeds runs only the new ones
    assert runner.plan(exp, root, [0, 1, 2]) == [(c, [2]) for c in cfgs]


def test_figure_timings_sum_each_seed_batch_once_from_the_run_records(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    exp = [spec.load(str(path))]
    root = tmp_path / "store"
    runner.reproduce(exp, root, [0, 1, 2], log=lambda s: None, options=ExecOptions(seed_batch=2))
    batches = {}
    for cfg in exp[0].configs():
        for seed in (0, 1, 2):
            rec = store.run_status(root, cfg, seed)
            batches[store.config_key(cfg), tuple(rec["batch_seeds"])] = rec["batch_wall_time_s"]
    assert len(batches) == 2 * len(exp[0].configs())  # seeds (0, 1) and (2,) per config
    total = runner.figure_timings(root, exp)[exp[0].name]
    assert total == pytest.approx(sum(batches.values())) and total > 0
    assert not (root / "timings.json").exists()  # the runs' records are the one source


def test_a_seed_in_the_store_equals_the_seed_trained_alone(tmp_path):
    import bcrl

    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    exp = [spec.load(str(path))]
    runner.reproduce(exp, tmp_path, [0, 1], log=lambda s: None)
    cfg = exp[0].configs()[1]
    alone = bcrl.train(cfg.replace(seeds=(1,))).metrics.drop(columns="wall_time_s")
    stored = store.read_metrics(tmp_path, cfg, 1).drop(columns="wall_time_s")
    assert alone.equals(stored)


@pytest.mark.slow
def test_reproduce_quick_then_report_end_to_end(tmp_path, monkeypatch):
    out = tmp_path / "repro"
    assert main(["reproduce", "all", "--quick", "--out", str(out), "--no-progress"]) == 0
    for name in spec.FIGURES:
        assert (out / f"{name}.png").stat().st_size > 10_000
        assert (out / f"{name}-profiles.png").stat().st_size > 10_000
    (out / "report.md").unlink()
    assert main(["report", str(out)]) == 0
    text = (out / "report.md").read_text()
    for name in ("Figure 2", "Figure 3", "Figure 4", "Figure 5"):
        assert name in text
    for cid in [f"C{i}" for i in range(1, 12)]:
        assert f"| {cid} |" in text
    assert "P(backward solves sooner than forward)" in text
    assert "reference: one step per episode" in text
    import os

    runs = sum(1 for _ in (out / "runs").glob("*/seed_*/run.json"))
    assert f"- {runs} finished runs" in text
    assert f", {os.cpu_count()} cores, " in text and f" GiB ({runs} runs)" in text
    assert json.loads((out / "reproduce.json").read_text())["quick"] is True
    # a full run may not be mixed into a quick store
    assert main(["reproduce", "fig2", "--out", str(out), "--no-progress"]) == 2


def test_report_of_a_folder_without_a_store_is_an_error(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "is not a run store" in capsys.readouterr().err


# ---- the verdict rule on synthetic scores ------------------------------------------------------

FAST = np.array([150, 160, 170, 180, 190, 200, 210, 220, 230, 240.0])
SLOW = FAST + 500


def test_better_supported_contradicted_inconclusive():
    assert stats.verdict_better(FAST, SLOW)[0] == stats.SUPPORTED
    assert stats.verdict_better(SLOW, FAST)[0] == stats.CONTRADICTED
    assert stats.verdict_better(FAST, FAST[::-1] + 1)[0] == stats.INCONCLUSIVE


def test_within_supported_contradicted_inconclusive():
    assert stats.verdict_solve_time(FAST, "within", 300, 1000)[0] == stats.SUPPORTED
    assert stats.verdict_solve_time(SLOW, "within", 300, 1000)[0] == stats.CONTRADICTED
    spread = np.array([100, 150, 200, 250, 300, 350, 400, 450, 500, 550.0])
    assert stats.verdict_solve_time(spread, "within", 300, 1000)[0] == stats.INCONCLUSIVE


def test_unsolved_seeds_cannot_contradict_a_claim_beyond_the_budget():
    never = np.full(10, stats.NEVER)
    assert stats.verdict_solve_time(never, "within", 3000, 1000)[0] == stats.INCONCLUSIVE
    assert stats.verdict_solve_time(never, "within", 500, 1000)[0] == stats.CONTRADICTED
    assert stats.verdict_solve_time(never, "beyond", 1500, 2000)[0] == stats.SUPPORTED
    assert stats.verdict_solve_time(FAST, "beyond", 1500, 2000)[0] == stats.CONTRADICTED


def test_no_difference():
    assert stats.verdict_no_difference(FAST, FAST[::-1])[0] == stats.SUPPORTED
    assert stats.verdict_no_difference(FAST, SLOW)[0] == stats.CONTRADICTED


class _Panel:
    """Stands in for a store's panel: per-seed first/final 100-episode averages."""

    def __init__(self, runs):
        self.runs = runs

    def panel_runs(self, figure, panel):
        return self.runs


def _run(first, final, diverged=None, episodes=3000):
    from types import SimpleNamespace

    first, final = np.asarray(first, float), np.asarray(final, float)
    d = np.zeros(len(first), bool) if diverged is None else np.asarray(diverged)
    return SimpleNamespace(
        first=first, final=final, diverged=d, config=SimpleNamespace(episodes=episodes)
    )


def test_diverges_rule_uses_the_iqm_and_diverged_seeds():
    from bcrl.analysis import claims

    check = claims.Check("diverges", "fig4", "a", "*")
    up = _run([-200] * 8, [-100] * 8)
    # IQM of the final averages falls below the start though the median does not: the two
    # two highest and two lowest are trimmed, the middle half falls
    falls = _run([-200] * 8, [500, 500, -600, -600, -500, -200, -200, -150])
    assert np.median(falls.final) >= np.median(falls.first)
    assert claims.evaluate_check(check, _Panel({"lr 1e-2": up}))[0] == stats.CONTRADICTED
    v, text = claims.evaluate_check(check, _Panel({"lr 1e-2": up, "lr 1e-3": falls}))
    assert (v, text.endswith("lr 1e-3")) == (stats.SUPPORTED, True)
    nan_seed = _run([-200] * 8, [-100] * 8, diverged=[True] + [False] * 7)
    assert claims.evaluate_check(check, _Panel({"lr 1e-2": nan_seed}))[0] == stats.SUPPORTED
    short = _run([-200] * 8, [-100] * 8, episodes=150)
    assert claims.evaluate_check(check, _Panel({"lr 1e-2": short}))[0] == stats.INCONCLUSIVE


def test_probability_of_improvement_matches_its_definition():
    p, lo, hi = stats.probability_of_improvement(SLOW, FAST)
    assert p == 1.0 and lo <= p <= hi
    p, _, _ = stats.probability_of_improvement(FAST, FAST)
    assert p == 0.5


@pytest.mark.slow
def test_two_workers_give_the_same_store_as_one(tmp_path):
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    exp = [spec.load(str(path))]
    runner.reproduce(exp, tmp_path / "one", [0, 1], log=lambda s: None)
    lines = []
    runner.reproduce(
        exp,
        tmp_path / "two",
        [0, 1],
        log=lines.append,
        options=ExecOptions(workers=2, seed_batch=1),
    )
    # one task per seed batch: 2 configs x 2 batches, so a config's seeds use both workers
    assert sum(line.startswith("[") for line in lines) == 4 and "[4/4]" in "".join(lines)
    for cfg in exp[0].configs():
        for seed in (0, 1):
            a = store.read_metrics(tmp_path / "one", cfg, seed).drop(columns="wall_time_s")
            b = store.read_metrics(tmp_path / "two", cfg, seed).drop(columns="wall_time_s")
            assert a.equals(b)
            assert store.run_status(tmp_path / "two", cfg, seed)["batch_seeds"] == [seed]


def test_backward_comparisons_follow_the_stated_rule_and_pair_by_config():
    import types

    import pandas as pd

    from bcrl.analysis.comparisons import comparison_lines, comparisons
    from bcrl.analysis.report import PanelRun
    from bcrl.config import TrainConfig

    def run(mean, order, hidden, seeds=10):
        rng = np.random.default_rng(int(mean))
        ramp = np.linspace(-10, 10, 50)  # every arm learns: the rule compares learners only
        ms = [pd.DataFrame({"return": rng.normal(mean, 1.0, 50) + ramp}) for _ in range(seeds)]
        return PanelRun("x", TrainConfig(episodes=50, order=order, hidden=hidden), ms, 100.0)

    a, b = (128, 128), (256, 256, 256)  # two networks: their runs never pair across
    runs = {
        "A backward": run(20, "backward", a),
        "A forward": run(10, "forward", a),
        "A random": run(20, "random", a),
        "B backward": run(5, "backward", b),
        "B forward": run(15, "forward", b),
    }
    data = types.SimpleNamespace(panel_runs=lambda fig, panel: runs)
    exp = types.SimpleNamespace(name="figX")
    panel = types.SimpleNamespace(id="a", title="(a)")
    found = comparisons(data, exp, panel, with_reference=False)
    lines = comparison_lines(found, compare.holm([c.diff for c in found]))
    rows = [line for line in lines if line.startswith("| figX")]
    verdicts = {r.split(" | ")[1]: r.split("**")[-2] for r in rows}
    assert verdicts == {
        "A backward vs forward": "backward better (clear)",
        "A backward vs random": "no clear difference",
        "B backward vs forward": "backward worse (clear)",
    }
    assert "Family: the 3 comparisons of this table." in lines
    assert all(r.startswith("| figX (a) |") for r in rows)


def test_bootstrap_intervals_are_reproducible_and_leave_the_global_rng_alone():
    x = np.random.default_rng(0).normal(size=10)
    np.random.seed(7)
    before = np.random.random()
    np.random.seed(7)
    assert stats.iqm_ci(x) == stats.iqm_ci(x)
    assert stats.probability_of_improvement(x, x + 0.3) == stats.probability_of_improvement(
        x, x + 0.3
    )
    assert np.random.random() == before


def test_a_report_of_a_non_paper_spec_is_titled_by_the_spec(tmp_path):
    """A store of the mechanism's (or a user's) spec was titled 'Beyond the paper: ... A2C,
    PPO and DQN' like the beyond specs' stores."""
    path = tmp_path / "small.toml"
    path.write_text(SMALL.replace('name = "small"', 'name = "small"\ntitle = "My ablation"'))
    out = tmp_path / "store"
    assert (
        main(["reproduce", str(path), "--num-seeds", "1", "--out", str(out), "--no-progress"]) == 0
    )
    assert (out / "report.md").read_text().startswith("# My ablation\n")


def test_reproduce_and_report_from_python(tmp_path):
    """bcrl.reproduce / bcrl.report do what the commands do (the CLI only parses and prints)."""
    import bcrl

    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    out = tmp_path / "store"
    summary = bcrl.reproduce(str(path), out, seeds=[0, 1], log=lambda s: None)
    assert summary["runs"] == 4 and summary["report"] == out / "report.md"
    first = (out / "report.md").read_text()
    (out / "report.md").unlink()
    assert bcrl.report(out) == out / "report.md" and (out / "report.md").read_text() == first
    with pytest.raises(ConfigError, match="`workers` must be at least 1"):
        bcrl.reproduce(str(path), tmp_path / "other", workers=0)
    assert not (tmp_path / "other").exists()  # refused before anything was written


def test_bcrl_report_rereads_a_store_filled_from_a_spec_file(tmp_path):
    """`bcrl report DIR` looked the store's experiment up by name among the packaged specs and
    failed ("unknown experiment 'small'") on every store filled from a user's spec file."""
    path = tmp_path / "small.toml"
    path.write_text(SMALL)
    out = tmp_path / "store"
    assert (
        main(["reproduce", str(path), "--num-seeds", "1", "--out", str(out), "--no-progress"]) == 0
    )
    path.unlink()  # the store keeps its own copy
    assert main(["report", str(out)]) == 0
    assert (out / "specs" / "small.toml").read_text() == SMALL


def test_a_report_shows_the_finished_panels_of_an_experiment_still_running(tmp_path):
    """A long experiment's report showed nothing of it ("Not run yet") until its last panel
    had finished; the finished panels are shown and the others named as not run."""
    import shutil

    panel_b = SMALL[SMALL.index("[[panels]]") :].replace('id = "a"', 'id = "b"\ntitle = "B two"')
    text = SMALL.replace('id = "a"', 'id = "a"\ntitle = "A one"') + panel_b.replace(
        'order = "backward" }', 'order = "backward", lr = 3e-4 }'
    )
    path = tmp_path / "two.toml"
    path.write_text(text)
    root = tmp_path / "store"
    args = ["reproduce", str(path), "--seeds", "0-1", "--out", str(root), "--no-progress"]
    assert main(args) == 0
    b_backward = spec.load(str(path)).panels[1].runs[1].config
    shutil.rmtree(store.seed_dir(root, b_backward, 0).parent)  # panel b: one arm not run yet
    assert main(["report", str(root)]) == 0
    report = (root / "report.md").read_text()
    assert "**A one**" in report and "**B two**" not in report
    assert f"Panel b not run yet: no finished runs of {store.config_key(b_backward)}" in report
    assert "| small A one |" in report and "| small B two |" not in report  # comparisons
    assert "**Incomplete store**: 1 config has fewer than 2 finished seeds" in report


def test_comparisons_pair_runs_by_config_not_by_label():
    """The old rule paired '<name> backward' with '<name> <other>' by label: it missed
    DQN-EBU against uniform DQN, and would pair runs of different networks that share a
    label prefix."""
    from bcrl import TrainConfig
    from bcrl.analysis.report import order_pair

    bwd = TrainConfig(order="backward", lr=1e-4)
    assert order_pair(bwd, bwd.replace(order="forward"))
    assert order_pair(bwd, bwd.replace(order="random", lr=3e-5))  # tuned rates differ
    assert not order_pair(bwd, bwd.replace(order="forward", hidden=(256, 256, 256)))
    assert not order_pair(bwd, bwd.replace(order="forward", episodes=1000))
    assert not order_pair(bwd, bwd)
    ebu = TrainConfig(algo="dqn-ebu", order="backward", granularity="chunk:32", lr=1e-3)
    assert order_pair(ebu, ebu.replace(algo="dqn", order="forward"))
    assert not order_pair(ebu, TrainConfig(algo="a2c", order="forward", lr=1e-3))


def test_a_spec_says_which_report_it_belongs_to(tmp_path):
    assert spec.load("fig2").section == "paper" and spec.load("beyond-sparse").section == "beyond"
    assert {spec.load(n).section for n in spec.MECHANISM} == {"mechanism"}
    path = tmp_path / "s.toml"
    path.write_text(SMALL.replace('name = "small"', 'name = "small"\nsection = "elsewhere"'))
    with pytest.raises(ConfigError, match="section = 'elsewhere'; allowed: paper, beyond"):
        spec.load(str(path))


def test_runs_that_differ_only_in_their_rate_are_not_an_order_comparison():
    from bcrl import TrainConfig
    from bcrl.analysis.report import order_pair

    bwd = TrainConfig(order="backward", lr=1e-4)
    assert not order_pair(bwd, bwd.replace(lr=1e-5))  # Figure 4's panels: one order, four rates


def test_the_vectorized_statistics_equal_their_definitions_resample_by_resample():
    """The bootstrap evaluates each statistic on a batch of resamples at once: every row of the
    batch must equal the statistic computed on that resample alone, by its definition."""
    from scipy.stats import trim_mean

    rng = np.random.default_rng(3)
    xs, ys = rng.integers(0, 5, (7, 10)).astype(float), rng.integers(0, 5, (7, 8)).astype(float)
    for x, y, poi, diff in zip(
        xs,
        ys,
        stats._probability_of_improvement(xs, ys),
        stats._iqm_difference(xs, ys),
        strict=True,
    ):
        by_hand = np.mean([1.0 if a > b else 0.5 if a == b else 0.0 for a in x for b in y])
        assert poi == pytest.approx(by_hand)
        assert diff == pytest.approx(trim_mean(x, 0.25) - trim_mean(y, 0.25))
    sorted_x = np.sort(xs[0])
    assert stats.iqm(xs[0]) == pytest.approx(sorted_x[2:8].mean())  # 2 of 10 cut each end


def test_a_bootstrap_interval_holds_its_point_and_narrows_with_more_seeds():
    rng = np.random.default_rng(0)
    few, many = rng.normal(size=10), rng.normal(size=1000)
    for x in (few, many):
        p, lo, hi = stats.iqm_ci(x)
        assert lo <= p <= hi
    assert np.diff(stats.iqm_ci(many)[1:])[0] < np.diff(stats.iqm_ci(few)[1:])[0] / 5
    p, lo, hi = stats.difference_ci(few + 10, few)
    assert p == pytest.approx(10) and lo < 10 < hi


def test_one_seed_gives_the_point_as_its_own_interval_not_an_error():
    assert stats.iqm_ci(np.array([3.0])) == (3.0, 3.0, 3.0)
    assert stats.difference_ci(np.array([3.0]), np.array([1.0, 2.0]))[0] == pytest.approx(1.5)
    assert stats.probability_of_improvement(np.array([3.0]), np.array([1.0])) == (1.0, 1.0, 1.0)


def test_a_performance_profile_is_the_fraction_of_runs_above_each_threshold():
    scores = np.array([1.0, 2.0, 3.0, 4.0])
    frac, lo, hi = stats.performance_profile(scores, np.array([0.0, 1.5, 3.5, 5.0]), reps=200)
    np.testing.assert_allclose(frac, [1.0, 0.75, 0.25, 0.0])
    assert np.all(lo <= frac) and np.all(frac <= hi) and hi[0] == lo[0] == 1.0


def test_an_env_without_a_threshold_reports_no_solve_times():
    """Pendulum has no solve threshold: the report printed 'episodes-to-solve 100 [100, 100]',
    'solved 0%' and 'P(backward solves sooner) = 0.50' as if every seed had failed."""
    import types

    import pandas as pd

    from bcrl.analysis.comparisons import comparison_lines, comparisons
    from bcrl.analysis.report import PanelRun
    from bcrl.analysis.sections import panel_table
    from bcrl.config import TrainConfig

    def run(mean, order):
        rng = np.random.default_rng(int(-mean))
        ms = [pd.DataFrame({"return": rng.normal(mean, 1.0, 50)}) for _ in range(10)]
        return PanelRun(order, TrainConfig(episodes=50, order=order), ms, None)

    runs = {"backward": run(-200, "backward"), "forward": run(-400, "forward")}
    data = types.SimpleNamespace(panel_runs=lambda fig, panel: runs, reference=lambda *a: None)
    exp = types.SimpleNamespace(name="figX")
    panel = types.SimpleNamespace(id="a", title="(a)", runs=[runs["backward"]])
    table = "\n".join(panel_table(data, exp, panel))
    assert "| backward | 10 | n/a | n/a |" in table
    assert "solves sooner" not in table
    found = comparisons(data, exp, panel, with_reference=False)
    (row,) = [r for r in comparison_lines(found, ["clear"]) if r.startswith("| figX")]
    assert row.split(" | ")[4] == "n/a" and "**backward better (clear)**" in row


def test_a_config_two_specs_share_on_other_seeds_credits_each_its_own_batches(tmp_path):
    """A grid spec that trains, on the evaluation seeds, a config another spec tuned on its
    tuning seeds gets those batches' time (it was credited 0 s: study-ppo-grid)."""
    tuned = tmp_path / "tuned.toml"
    tune = "[tune]\nlrs = [1e-4, 1e-3, 1e-2]\nseeds = [100, 101]\nextend = 0\n[defaults]"
    tuned.write_text(SMALL.replace('name = "small"', 'name = "tuned"').replace("[defaults]", tune))
    runs = ", ".join(
        f'{{ label = "{o} {lr}", order = "{o}", lr = {lr} }}'
        for o in ("forward", "backward")
        for lr in ("1e-4", "1e-3", "1e-2")
    )
    grid = tmp_path / "grid.toml"
    grid.write_text(SMALL.replace('name = "small"', 'name = "grid"').split("runs = ")[0]
                    + f"runs = [{runs}]\n")  # fmt: skip
    exps = [spec.load(str(tuned)), spec.load(str(grid))]
    root = tmp_path / "store"
    runner.reproduce(exps, root, [0, 1], log=lambda s: None, options=ExecOptions(seed_batch=2))
    batches = {}
    for path in root.glob("runs/*/seed_*/run.json"):
        rec = files.read_json(path)
        batches[path.parent.parent.name, tuple(rec["batch_seeds"])] = rec["batch_wall_time_s"]
    times = runner.figure_timings(root, exps, [0, 1])
    assert times["grid"] > 0  # a rate neither chosen nor a runner-up, on seeds 0-1: the grid's
    assert sum(times.values()) == pytest.approx(sum(batches.values()))
