"""The front page's effect-by-rate table (#43 item 7) is what `bcrl.analysis.front_page` makes
from the committed stores, and its cells say what the curves say."""

from pathlib import Path

from bcrl.analysis import front_page
from bcrl.analysis.effect_by_rate import Curve, Point

ROOT = Path(__file__).resolve().parents[2]


def test_the_readme_table_is_the_one_the_stores_give():
    found = front_page.main_curves(ROOT / "docs")
    assert "\n".join(front_page.table(found)) in (ROOT / "README.md").read_text()
    assert (ROOT / "docs" / front_page.FIGURE).is_file()
    assert {m.spec for m, _ in found} == {m.spec for m in front_page.MAIN}  # every panel is run


def _p(lr, mean, final, learned=(True, True)):
    return Point(lr, mean, final, learned, 10)


def test_a_row_names_the_rates_ahead_and_behind_under_each_score_and_who_learned_alone():
    c = Curve(
        "x", "forward", "evaluation seeds 0-9",
        (
            _p(1e-4, (5, 1, 9), (2, -1, 4)),  # ahead on the mean only
            _p(3e-4, (-5, -9, -1), (-6, -9, -2)),  # behind on both
            _p(1e-3, (50, 10, 90), (60, 20, 99), (True, False)),  # only backward learned
            _p(3e-3, (0, -1, 1), (0, -1, 1), (False, False)),  # neither: only counted
        ),
    )  # fmt: skip
    m = front_page.Main("s", "spec", "a", "Env, algo")
    row = front_page.table([(m, [c])])[2]
    assert row == (
        "| Env, algo | forward | evaluation 0-9 | 2 of 4 | 0.0001 / 0.0003 | none / 0.0003 | "
        "0.001 (backward) |"
    )


def test_the_figure_is_written(tmp_path):
    points = (_p(1e-4, (1, 0, 2), (1, 0, 2)), _p(1e-3, (2, 1, 3), (2, 1, 3), (False, True)))
    c = Curve("x", "random", "tuning seeds 100-104", points)
    front_page.plot([(front_page.Main("s", "spec", "a", "Env"), [c])], tmp_path / "f.png")
    assert (tmp_path / "f.png").stat().st_size > 1000
