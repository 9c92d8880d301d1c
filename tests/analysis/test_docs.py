"""The worked example of docs/api.md runs as written."""

import re
from pathlib import Path

import pytest

DOC = Path(__file__).resolve().parents[2] / "docs" / "api.md"


def test_the_custom_env_example_runs(capsys):
    code = re.search(r"```python\n(.*?)```", DOC.read_text(), re.S).group(1)
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)
    out = capsys.readouterr().out
    assert "forward mean episode length" in out and "backward mean episode length" in out
    for result in scope["results"].values():
        assert len(result.metrics) == 120 and set(result.metrics.seed) == {0, 1}
        by_seed = result.metrics.groupby("seed")["length"]
        # what the example shows: each seed's walk is shorter at the end than at the start
        assert (by_seed.apply(lambda x: x.tail(10).mean() < x.head(10).mean())).all()


def test_the_gymnax_instance_example_runs(capsys):
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)[1]
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)
    ev = scope["result"].evaluations
    assert len(ev) == 2 * 2 * 2 and "deterministic" in capsys.readouterr().out


def test_the_loggers_and_callbacks_example_stops_early_and_logs(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)[2]
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)
    out = capsys.readouterr().out
    sizes = scope["result"].metrics.groupby("seed").size()
    assert "episodes trained per seed" in out and (sizes < 1000).all()  # StopAtReward stopped
    assert set(scope["best"].best) == {0, 1}
    assert (tmp_path / "runs" / "api-log.csv").stat().st_size > 0


def test_the_vector_env_example_trains_its_four_envs(capsys):
    code = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)[3]
    scope: dict = {}
    exec(compile(code, str(DOC), "exec"), scope)
    m = scope["result"].metrics
    assert len(m) == 200 and scope["result"].config.num_envs == 4
    first, last = (float(x) for x in capsys.readouterr().out.split(":")[1].split())
    assert last > first  # it learns, as num_envs=4 does


ROOT = Path(__file__).resolve().parents[2]
STORES = sorted(p.parent.relative_to(ROOT) for p in ROOT.glob("docs/*/reproduce.json"))


@pytest.mark.slow
@pytest.mark.parametrize("store", STORES, ids=str)
def test_every_committed_report_is_what_bcrl_report_writes_today(store, tmp_path, monkeypatch):
    """A committed report never goes stale: regenerated from its store (a copy, under the same
    relative path, so the text names the same folder) it equals the committed file."""
    import shutil

    from bcrl.cli import main

    copy = tmp_path / store
    shutil.copytree(ROOT / store, copy, ignore=shutil.ignore_patterns("*.png", "checkpoints"))
    monkeypatch.chdir(tmp_path)
    assert main(["report", str(store)]) == 0
    assert (copy / "report.md").read_text() == (ROOT / store / "report.md").read_text()


def test_the_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    readme = (ROOT / "README.md").read_text()
    code = re.search(r"## In Python\n\n```python\n(.*?)```", readme, re.S).group(1)
    assert "episodes=300" in code
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace("episodes=300", "episodes=5"), "README.md", "exec"), {})
    assert "return" in capsys.readouterr().out
    import bcrl

    assert bcrl.load(tmp_path / "runs" / "agent").act([0.0, 0.0, 0.0, 0.0]) in (0, 1)


def _relative_links(page: Path) -> list[str]:
    """The targets of the page's relative Markdown links, without anchors."""
    targets = re.findall(r"\]\(([^)\s]+)\)", page.read_text())
    return [t.split("#")[0] for t in targets if "://" not in t and not t.startswith("#")]


@pytest.mark.parametrize(
    "page", ["README.md", "docs/reproduction/README.md", "docs/beyond/README.md"]
)
def test_every_relative_link_of_a_page_outside_the_site_resolves(page):
    # mkdocs --strict checks the site's pages; these are read on GitHub, outside it
    path = ROOT / page
    bad = [t for t in _relative_links(path) if t and not (path.parent / t).exists()]
    assert not bad, f"{page} links to missing files: {bad}"


def test_a_figure_title_is_wrapped_to_the_figure_not_cut_off():
    from bcrl.analysis.figures import _wrapped

    title = "CartPole-v1 reinforce-baseline, lr forward 3e-05, backward 0.0001, " * 3
    lines = _wrapped(title, 8, 11).splitlines()
    assert len(lines) > 1 and " ".join(lines) == title.strip()
    assert max(map(len, lines)) <= int(8 * 72 / (0.55 * 11)) - 4  # fits 8 inches at 11 pt
