"""Saved agents: save -> load, evaluate, plot."""

import json

import jax
import numpy as np
import pytest
from scipy.stats import mannwhitneyu

import bcrl
from bcrl.algos import make_algorithm
from bcrl.cli import main
from conftest import read_scalars


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("agent")
    args = "train --env CartPole-v1 --granularity episode --lr 3e-3 --episodes 150 --seeds 0,1"
    extra = ["--save-every", "50", "--tensorboard", str(root / "tb"), "--no-progress"]
    code = main([*args.split(), "--out", str(root / "run"), "--save", str(root / "agent"), *extra])
    assert code == 0
    return root


def test_save_then_load_gives_identical_actions(trained):
    cfg = bcrl.TrainConfig(
        env="CartPole-v1", granularity="episode", lr=3e-3, episodes=150, seeds=(0, 1)
    )
    result = bcrl.train(cfg)  # the same run again: deterministic, so the same final params
    obs = np.random.default_rng(0).normal(size=(20, 4)).astype(np.float32)
    algo = make_algorithm(cfg, result.spec)
    logits = jax.vmap(algo.acting_output, in_axes=(None, 0))
    for i, seed in enumerate((0, 1)):
        policy = bcrl.load(trained / "agent", seed=seed)
        params = jax.tree.map(lambda x, i=i: x[i], result.state.params["policy"])
        want = np.asarray(logits(params, obs))
        got = np.stack([policy.output(o) for o in obs])
        np.testing.assert_allclose(got, want, rtol=1e-5, atol=1e-5)
        assert [policy.act(o, deterministic=True) for o in obs] == list(want.argmax(1))


def test_load_errors(trained, tmp_path):
    with pytest.raises(bcrl.ConfigError, match="not a saved agent"):
        bcrl.load(tmp_path)
    with pytest.raises(bcrl.ConfigError, match="seed 7 was not saved"):
        bcrl.load(trained / "agent", seed=7)


def test_evaluate_matches_training_in_distribution(tmp_path, trained, capsys):
    import pandas as pd

    from bcrl.tools.evaluate import evaluate

    # A rate so small that no parameter moves in float32: every training episode ran the saved
    # policy, so evaluating it must give the same return distribution. (Against the last
    # episodes of a moving policy the check depended on where the trajectory happened to end:
    # on one machine the final updates had cut the returns from ~200 to ~50.)
    args = "train --env CartPole-v1 --granularity episode --lr 1e-38 --episodes 80 --seeds 0"
    assert main([*args.split(), "--out", str(tmp_path / "run"), "--save", str(tmp_path / "a")]) == 0
    m = pd.read_parquet(tmp_path / "run" / "metrics.parquet")
    ev = evaluate(bcrl.load(tmp_path / "a"), "CartPole-v1", episodes=80, seed=123)
    got, want = ev.returns, m["return"].to_numpy()
    assert mannwhitneyu(got, want).pvalue > 0.001, (got.mean(), want.mean())
    assert main(["evaluate", str(trained / "agent"), "--episodes", "5"]) == 0
    out = capsys.readouterr().out
    assert "mean" in out and "at or above 475" in out


def test_plot_writes_a_png(trained, tmp_path):
    png = tmp_path / "c.png"
    assert main(["plot", str(trained / "run"), "--out", str(png)]) == 0
    assert png.stat().st_size > 10_000
    assert main(["plot", str(tmp_path), "--out", str(png)]) == 2


def test_save_every_writes_loadable_intermediate_agents(trained):
    obs = np.random.default_rng(1).normal(size=(10, 4)).astype(np.float32)
    final = bcrl.load(trained / "agent", seed=1)
    for n in (50, 100, 150):
        assert (trained / "agent" / f"episode_{n}" / "agent.json").is_file()
    last = bcrl.load(trained / "agent" / "episode_150", seed=1)
    early = bcrl.load(trained / "agent" / "episode_50", seed=1)
    np.testing.assert_array_equal([last.output(o) for o in obs], [final.output(o) for o in obs])
    assert not np.allclose([early.output(o) for o in obs], [final.output(o) for o in obs])
    assert main(["train", "--save-every", "5", "--out", "x", "--no-progress"]) == 2


def test_tensorboard_logs_every_episode_per_seed(trained):
    import pandas as pd

    m = pd.read_parquet(trained / "run" / "metrics.parquet")
    for seed in (0, 1):
        scalars = read_scalars(trained / "tb" / f"seed_{seed}")
        steps = m[m.seed == seed]["env_steps"].tolist()  # the x-axis, as SB3's and CleanRL's
        for tag in ("episode/return", "episode/length", "loss/policy", "loss/value"):
            assert [s for s, _ in scalars[tag]] == steps, tag
        assert [v for _, v in scalars["episode/index"]] == list(range(150))
        returns = [v for _, v in scalars["episode/return"]]
        np.testing.assert_allclose(returns, m[m.seed == seed]["return"], rtol=1e-6)
        norms = np.array([v for _, v in scalars["grad_norm/policy"]])
        assert len(norms) == 150 and (norms > 0).all()


@pytest.mark.slow
def test_render_writes_one_gif_frame_per_step(trained, tmp_path, capsys):
    import imageio.v3 as iio

    gif = tmp_path / "agent.gif"
    assert main(["render", str(trained / "agent"), "--out", str(gif), "--episodes", "2"]) == 0
    frames = iio.imread(gif, index=None)
    steps = int(capsys.readouterr().out.split(": ")[1].split(" frames")[0])
    assert frames.shape[0] == steps > 20 and frames.shape[-1] in (3, 4)
    assert main(["render", str(trained / "agent"), "--out", str(tmp_path / "a.avi")]) == 2


def test_snapshots_of_seed_batches_share_one_agent_folder(tmp_path):
    args = "train --env gymnax:CartPole-v1 --episodes 20 --seeds 0,1 --seed-batch 1 --hidden 16"
    extra = ["--save", str(tmp_path / "agent"), "--save-every", "10", "--no-progress"]
    assert main([*args.split(), "--out", str(tmp_path / "run"), *extra]) == 0
    for folder in ("episode_10", "episode_20", "."):
        meta = json.loads((tmp_path / "agent" / folder / "agent.json").read_text())
        assert meta["seeds"] == [0, 1]
        assert {p.name for p in (tmp_path / "agent" / folder).glob("seed_*")} == {
            "seed_0",
            "seed_1",
        }


def test_a_gymnax_only_env_is_played_by_the_one_player_as_by_hand(tmp_path):
    """evaluate on a gymnax env goes through `play` (as Gymnasium envs do); the returns are
    those of a hand loop over gymnax's own reset and step."""
    import jax
    import numpy as np

    from bcrl import envs
    from bcrl.tools.evaluate import evaluate

    env_id = "gymnax:DeepSea-bsuite"  # Gymnasium has no DeepSea: it plays on gymnax
    bcrl.train(bcrl.TrainConfig(env=env_id, episodes=3), progress=False).save_agent(tmp_path / "a")
    policy = bcrl.load(tmp_path / "a")
    got = evaluate(policy, env_id, episodes=6, seed=5)
    assert got.env_id == env_id
    env, params = envs.make_gymnax(envs.resolve(env_id))
    rng, key, want = np.random.default_rng(5), jax.random.PRNGKey(5), []
    for _ in range(6):
        key, k = jax.random.split(key)
        obs, state = env.reset_env(k, params)
        total, done = 0.0, False
        while not done:
            key, k = jax.random.split(key)
            action = policy.act(np.asarray(obs, np.float32).ravel(), False, rng)
            obs, state, r, term, _ = env.step_env(k, state, action, params)
            total += float(r)
            done = bool(term) or bool(env.is_truncated(state, params))
        want.append(total)
    np.testing.assert_array_equal(got.returns, want)
