"""A study's spec is committed before its runs (#43 item 6): every stored run of a study spec's
configs that the repository did not hold at the spec's first commit (a run reused from an
earlier spec) was trained at that commit or after it."""

import subprocess
from pathlib import Path

import pytest

from bcrl.experiments import spec, tuning
from bcrl.io import files, store

ROOT = Path(__file__).resolve().parents[2]
STUDIES = sorted((ROOT / "src" / "bcrl" / "experiments" / "specs").glob("study-*.toml"))


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True)


def _first_commit(path: Path) -> str | None:
    done = _git("log", "--diff-filter=A", "--format=%H", "--", str(path.relative_to(ROOT)))
    lines = done.stdout.split()
    return lines[-1] if done.returncode == 0 and lines else None


def _keys(path: Path) -> set[str]:
    exp = spec.load(str(path))  # a tuned spec's configs: its tuning runs and chosen rates
    roots = sorted(p for p in ROOT.glob("docs/*") if (p / "runs").is_dir())
    return {store.config_key(c) for r in roots for c in tuning.stored_configs(r, exp)}


def _descends(first: str, commit: str) -> bool:
    return _git("merge-base", "--is-ancestor", first, commit).returncode == 0


@pytest.mark.skipif(_git("rev-parse", "HEAD").returncode != 0, reason="not a git checkout")
@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_no_new_run_of_a_study_predates_its_spec(path):
    """A run the spec shares with another study spec (study-ppo-grid reuses study-ppo's
    evaluation runs) counts as that one's if it was trained at or after that one's commit."""
    first = _first_commit(path)
    if first is None:
        pytest.skip(f"{path.name} is not committed yet")
    keys = _keys(path)
    others = [(c, _keys(p)) for p in STUDIES if p != path and (c := _first_commit(p))]
    for run in sorted(ROOT.glob("docs/*/runs/*/seed_*/run.json")):
        key = run.parent.parent.name
        if key not in keys:
            continue
        if _git("cat-file", "-e", f"{first}:{run.relative_to(ROOT)}").returncode == 0:
            continue  # held before the spec: reused from an earlier one
        commit = files.read_json(run)["versions"]["git_commit"].removesuffix("-dirty")
        registered = [first] + [c for c, k in others if key in k]
        assert any(_descends(c, commit) for c in registered), (
            f"{run} was trained at {commit}, before {path.name} ({first}) and before any "
            "other study spec that holds its config"
        )
