"""MLPs for the policy (logits) and the value function; the paper's default is 2x128."""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

ACTIVATIONS = {"relu": nn.relu, "tanh": nn.tanh}
_NUMPY_ACTIVATIONS = {
    "relu": lambda x: np.maximum(x, 0.0),
    "tanh": np.tanh,
}


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "relu"

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width)(x))
        return nn.Dense(self.out)(x)


def init_mlp(key: jax.Array, module: MLP, in_dim: int):
    return module.init(key, jnp.zeros((in_dim,), jnp.float32))


def numpy_forward(params, x: np.ndarray, activation: str) -> np.ndarray:
    """The same MLP in NumPy on a batch of seeds: params leaves carry a leading seed axis and
    x is (seeds, in_dim). Host rollouts use it: one call per env step for all seeds, no
    dispatch into XLA."""
    if activation not in _NUMPY_ACTIVATIONS:
        raise ValueError(f"no NumPy forward for activation {activation!r}")
    act = _NUMPY_ACTIVATIONS[activation]
    layers = params["params"]
    n = len(layers)
    h = x[:, None, :]
    for i in range(n):
        layer = layers[f"Dense_{i}"]
        h = h @ layer["kernel"] + layer["bias"][:, None, :]
        if i < n - 1:
            h = act(h)
    return h[:, 0, :]
