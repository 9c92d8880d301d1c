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
