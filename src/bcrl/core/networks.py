"""MLPs for the policy (the parameters of its action distribution, `bcrl.core.policies`) and the
value function; the paper's default is 2x128."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

ACTIVATIONS = {"relu": nn.relu, "tanh": nn.tanh}
_NUMPY_ACTIVATIONS: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "relu": lambda x: np.maximum(x, 0.0),
    "tanh": np.tanh,
}


class MLP(nn.Module):
    hidden: Sequence[int]
    out: int
    activation: str = "relu"
    # a Gaussian policy's log standard deviations: parameters independent of the state,
    # appended to the output (initially 0, a standard deviation of 1)
    log_std_dims: int = 0

    @nn.compact
    def __call__(self, x):
        act = ACTIVATIONS[self.activation]
        for width in self.hidden:
            x = act(nn.Dense(width)(x))
        y = nn.Dense(self.out)(x)
        if self.log_std_dims:
            log_std = self.param("log_std", nn.initializers.zeros, (self.log_std_dims,))
            y = jnp.concatenate([y, jnp.broadcast_to(log_std, y.shape[:-1] + log_std.shape)], -1)
        return y


def policy_network(cfg, dist) -> MLP:
    """The policy MLP of a config for an action distribution (`bcrl.core.policies`)."""
    return MLP(tuple(cfg.hidden), dist.out_dim, cfg.activation, dist.appended_log_std)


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
    n = sum(name.startswith("Dense_") for name in layers)
    h = x[:, None, :]
    for i in range(n):
        layer = layers[f"Dense_{i}"]
        h = h @ layer["kernel"] + layer["bias"][:, None, :]
        if i < n - 1:
            h = act(h)
    h = h[:, 0, :]
    if "log_std" in layers:
        h = np.concatenate([h, np.broadcast_to(layers["log_std"], h.shape)], axis=1)
    return h
