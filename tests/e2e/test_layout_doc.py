"""docs/guide/layout.md cannot drift: every module it names is where it says, and every module
of the package is named there."""

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
NAME = re.compile(r"\b([a-z_0-9]+\.(?:py|cc))\b")


def _named() -> set[Path]:
    """Each name in the tree, resolved in the folder whose entry it stands under."""
    block = (ROOT / "docs" / "guide" / "layout.md").read_text().split("```")[1]
    named, folder = set(), ROOT / "src" / "bcrl"
    for line in block.splitlines():
        top = re.match(r"^(\w+)/", line)  # benchmarks/, examples/ (beside src/)
        entry = re.match(r"^  (\w+)/", line)  # a package's folder
        if top and top.group(1) != "src":
            folder = ROOT / top.group(1)
        elif entry:
            folder = ROOT / "src" / "bcrl" / entry.group(1)
        elif re.match(r"^  \w+\.py", line):  # a module at the package's top
            folder = ROOT / "src" / "bcrl"
        named |= {folder / n for n in NAME.findall(line)}
    return named


def test_every_module_the_layout_names_is_where_it_says():
    missing = sorted(str(p.relative_to(ROOT)) for p in _named() if not p.exists())
    assert not missing, missing


def test_every_module_of_the_package_is_in_the_layout():
    named = _named()
    modules = [
        p
        for p in (ROOT / "src" / "bcrl").rglob("*")
        if p.suffix in (".py", ".cc") and p.name not in ("__init__.py", "__main__.py")
    ]
    left_out = sorted(str(p.relative_to(ROOT)) for p in modules if p not in named)
    assert not left_out, left_out
