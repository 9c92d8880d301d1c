"""Saved agents: the trained policy of each seed, in Flax's msgpack serialization (not pickle).

Layout of a folder given to `bcrl train --save DIR`:

    DIR/agent.json               {"format": "bcrl-agent/1", "config", "env", "seeds"}
    DIR/seed_<k>/policy.msgpack  flax.serialization.to_bytes of the policy's Flax params
    DIR/episode_<N>/...          with --save-every: the same layout after N episodes

`load(DIR)` returns a `Policy` with `act(obs)`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from bcrl import envs
from bcrl.config import VALUE_BASED, TrainConfig
from bcrl.core import policies
from bcrl.core.networks import init_mlp, numpy_forward, policy_network
from bcrl.errors import ConfigError
from bcrl.io import store

FORMAT = "bcrl-agent/1"


def save(out: str | Path, cfg: TrainConfig, spec: envs.EnvSpec, policy_params, seeds=None) -> None:
    """policy_params: Flax params with a leading seed axis, in the order of `seeds` (default:
    cfg.seeds). Seeds of the same config saved into the folder earlier are kept."""
    out = Path(out)
    seeds = list(cfg.seeds if seeds is None else seeds)
    for i, seed in enumerate(seeds):
        one = jax.tree.map(lambda x, i=i: np.asarray(x[i]), policy_params)
        data = serialization.to_bytes(one)
        store._atomic(
            out / f"seed_{seed}" / "policy.msgpack", lambda t, d=data: Path(t).write_bytes(d)
        )
    meta_path = out / "agent.json"
    if meta_path.is_file():
        old = store.read_json(meta_path)
        if old.get("config") == cfg.to_dict():
            seeds = sorted(set(old["seeds"]) | set(seeds))
    meta = {"format": FORMAT, "config": cfg.to_dict(), "env": spec.__dict__, "seeds": seeds}
    store.write_json(meta_path, meta)


@dataclass
class Policy:
    """A trained policy. act(obs) samples an action from the policy's distribution;
    deterministic=True takes the most likely one (a Gaussian's mean, clipped to the bounds).
    A DQN agent always acts greedily."""

    config: TrainConfig
    env: envs.EnvSpec
    seed: int
    params: dict

    def output(self, obs) -> np.ndarray:
        """What the network gives for one observation: the action distribution's parameters
        (logits, Gaussian means and log standard deviations) or a Q network's action values."""
        x = np.asarray(obs, np.float32).reshape(1, -1)
        batched = jax.tree.map(lambda p: np.asarray(p)[None], self.params)
        return numpy_forward(batched, x, self.config.activation)[0]

    def logits(self, obs) -> np.ndarray:
        """The old name of `output` (which is not always logits)."""
        import warnings

        warnings.warn("Policy.logits is now Policy.output", DeprecationWarning, 2)
        return self.output(obs)

    @cached_property
    def dist(self):
        return policies.for_env(self.env, self.config.algo)

    def act(self, obs, deterministic: bool = False, rng: np.random.Generator | None = None):
        """An action the env takes: an int for discrete actions, a clipped float32 array for
        continuous ones."""
        z = self.output(obs)[None]
        if deterministic or self.config.algo in VALUE_BASED:  # a Q network acts greedily
            a = self.dist.np_mode(z)[0]
        else:
            rng = rng if rng is not None else np.random.default_rng()
            a = self.dist.np_sample([rng], z)[0]
        return self.dist.np_env_action(a)


def load(path: str | Path, seed: int | None = None) -> Policy:
    """Load the policy of one trained seed (default: the first) from a `--save` folder."""
    path = Path(path)
    meta_path = path / "agent.json"
    if not meta_path.is_file():
        raise ConfigError(
            f"{path} is not a saved agent (no agent.json); save one with "
            "`bcrl train ... --save DIR`"
        )
    meta = store.read_json(meta_path)
    if meta.get("format") != FORMAT:
        raise ConfigError(f"{meta_path}: unknown format {meta.get('format')!r}; expected {FORMAT}")
    seeds = meta["seeds"]
    seed = seeds[0] if seed is None else seed
    if seed not in seeds:
        raise ConfigError(
            f"seed {seed} was not saved in {path}; saved seeds: {', '.join(map(str, seeds))}"
        )
    try:
        cfg = TrainConfig.from_dict(meta["config"])
        fields: dict[str, Any] = {
            k: tuple(v) if isinstance(v, list) else v for k, v in meta["env"].items()
        }
        spec = envs.EnvSpec(**fields)
    except (KeyError, TypeError) as e:
        raise ConfigError(f"{meta_path}: not a valid agent description ({e})") from None
    envs.resolve(spec.id)  # only ids bcrl's registry knows: loading never imports a module
    # a Q network has the shape of a categorical policy's (one output per action)
    net = policy_network(cfg, policies.for_env(spec, cfg.algo))
    template = init_mlp(jax.random.PRNGKey(0), net, spec.obs_dim)
    raw = (path / f"seed_{seed}" / "policy.msgpack").read_bytes()
    try:
        params = serialization.from_bytes(jax.tree.map(np.asarray, template), raw)
    except Exception as e:  # noqa: BLE001 - msgpack or structure errors: a damaged file
        raise ConfigError(
            f"{path}/seed_{seed}/policy.msgpack is damaged ({type(e).__name__})"
        ) from None
    want = jax.tree.map(np.shape, template)
    got = jax.tree.map(np.shape, params)
    if jax.tree.structure(want) != jax.tree.structure(got) or want != got:  # type: ignore[operator]
        raise ConfigError(
            f"{path}/seed_{seed}/policy.msgpack does not fit the network agent.json describes "
            f"(hidden {list(cfg.hidden)}, {spec.obs_dim} inputs): the file was changed or mixed up"
        )
    return Policy(cfg, spec, seed, params)
