"""A study's spec is committed before its runs (#43 item 6): every stored run of a study spec's
configs that the repository did not hold at the spec's first commit (a run reused from an
earlier spec) was trained at that commit or after it."""

import subprocess
from pathlib import Path

import pytest

from bcrl.experiments import spec, tuning
from bcrl.io import store

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "src" / "bcrl" / "experiments" / "specs").glob("study-*.toml"))


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def _first_commit(path: Path) -> str | None:
    done = _git("log", "--diff-filter=A", "--format=%H", "--", str(path.relative_to(ROOT)))
    lines = done.stdout.split()
    return lines[-1] if done.returncode == 0 and lines else None


@pytest.mark.skipif(_git("rev-parse", "HEAD").returncode != 0, reason="not a git checkout")
@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_no_new_run_of_a_study_predates_its_spec(path):
    first = _first_commit(path)
    if first is None:
        pytest.skip(f"{path.name} is not committed yet")
    exp = spec.load(str(path))  # a tuned spec's configs: its tuning runs and chosen rates
    roots = sorted(p for p in ROOT.glob("docs/*") if (p / "runs").is_dir())
    keys = {store.config_key(c) for r in roots for c in tuning.stored_configs(r, exp)}
    for run in sorted(ROOT.glob("docs/*/runs/*/seed_*/run.json")):
        if run.parent.parent.name not in keys:
            continue
        if _git("cat-file", "-e", f"{first}:{run.relative_to(ROOT)}").returncode == 0:
            continue  # held before the spec: reused from an earlier one
        commit = store.read_json(run)["versions"]["git_commit"].removesuffix("-dirty")
        descends = _git("merge-base", "--is-ancestor", first, commit).returncode == 0
        assert descends, f"{run} was trained at {commit}, before {path.name} ({first})"
