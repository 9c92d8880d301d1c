"""A report's Provenance says only what its records hold."""


def test_the_dirty_note_is_printed_only_where_a_run_was_made_from_dirty_code():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    demo = (root / "docs/demo/report.md").read_text()  # every run at a clean commit
    assert "- Code: commit c7f74d1 (20 runs).\n" in demo and "-dirty:" not in demo
    repro = (root / "docs/reproduction/report.md").read_text()
    assert "-dirty (" in repro and "(-dirty: the code differed from the commit" in repro
