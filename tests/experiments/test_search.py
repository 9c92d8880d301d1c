"""Search over any config fields with pruning (#23 item 2): every trial a stored run, a killed
search resumes without retraining a finished trial and asks what an uninterrupted one asks,
and the report names the best trial and the pruned ones."""

import math

import pytest

from bcrl.cli import main
from bcrl.errors import ConfigError

pytest.importorskip("optuna")

from bcrl.experiments import search as searches  # noqa: E402
from bcrl.experiments import search_spec  # noqa: E402

SPEC = """
name = "tiny"
[base]
env = "gymnax:CartPole-v1"
algo = "reinforce-baseline"
episodes = 30
hidden = [8]
[search]
sampler = "{sampler}"
trials = {trials}
seeds = [100, 101, 102]
pruner = "median"
seed = 3
[search.fields]
lr = {{ low = 1e-6, high = 3e-2, log = true }}
order = ["forward", "backward"]
"""


def _spec(tmp_path, sampler="random", trials=7, name="s.toml"):
    path = tmp_path / name
    path.write_text(SPEC.format(sampler=sampler, trials=trials))
    return path


def _trained(calls):
    from bcrl.io import store

    return [(store.config_key(c), s) for c, s in calls]


def _counting(root, calls, fail_at=None):
    from bcrl.experiments.runner import run_config

    def train_seed(cfg, seed):
        if fail_at is not None and len(calls) == fail_at:
            raise KeyboardInterrupt  # a kill mid-trial: the study's trial stays RUNNING
        calls.append((cfg, seed))
        run_config(root, cfg, [seed])

    return train_seed


def _asked(root, s):
    return [(r["number"], r["state"], r["params"]) for r in searches.trials(root, s)]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("search")
    s = search_spec.load(_spec(tmp))
    calls: list = []
    searches.run(tmp / "out", s, train_seed=_counting(tmp / "out", calls), log=lambda _: None)
    return tmp / "out", s, calls


def test_a_search_prunes_and_every_trial_is_stored_runs(uninterrupted):
    root, s, calls = uninterrupted
    rows = searches.trials(root, s)
    assert len(rows) == s.trials
    assert len(set(_trained(calls))) == len(calls)  # nothing trained twice
    pruned = [r for r in rows if r["state"] == "pruned"]
    assert pruned, "the median pruner stopped no trial of 7 (random rates over 3.5 decades)"
    for r in rows:  # a trial's stored seeds are the ones it ran; pruned ones stop early
        want = len(s.seeds) if r["state"] == "complete" else len(r["scores"])
        assert len(r["scores"]) == want and (r["state"] == "complete") == (want == 3)
    top = searches.best(rows)
    from bcrl import stats

    assert math.isclose(top["value"], stats.iqm(__import__("numpy").array(top["scores"])))
    assert all(top["value"] >= r["value"] for r in rows if r["state"] == "complete")


def test_a_killed_search_resumes_without_retraining_and_asks_the_same(uninterrupted, tmp_path):
    root0, s, calls0 = uninterrupted
    root = tmp_path / "out"
    first: list = []
    with pytest.raises(KeyboardInterrupt):  # killed in the middle of the fourth run
        searches.run(root, s, train_seed=_counting(root, first, fail_at=4), log=lambda _: None)
    said: list = []
    second: list = []
    searches.run(root, s, train_seed=_counting(root, second), log=said.append)
    assert any("interrupted" in line for line in said)
    done = set(_trained(first))
    assert not done & set(_trained(second)), "a finished run was trained again"
    # the resumed search trained exactly what the uninterrupted one did, and asked the same
    assert sorted(_trained(first + second)) == sorted(_trained(calls0))
    got = [(st, p) for _, st, p in _asked(root, s)]
    want = [(st, p) for _, st, p in _asked(root0, s)]
    assert got == want
    # and a rerun of a finished search trains nothing
    third: list = []
    searches.run(root, s, train_seed=_counting(root, third), log=lambda _: None)
    assert third == []


def test_the_cli_reports_the_best_trial_the_pruned_ones_and_its_evaluation(tmp_path, capsys):
    spec = _spec(tmp_path, trials=5)
    out = tmp_path / "out"
    assert main(["search", str(spec), "--out", str(out), "--seeds", "0-1"]) == 0
    text = (out / "report.md").read_text()
    rows = searches.trials(out, search_spec.load(spec))
    top = searches.best(rows)
    assert f"**Best trial: {top['number']}**" in text
    pruned = [r["number"] for r in rows if r["state"] == "pruned"]
    assert (f"Pruned: {', '.join(map(str, pruned))}" in text) if pruned else "No trial was" in text
    assert "On the evaluation seeds 0-1" in text
    # `bcrl report` writes the same report from the folder alone
    (out / "report.md").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "report.md").read_text() == text
    # another spec in the same folder is refused
    other = _spec(tmp_path, trials=6, name="other.toml")
    assert main(["search", str(other), "--out", str(out), "--seeds", "0-1"]) == 2
    assert "holds a different search" in capsys.readouterr().err


@pytest.mark.parametrize(
    "change, says",
    [
        (('sampler = "random"', 'sampler = "cmaes"'), "unknown sampler 'cmaes'"),
        (('sampler = "random"', 'sampler = "grid"'), "the grid sampler needs choices"),
        (("hidden = [8]", "hidden = [8]\nlr = 1e-3"), "lr is also in [base]"),
        (("order = [", "nope = ["), "nope"),
        (("low = 1e-6", "low = 0.0"), "a log range needs low > 0"),
        (("trials = 7", "trials = 0"), "trials must be an integer"),
        (('algo = "reinforce-baseline"', 'algo = "sarsa"'), "sarsa"),
    ],
)
def test_a_bad_search_spec_is_refused_before_any_folder(tmp_path, capsys, change, says):
    spec = _spec(tmp_path)
    spec.write_text(spec.read_text().replace(*change))
    assert main(["search", str(spec), "--out", str(tmp_path / "out")]) == 2
    assert says in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_evaluation_seeds_must_not_be_tuning_seeds(tmp_path, capsys):
    spec = _spec(tmp_path)
    assert main(["search", str(spec), "--out", str(tmp_path / "out"), "--seeds", "99-100"]) == 2
    assert "also the search's tuning seeds" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()
    with pytest.raises(ConfigError):
        search_spec.load(spec).check_disjoint([101])


def test_the_grid_sampler_visits_every_point_once(tmp_path):
    spec = _spec(tmp_path, sampler="grid")
    text = spec.read_text().replace(
        "lr = { low = 1e-6, high = 3e-2, log = true }", "lr = [1e-3, 3e-3]"
    )
    spec.write_text(
        text.replace("trials = 7\n", "").replace('pruner = "median"', 'pruner = "none"')
    )
    s = search_spec.load(spec)
    assert s.trials == 4  # the grid's size by default
    searches.run(tmp_path / "out", s, log=lambda _: None)
    points = sorted(
        (r["params"]["lr"], r["params"]["order"]) for r in searches.trials(tmp_path / "out", s)
    )
    assert points == sorted((lr, o) for lr in (1e-3, 3e-3) for o in ("forward", "backward"))
