"""Every interval the front page, the guide pages and the store READMEs quote ('+57 [27, 87]')
is one a committed report prints (or the peer benchmark's committed results,
benchmarks/algos.json, whose account the algorithms guide generates), at the quoted precision:
a regenerated report that moves a number fails here until the sentence quoting it is
updated."""

import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGES = [
    "README.md",
    "docs/reproduction/README.md",
    "docs/beyond/README.md",
    *sorted(str(p.relative_to(ROOT)) for p in ROOT.glob("docs/guide/*.md")),
]
NUM = r"([+-−]?\d[\d,]*(?:\.\d+)?)"
TRIPLE = re.compile(rf"{NUM} \[{NUM}, {NUM}\]")


def _num(s: str) -> float:
    return float(s.replace(",", "").replace("−", "-"))


def _decimals(s: str) -> int:
    return len(s.split(".")[1]) if "." in s else 0


def _prose(text: str) -> str:
    """The text outside code blocks (a block shows what a command prints, not a report)."""
    return re.sub(r"```.*?```", "", text, flags=re.S)


def _report_triples() -> list[tuple[float, float, float]]:
    out = []
    for report in ROOT.glob("docs/*/report.md"):
        out += [tuple(map(_num, m)) for m in TRIPLE.findall(report.read_text())]
    peers = json.loads((ROOT / "benchmarks" / "algos.json").read_text())["returns"]
    return out + [(r["iqm"], *r["ci"]) for arms in peers.values() for r in arms.values()]


def quoted(page: str) -> list[tuple[str, str, str]]:
    return TRIPLE.findall(_prose((ROOT / page).read_text()))


def matches(q: tuple[str, str, str], triples) -> bool:
    digits = max(map(_decimals, q))
    want = tuple(round(_num(x), digits) for x in q)
    tol = 0.5 * 10**-digits + 1e-9
    return any(all(abs(t - w) <= tol for t, w in zip(tr, want, strict=True)) for tr in triples)


@pytest.mark.parametrize("page", PAGES)
def test_every_quoted_interval_is_in_a_committed_report(page):
    triples = _report_triples()
    bad = [" ".join(q) for q in quoted(page) if not matches(q, triples)]
    assert not bad, f"{page} quotes intervals no report prints: {bad}"


def test_the_check_catches_a_number_no_report_prints():
    assert not matches(("+57", "31", "91234"), _report_triples())
    assert matches(("+57", "27", "87"), [(57.4, 27.4, 86.6)])
