"""A report says only what its records and specs hold: provenance, the reference's rate."""


def test_the_dirty_note_is_printed_only_where_a_run_was_made_from_dirty_code():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    demo = (root / "docs/demo/report.md").read_text()  # every run at a clean commit
    assert "- Code: commit c7f74d1 (20 runs).\n" in demo and "-dirty:" not in demo
    repro = (root / "docs/reproduction/report.md").read_text()
    assert "-dirty (" in repro and "(-dirty: the code differed from the commit" in repro


def test_the_reference_rate_is_called_best_only_where_it_was_chosen():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    # docs/demo gives its reference one rate (--reference-lr 1e-3): not a "best" one
    assert (
        "one optimizer step per episode at the learning rate given."
        in (root / "docs/demo/report.md").read_text()
    )
    assert (
        "one optimizer step per episode at its best learning rate."
        in (root / "docs/reproduction/report.md").read_text()
    )


def test_a_figures_axis_names_the_window_its_curves_use(tmp_path, monkeypatch):
    import matplotlib.axes

    import bcrl
    from bcrl.analysis import figures
    from bcrl.analysis.data import PanelRun
    from bcrl.experiments.spec import Experiment, Panel, Run

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", episodes=12, hidden=(8,), seeds=(0, 1))
    m = bcrl.train(cfg).metrics
    runs = {"backward": PanelRun("backward", cfg, [g for _, g in m.groupby("seed")], 475.0)}

    class Data:
        seeds = [0, 1]

        def panel_runs(self, exp, panel):
            return runs

        def reference(self, exp, panel):
            return None

    labels = []
    monkeypatch.setattr(matplotlib.axes.Axes, "set_ylabel", lambda ax, t, **k: labels.append(t))
    exp = Experiment("x", "x", "gymnax:CartPole-v1", (Panel("a", "a", (Run("b", cfg),), ()),))
    figures.plot_experiment(Data(), exp, tmp_path / "f.png")
    assert labels and all(t.startswith("3-episode average return") for t in labels), labels
