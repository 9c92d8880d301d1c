"""A report is its SECTIONS (#45 item 2): a new section is one function of the ReportContext
and one entry in the list, and the context is computed once, before any section."""

import shutil
from pathlib import Path

from bcrl.analysis import report

ROOT = Path(__file__).resolve().parents[2]


def test_a_new_section_is_one_function_and_one_entry(tmp_path, monkeypatch):
    store = tmp_path / "demo"
    shutil.copytree(ROOT / "docs" / "demo", store, ignore=shutil.ignore_patterns("*.png"))
    seen = []

    def arms_section(ctx: report.ReportContext) -> list[str]:
        seen.append(ctx)
        return ["## Arms", "", ", ".join(p.id for e in ctx.shown.values() for p in e.panels), ""]

    i = report.SECTIONS.index(report.comparisons_section)
    monkeypatch.setattr(report, "SECTIONS", (*report.SECTIONS[:i], arms_section,
                                             *report.SECTIONS[i:]))  # fmt: skip
    text = report.write_store_report(store).read_text()
    before, after = text.split("## Arms\n\n", 1)
    assert "## Provenance" in before and "## Backward against the other orders" in after
    ctx = seen[0]
    assert ctx.compared and len(ctx.words) == len(ctx.compared)  # the family, computed once


def test_the_sections_are_the_committed_reports_order():
    names = [s.__name__ for s in report.SECTIONS]
    assert names[:4] == ["title_section", "headline_section", "incomplete_section",
                         "provenance_section"]  # fmt: skip
    assert names[-1] == "claims_section"


def test_a_sweep_report_is_its_sections_too(tmp_path, monkeypatch):
    from bcrl import api
    from bcrl.analysis import sweep_report
    from bcrl.cli import main

    spec = tmp_path / "sw.toml"
    spec.write_text(
        'name = "s"\nseeds = [0, 1]\n[base]\nenv = "gymnax:CartPole-v1"\nepisodes = 3\n'
        'hidden = [8]\n[grid]\norder = ["forward", "backward"]\n'
    )
    assert main(["sweep", str(spec), "--out", str(tmp_path / "st"), "--no-progress"]) == 0
    seen = []

    def seeds_section(ctx: sweep_report.SweepContext) -> list[str]:
        seen.append(ctx)
        return ["## Seeds", "", ", ".join(str(len(s)) for s in ctx.runs.values()), ""]

    i = sweep_report.SECTIONS.index(sweep_report.by_field_section)
    monkeypatch.setattr(sweep_report, "SECTIONS", (*sweep_report.SECTIONS[:i], seeds_section,
                                                   *sweep_report.SECTIONS[i:]))  # fmt: skip
    text = Path(api.report(tmp_path / "st")).read_text()
    before, after = text.split("## Seeds\n\n2, 2\n\n", 1)
    assert before.startswith("# Sweep report") and "| config |" in before
    assert after.startswith("**By order**") and "## Backward against the other orders" in after
    assert seen[0].fields == ["order"] and len(seen) == 1


def test_the_search_report_is_its_sections():
    from bcrl.analysis import search_report

    names = [s.__name__ for s in search_report.SECTIONS]
    assert names == ["setup_section", "trials_section", "best_section", "evaluation_section"]
