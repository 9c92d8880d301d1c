"""A saved agent's policy as an ONNX model, for users outside JAX (onnxruntime, C++, C#,
the browser). The network is traced from its Flax definition by jax2onnx (the `onnx` extra),
not rewritten by hand in ONNX ops: one definition of the network, the converter's tested
op coverage. The model takes `obs` (batch x obs_dim, float32) and gives `output` (what
`Policy.output` gives: logits, a Gaussian's means and log standard deviations, or Q values)
and `action` (the greedy action, as `Policy.act(obs, deterministic=True)` gives it)."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from bcrl.errors import ConfigError
from bcrl.io import files
from bcrl.io.agent import Policy

FORMATS = ("onnx",)


def check_available() -> None:
    """Refuse before any work where the converter is not installed."""
    missing = [m for m in ("jax2onnx", "onnx") if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"`format` onnx needs {' and '.join(missing)}: pip install -e '.[onnx]'")


def to_onnx(policy: Policy):
    """The ONNX ModelProto of one seed's policy (greedy action included)."""
    import jax
    import jax.numpy as jnp
    from jax2onnx import to_onnx as convert

    from bcrl.core.networks import policy_network

    check_available()
    net = policy_network(policy.config, policy.dist)
    params = jax.tree.map(jnp.asarray, policy.params)
    dist = policy.dist

    def act(obs):
        out = net.apply(params, obs)
        return out, dist.env_action(dist.mode(out))

    return convert(
        act,
        [("B", policy.env.obs_dim)],
        model_name=f"bcrl_{policy.config.algo}_{policy.env.id}".replace("-", "_").replace(":", "_"),
        input_names=["obs"],
        output_names=["output", "action"],
    )


def export(policy: Policy, out: str | Path) -> Path:
    """Write `policy` as an ONNX file, whole or not at all."""
    out = Path(out)
    data = to_onnx(policy).SerializeToString()
    files._atomic(out, lambda t: Path(t).write_bytes(data))
    return out
