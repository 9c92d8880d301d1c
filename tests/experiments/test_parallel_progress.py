"""With workers, each task in flight shows its progress as it trains (the workers send it to
the parent), and the finished lines count in the order tasks end (#47 item 9: `bcrl compare
--workers 2` printed nothing for minutes, then `[4/4]` before `[3/4]`)."""

import threading
import time

from bcrl.config import ExecOptions
from bcrl.experiments import runner, spec
from conftest import SMALL


def test_workers_show_each_tasks_progress_before_it_ends_and_count_lines_in_order(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(SMALL.replace("episodes = 6", "episodes = 300"))
    exp = [spec.load(str(path))]
    seen, lines, lock = [], [], threading.Lock()

    def make_progress(label, total, unit="ep"):
        def progress(done, total_, ma):
            with lock:
                seen.append((label, done, total_, time.monotonic()))

        def close():
            with lock:
                seen.append((label, "closed", None, time.monotonic()))

        return progress, close

    def log(line):
        with lock:
            lines.append((line, time.monotonic()))

    runner.reproduce(
        exp, tmp_path / "store", [0, 1], log=log, make_progress=make_progress,
        options=ExecOptions(workers=2, seed_batch=1),
    )  # fmt: skip
    ends = [t for line, t in lines if line.startswith("[")]
    assert [line.split("]")[0] + "]" for line, _ in lines if line.startswith("[")] == [
        "[1/4]", "[2/4]", "[3/4]", "[4/4]"
    ]  # fmt: skip
    labels = {label for label, *_ in seen}
    assert len(labels) == 4  # a bar per task (config x seed batch)
    for label in labels:
        events = [e for e in seen if e[0] == label]
        reports = [e for e in events if e[1] != "closed"]
        assert events[-1][1] == "closed" and reports[-1][1] == 300
        assert reports[0][1] < 300 and reports[0][3] < ends[-1]  # seen while it trained


def test_a_bar_counts_every_seed_batch_of_its_task():
    """A task of two seed batches reports 600 of 600 episodes for a 300-episode config: the
    bar took 300 as its total and ran past it ('450ep')."""
    from bcrl.cli.commands import _progress_bar

    progress, close = _progress_bar("x", 300)
    try:
        progress(100, 600, 20.0)
        progress(450, 600, 30.0)
        bar = progress.__closure__  # the tqdm bar the closure holds
        (tq,) = [c.cell_contents for c in bar if hasattr(c.cell_contents, "total")]
        assert tq.total == 600 and tq.n == 450
    finally:
        close()
