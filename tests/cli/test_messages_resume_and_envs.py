"""Messages that say what they mean, resuming and extending finished runs, env instances and
unknown envs, the README's commands (#25's list, each with a test that failed before its
fix)."""

import pytest

from bcrl.cli import main
from conftest import SMALL


def test_reproduce_on_a_store_of_two_experiments_writes_the_report_bcrl_report_writes(tmp_path):
    """`reproduce B` into a store that also holds A wrote a report of B alone; `bcrl report`
    then restored A's sections. One writer now: the store's whole report, either way."""
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(SMALL)
    b.write_text(SMALL.replace('name = "small"', 'name = "other"').replace("[8]", "[4]"))
    out = tmp_path / "st"
    for spec in (a, b, a):
        assert (
            main(["reproduce", str(spec), "--seeds", "0-1", "--out", str(out), "--no-progress"])
            == 0
        )
        after_reproduce = (out / "report.md").read_text()
        assert main(["report", str(out)]) == 0
        assert (out / "report.md").read_text() == after_reproduce
    assert "## small" in after_reproduce.lower() or "small" in after_reproduce
    assert "other" in after_reproduce


def _swept(tmp_path, seeds: str, episodes: int, grid: str):
    """A tiny gymnax CartPole sweep over `grid`, trained into tmp_path/o."""
    spec = tmp_path / "sw.toml"
    spec.write_text(
        f'name = "s"\nseeds = {seeds}\n[base]\nenv = "gymnax:CartPole-v1"\n'
        f"episodes = {episodes}\nhidden = [8]\n[grid]\n{grid}\n"
    )
    out = tmp_path / "o"
    assert main(["sweep", str(spec), "--out", str(out), "--no-progress"]) == 0
    return out


def test_a_two_seed_sweep_report_gives_intervals_but_no_verdict(tmp_path):
    out = _swept(tmp_path, "[0, 1]", 3, 'order = ["forward", "backward"]')
    assert main(["report", str(out)]) == 0
    row = next(r for r in (out / "report.md").read_text().splitlines() if "backward vs" in r)
    assert "**2 seeds: too few for a verdict**" in row
    assert "better" not in row and "worse" not in row


def test_wandb_without_a_login_or_offline_mode_is_refused_before_any_work(
    tmp_path, capsys, monkeypatch
):
    pytest.importorskip("wandb")
    monkeypatch.delenv("WANDB_MODE", raising=False)
    monkeypatch.delenv("WANDB_API_KEY", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.netrc
    monkeypatch.setenv("NETRC", str(tmp_path / "none"))
    out = tmp_path / "run"
    args = ["train", "--episodes", "2", "--out", str(out), "--wandb", "proj"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "WANDB_MODE=offline" in err
    assert not out.exists()


@pytest.mark.parametrize("progress, shown", [(True, True), (False, False), (None, False)])
def test_bcrl_train_shows_progress_when_asked_or_watched(progress, shown, capsys):
    import bcrl

    cfg = bcrl.TrainConfig(env="gymnax:CartPole-v1", hidden=(8,), episodes=3)
    result = bcrl.train(cfg, progress=progress)  # under pytest stderr is no terminal
    assert len(result.metrics) == 3
    assert ("ep" in capsys.readouterr().err) == shown


def test_messages_say_what_they_mean(tmp_path, capsys):
    _swept(tmp_path, "[0]", 1, 'order = ["forward", "backward-then-forward:250"]')
    err = capsys.readouterr().err
    assert "bcrl sweep: 2 configs" in err and "bcrl reproduce" not in err
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "1", "--hidden", "8"]
    assert main([*args, "--out", str(tmp_path / "t"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "1 episode x 1 seed in" in out and "One seed: its own scores, no interval" in out
    assert "IQM over 1 seed" not in out  # a [95% CI] promised and not given
    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    orders = ["--orders", "forward,backward-then-forward:250"]
    assert (
        main([*args, *orders, "--seeds", "0-1", "--out", str(tmp_path / "c"), "--no-progress"]) == 0
    )
    text = capsys.readouterr().out.splitlines()
    head = next(i for i, r in enumerate(text) if "solved (MA100" in r)
    rows = text[head + 1 : head + 3]
    # the long order name keeps the table's columns aligned
    assert [r.split()[0] for r in rows] == ["forward", "backward-then-forward:250"]
    assert len({r.index("0/2 seeds") for r in rows}) == 1, rows


def test_help_shows_zero_defaults_and_hides_empty_ones(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "entropy bonus (default: 0.0)" in text
        and "(0: never); rows in eval.parquet (default: 0)" in text
    )
    assert "global norm (default: no clipping)" in text
    with pytest.raises(SystemExit):
        main(["plot", "--help"])
    text = capsys.readouterr().out
    assert "(default: [])" not in text and "(default: )" not in text


@pytest.mark.parametrize(
    "env, hint",
    [("Taxi-v1", "Gymnasium has Taxi as version v"), ("cartpole-v1", "did you mean CartPole-v1?")],
)
def test_an_unknown_env_says_what_is_there(env, hint, tmp_path, capsys):
    assert main(["train", "--env", env, "--out", str(tmp_path / "o")]) == 2
    assert hint in capsys.readouterr().err


def test_an_agent_of_an_env_this_session_does_not_know_says_so(tmp_path, capsys):
    import json

    args = ["train", "--env", "CartPole-v1", "--episodes", "1", "--hidden", "8"]
    a = tmp_path / "a"
    assert main([*args, "--out", str(tmp_path / "r"), "--save", str(a), "--no-progress"]) == 0
    from bcrl.io import files

    meta = json.loads((a / "agent.json").read_text())
    meta["env"]["id"] = meta["env"]["name"] = "MyCorridor-v0"
    (a / "agent.json").write_text(json.dumps(files.sealed(meta)))
    assert main(["evaluate", str(a), "--episodes", "1"]) == 2
    assert "which this session has not registered (your own env?" in capsys.readouterr().err


def test_the_compare_figure_names_its_rate_and_budget(tmp_path):
    import tomllib

    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "3", "--hidden", "8"]
    assert main([*args, "--seeds", "0-1", "--out", str(tmp_path), "--no-progress"]) == 0
    spec = tomllib.loads((tmp_path / "specs" / "compare.toml").read_text())
    assert "lr 0.0001" in spec["title"] and "3 episodes" in spec["title"]  # the figure's title
    assert (tmp_path / "compare.png").is_file()


def test_compare_at_a_rate_per_order(tmp_path, capsys):
    import json

    args = ["compare", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    rates = ["--lr", "forward=3e-5,backward=1e-4", "--seeds", "0-1", "--no-progress"]
    assert main([*args, *rates, "--out", str(tmp_path / "c")]) == 0
    assert "lr: forward 3e-05, backward 0.0001" in capsys.readouterr().out
    for order, lr in (("forward", 3e-5), ("backward", 1e-4)):
        (saved,) = (tmp_path / "c" / "runs").glob(f"*-{order}-step-*/seed_0/run.json")
        assert json.loads(saved.read_text())["config"]["lr"] == lr
    # every order needs its rate; the refusal comes before any folder
    bad = ["--lr", "forward=3e-5", "--out", str(tmp_path / "d")]
    assert main([*args, *bad]) == 2
    assert "give one rate for each of forward, backward" in capsys.readouterr().err
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("env", ["gymnax:CartPole-v1", "CartPole-v1"])
def test_resume_with_more_episodes_trains_on_a_finished_run(env, tmp_path, capsys):
    import pandas as pd

    base = ["train", "--env", env, "--hidden", "8", "--seeds", "0-1", "--no-progress"]
    short, long_ = tmp_path / "short", tmp_path / "long"
    ck = ["--checkpoint-every", "10"]
    assert main([*base, "--episodes", "30", *ck, "--out", str(short)]) == 0
    first = pd.read_parquet(short / "metrics.parquet")
    assert main([*base, "--episodes", "50", *ck, "--out", str(short), "--resume"]) == 0
    said = capsys.readouterr().out
    assert "resuming at episode 30 of 50" in said
    # and each seed batch says where it resumed (gymnax: one batch of 2, Gymnasium: all)
    assert "seeds 0-1: resumed at episode 30 of 50" in said
    more = pd.read_parquet(short / "metrics.parquet")
    assert len(more) == 2 * 50
    cols = [c for c in first.columns if c != "wall_time_s"]
    head = more[more.episode < 30].reset_index(drop=True)
    pd.testing.assert_frame_equal(head[cols], first[cols])  # the 30-episode run, unchanged
    # and the whole run is the one an uninterrupted 50-episode run gives
    assert main([*base, "--episodes", "50", "--out", str(long_)]) == 0
    whole = pd.read_parquet(long_ / "metrics.parquet")
    pd.testing.assert_frame_equal(more[cols], whole[cols])


def test_a_checkpointed_command_rerun_without_resume_refuses_to_discard(tmp_path, capsys):
    base = ["train", "--env", "gymnax:CartPole-v1", "--hidden", "8", "--episodes", "20"]
    args = [*base, "--checkpoint-every", "10", "--out", str(tmp_path / "o"), "--no-progress"]
    assert main(args) == 0
    capsys.readouterr()
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "has checkpoints at episode 20: add --resume" in err and "--restart" in err
    assert main([*args, "--restart"]) == 0
    # a shorter budget cannot continue a longer run; another config is named
    shorter = [a if a != "20" else "10" for a in args]
    assert main([*shorter, "--resume"]) == 2
    assert "shorter budget" in capsys.readouterr().err


def test_the_readme_test_command_runs_what_ci_runs():
    from pathlib import Path

    root = Path(__file__).resolve().parents[2]
    readme = root.joinpath("README.md").read_text()
    line = next(x for x in readme.splitlines() if "pip install -e '.[test,bench]'" in x)
    steps = [s.strip() for s in line.split("&&")][3:]  # after the venv and the install
    ci = root.joinpath(".ci/run").read_text()
    body = ci.split("ruff_and_tests() {")[1].split("}")[0]
    ci_steps = [s.strip() for s in body.strip().splitlines()]
    assert [s.replace(" -p no:cacheprovider", "") for s in ci_steps] == steps


def test_bcrl_ships_its_types_and_lists_its_lazy_api():
    from pathlib import Path

    import bcrl

    assert {"train", "load", "reproduce", "report", "sweep"} <= set(dir(bcrl))
    assert (Path(bcrl.__file__).parent / "py.typed").is_file()


def test_the_readme_evaluate_line_gives_no_old_meaning_notice(tmp_path, capsys):
    args = ["train", "--env", "CartPole-v1", "--episodes", "1", "--hidden", "8", "--no-progress"]
    one, two = tmp_path / "one", tmp_path / "two"
    assert main([*args, "--out", str(tmp_path / "r1"), "--save", str(one)]) == 0
    assert main([*args, "--seeds", "0-1", "--out", str(tmp_path / "r2"), "--save", str(two)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(one), "--episodes", "1", "--seed", "0"]) == 0
    assert "notice" not in capsys.readouterr().err  # one saved seed: nothing to mix up
    assert main(["evaluate", str(two), "--episodes", "1", "--seed", "1"]) == 0
    assert "use --agent-seed" in capsys.readouterr().err  # seed 1 was saved: say which is which


def test_train_names_every_file_it_wrote(tmp_path, capsys):
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "2", "--hidden", "8"]
    out = tmp_path / "o"
    assert main([*args, "--eval-every", "1", "--out", str(out), "--no-progress"]) == 0
    line = capsys.readouterr().out.splitlines()[-1]
    assert (
        line == f"wrote {out / 'metrics.parquet'}, {out / 'eval.parquet'} and {out / 'config.json'}"
    )


def test_init_from_starts_a_new_run_from_a_saved_agents_policies(tmp_path, capsys):
    import json

    import jax
    import numpy as np
    import pandas as pd

    from bcrl.io import agent

    base = ["train", "--env", "gymnax:CartPole-v1", "--hidden", "8", "--seeds", "0-1"]
    a = tmp_path / "a"
    assert (
        main(
            [
                *base,
                "--episodes",
                "40",
                "--out",
                str(tmp_path / "r"),
                "--save",
                str(a),
                "--no-progress",
            ]
        )
        == 0
    )
    # lr 1e-38: the policy does not move, so the new run acts as the saved agent does
    frozen = ["--lr", "1e-38", "--value-lr", "1e-38", "--episodes", "1"]
    out = tmp_path / "from"
    assert main([*base, *frozen, "--init-from", str(a), "--out", str(out), "--no-progress"]) == 0
    cfg = json.loads((out / "config.json").read_text())["config"]
    assert cfg["init_from"] == str(a)
    import bcrl
    from bcrl.training import train

    run = bcrl.TrainConfig(
        env="gymnax:CartPole-v1",
        hidden=(8,),
        seeds=(0, 1),
        lr=1e-38,
        value_lr=1e-38,
        episodes=1,
        init_from=str(a),
    )
    state = train(run).state.params["policy"]
    for i, seed in enumerate((0, 1)):  # each seed starts from its own saved policy
        saved = agent.load(a, seed=seed).params
        for got, want in zip(
            jax.tree.leaves(jax.tree.map(lambda x, i=i: np.asarray(x[i]), state)),
            jax.tree.leaves(saved),
            strict=True,
        ):
            np.testing.assert_array_equal(got, want)
    assert len(pd.read_parquet(out / "metrics.parquet")) == 2
    # refused in one line: a network that does not fit, a seed the agent lacks, DQN
    for bad, why in (
        (["--hidden", "16"], "cannot start hidden [16]"),
        (["--seeds", "0-2"], "seed 2 was not saved"),
        (["--algo", "dqn", "--order", "forward"], "is not one of"),
    ):
        assert (
            main([*base, *frozen, *bad, "--init-from", str(a), "--out", str(tmp_path / "x")]) == 2
        )
        assert why in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_a_gymnasium_env_instance_trains_copied_per_seed():
    import gymnasium as gym

    import bcrl

    env = gym.wrappers.TimeLimit(gym.make("CartPole-v1").unwrapped, max_episode_steps=50)
    cfg = bcrl.TrainConfig(env="MyInstanceCartPole-v0", hidden=(8,), episodes=3, seeds=(0, 1))
    result = bcrl.train(cfg, env=env, progress=False)
    assert len(result.metrics) == 6 and result.metrics["length"].max() <= 50
    again = bcrl.train(cfg, env=env, progress=False)  # the same instance: the same env
    assert again.metrics["return"].tolist() == result.metrics["return"].tolist()


def test_an_env_instance_that_cannot_be_copied_is_one_line():
    import threading

    import gymnasium as gym

    import bcrl
    from bcrl.errors import ConfigError

    env = gym.make("CartPole-v1")
    env.unwrapped.lock = threading.Lock()  # not deep-copyable
    with pytest.raises(ConfigError, match="cannot be copied per seed"):
        bcrl.train(bcrl.TrainConfig(env="MyLockedCartPole-v0", episodes=1), env=env)


def test_where_compares_numbers_as_numbers(tmp_path, capsys):
    out = _swept(tmp_path, "[0]", 2, "lr = [1e-4, 3e-4]")
    for where in ("lr=1e-4", "lr=0.0001", "lr=1.0e-04"):
        assert main(["plot", str(out), "--where", where, "--out", str(tmp_path / "c.png")]) == 0
    assert main(["plot", str(out), "--where", "lr=1e-5", "--out", str(tmp_path / "c.png")]) == 2


def test_navix_is_named_in_help_and_in_renders_refusal(capsys):
    with pytest.raises(SystemExit):
        main(["train", "--help"])
    assert "navix:NAME" in capsys.readouterr().out
    import types

    from bcrl.errors import ConfigError
    from bcrl.tools import render

    spec = types.SimpleNamespace(backend="gymnax")
    render_module = render
    orig = (render_module.playing_spec, render_module.check_compatible)
    render_module.playing_spec = lambda env_id: spec
    render_module.check_compatible = lambda *a: None
    try:
        with pytest.raises(ConfigError, match="exists only in navix"):
            render.render(None, "navix:Navix-Empty-5x5-v0", "a.gif", 1, False, 0, 10)
    finally:
        render_module.playing_spec, render_module.check_compatible = orig


def test_plot_draws_a_short_run_beside_a_long_one_and_says_so(tmp_path, capsys):
    import numpy as np
    import pandas as pd

    from bcrl.tools.plots import plot_learning_curves

    def run(n):
        return pd.DataFrame(
            {"seed": np.repeat([0, 1], n), "episode": np.tile(np.arange(n), 2), "return": 1.0}
        )

    drawn = plot_learning_curves({"short": run(60), "long": run(200)}, tmp_path / "c.png")
    assert np.isfinite(drawn["short"][1]).any()  # drew nothing before: the window was 100
    err = capsys.readouterr().err
    assert "short has 60 episodes: its curve is a " in err and "(the others' 100-episode)" in err
    # a 10-episode run beside a 25-episode one: named by its own length, not the window's
    plot_learning_curves({"logs3": run(10), "long": run(25)}, tmp_path / "d.png")
    err = capsys.readouterr().err
    assert "logs3 has 10 episodes" in err and "shorter than" not in err
