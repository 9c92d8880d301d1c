"""Exported policies and model cards (#23 item 3): an ONNX file run by onnxruntime gives the
actions `bcrl.load(...).act(obs, deterministic=True)` gives, on 100 observations, for every
kind of policy head; every saved agent gets a README.md model card."""

import jax
import numpy as np
import pytest

from bcrl import envs
from bcrl.cli import main
from bcrl.config import TrainConfig
from bcrl.core import policies
from bcrl.core.networks import init_mlp, policy_network
from bcrl.io import agent

pytest.importorskip("jax2onnx")
ort = pytest.importorskip("onnxruntime")


def _saved(folder, env, algo, hidden=(16, 8), activation="relu", seeds=(0, 3)):
    """An agent folder with freshly initialised policies (what export sees is the same)."""
    cfg = TrainConfig(env=env, algo=algo, hidden=hidden, activation=activation, seeds=seeds)
    spec = envs.resolve(env)
    net = policy_network(cfg, policies.for_env(spec, algo))
    per_seed = [init_mlp(jax.random.PRNGKey(100 + s), net, spec.obs_dim) for s in seeds]
    # weights 4x their initial scale: outputs large enough that action bounds clip some
    params = jax.tree.map(lambda *x: 4.0 * np.stack(x), *per_seed)
    agent.save(folder, cfg, spec, params)
    return folder


@pytest.mark.parametrize(
    "env, algo, activation",
    [
        ("gymnax:CartPole-v1", "reinforce-baseline", "relu"),  # categorical: argmax of logits
        ("gymnax:Pendulum-v1", "reinforce", "tanh"),  # Gaussian: the mean, clipped
        ("gymnax:Pendulum-v1", "sac", "relu"),  # tanh-squashed Gaussian
        ("gymnax:CartPole-v1", "dqn-ebu", "relu"),  # Q network: greedy
    ],
)
def test_onnx_policy_acts_as_the_loaded_agent(tmp_path, capsys, env, algo, activation):
    folder = _saved(tmp_path / "agent", env, algo, activation=activation)
    out = tmp_path / "policy.onnx"
    assert main(["export-agent", str(folder), "--out", str(out), "--agent-seed", "3"]) == 0
    said = capsys.readouterr()
    assert "seed 3's" in said.out
    assert said.err.startswith("bcrl export-agent: converting seed 3's")  # before the wait
    policy = agent.load(folder, seed=3)
    obs = np.random.default_rng(0).normal(size=(100, policy.env.obs_dim)).astype(np.float32)
    session = ort.InferenceSession(str(out))
    assert [i.name for i in session.get_inputs()] == ["obs"]
    output, action = session.run(["output", "action"], {"obs": obs})
    want_output = np.stack([policy.output(o) for o in obs])
    want_action = np.stack([np.asarray(policy.act(o, deterministic=True)) for o in obs])
    np.testing.assert_allclose(output, want_output, rtol=1e-5, atol=1e-5)
    if policy.env.n_actions:
        np.testing.assert_array_equal(action, want_action)
    else:
        np.testing.assert_allclose(action, want_action, rtol=1e-5, atol=1e-6)
        if algo != "sac":  # SAC's tanh keeps it inside; a Gaussian's mean is clipped
            assert (np.abs(action) == policy.env.action_high[0]).any()
    other = agent.load(folder, seed=0)  # another seed's weights give other outputs
    assert not np.allclose(np.stack([other.output(o) for o in obs]), output)


def test_export_agent_refuses_bad_input_before_any_work(tmp_path, capsys):
    folder = _saved(tmp_path / "agent", "gymnax:CartPole-v1", "reinforce")
    for args, says in (
        (["--format", "tflite", "--out", "p.onnx"], "--format 'tflite': allowed: onnx"),
        (["--out", "p.txt"], "write an .onnx file"),
        (["--out", "p.onnx", "--agent-seed", "7"], "seed 7 was not saved"),
    ):
        assert main(["export-agent", str(folder), *args]) == 2
        assert says in capsys.readouterr().err
    assert main(["export-agent", str(tmp_path), "--out", str(tmp_path / "p.onnx")]) == 2
    assert "not a saved agent" in capsys.readouterr().err
    assert not list(tmp_path.glob("*.onnx"))


def test_every_saved_agent_gets_a_model_card(tmp_path):
    yaml = pytest.importorskip("yaml")
    out = tmp_path / "agent"
    args = ["train", "--env", "gymnax:CartPole-v1", "--episodes", "6", "--hidden", "8"]
    args += ["--seeds", "0-1", "--out", str(tmp_path / "run"), "--no-progress"]
    args += ["--save", str(out), "--save-every", "3", "--eval-every", "3", "--eval-episodes", "2"]
    assert main(args) == 0
    import pandas as pd

    m = pd.read_parquet(tmp_path / "run" / "metrics.parquet")
    card = (out / "README.md").read_text()
    _, header, card = card.split("---\n", 2)  # the Hub's YAML model-card metadata first
    meta = yaml.safe_load(header)
    assert meta["library_name"] == "bcrl"
    assert {"gymnax:CartPole-v1", "reinforce-baseline", "order-backward"} <= set(meta["tags"])
    [result] = meta["model-index"][0]["results"]
    assert result["dataset"]["name"] == "gymnax:CartPole-v1"
    [metric] = result["metrics"]
    ev = pd.read_parquet(tmp_path / "run" / "eval.parquet")
    det = ev[(ev["mode"] == "deterministic") & (ev.episode == 6)]
    pooled = ((det["std"] ** 2 + (det["mean"] - det["mean"].mean()) ** 2).mean()) ** 0.5
    assert metric["value"] == f"{det['mean'].mean():.2f} +/- {pooled:.2f}"
    assert metric["name"] == "mean_reward (deterministic evaluation)"
    assert card.lstrip("\n").startswith("# bcrl agent: reinforce-baseline on gymnax:CartPole-v1")
    assert "order `backward`" in card and "lr 0.0001" in card and "6 episodes per seed" in card
    for seed in (0, 1):
        mean = m[m.seed == seed]["return"].mean()
        assert f"| {seed} | 6 | {mean:.1f} |" in card
    ev = pd.read_parquet(tmp_path / "run" / "eval.parquet")
    last = ev[(ev.seed == 0) & (ev.episode == 6)]
    assert len(last) and all(  # the last evaluation, each mode
        f"{r['mode']} {r['mean']:.1f} at episode 6" in card for _, r in last.iterrows()
    )
    assert f'bcrl.load("{out}", seed=0)' in card and "export-agent" in card
    snapshot = (out / "episode_3" / "README.md").read_text()
    assert "3 episodes per seed" in snapshot
    agent.load(out, seed=1)  # the card sits beside the sealed files without disturbing them
