"""Saved agents: the trained policy of each seed, in Flax's msgpack serialization (not pickle).

Layout of a folder given to `bcrl train --save DIR`:

    DIR/agent.json               {"format": "bcrl-agent/1", "config", "env", "seeds",
                                  "weights": {seed: SHA-256 of its policy.msgpack}, "seal"}
    DIR/seed_<k>/policy.msgpack  flax.serialization.to_bytes of the policy's Flax params

agent.json is sealed (the SHA-256 of its own content, `files.sealed`) and names each seed's
weights by hash: an edited config or a changed, damaged or swapped weights file is refused
on load, not obeyed. Agents saved before sealing load with a one-line warning.
    DIR/episode_<N>/...          with --save-every: the same layout after N episodes

`load(DIR)` returns a `Policy` with `act(obs)`.
"""

from __future__ import annotations

import hashlib
import sys
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import jax
import numpy as np
from flax import serialization

from bcrl import envs
from bcrl.config import MAX_SEED, VALUE_BASED, TrainConfig
from bcrl.core import policies
from bcrl.core.networks import init_mlp, numpy_forward, policy_network
from bcrl.errors import ConfigError
from bcrl.io import files
from bcrl.io.model_card import model_card

FORMAT = "bcrl-agent/1"


def save(
    out: str | Path,
    cfg: TrainConfig,
    spec: envs.EnvSpec,
    policy_params,
    seeds=None,
    *,
    metrics=None,
    evaluations=None,
    episodes: int | None = None,
) -> None:
    """policy_params: Flax params with a leading seed axis, in the order of `seeds` (default:
    cfg.seeds). Seeds of the same config saved into the folder earlier are kept. A model card,
    README.md, goes beside (`io.model_card`): the training run's `metrics` and `evaluations`
    (seed, episode, ...) give what each seed reached; `episodes`: how many it was trained."""

    out = Path(out)
    seeds = list(cfg.seeds if seeds is None else seeds)
    weights = {}
    for i, seed in enumerate(seeds):
        one = jax.tree.map(lambda x, i=i: np.asarray(x[i]), policy_params)
        data = serialization.to_bytes(one)
        files._atomic(
            out / f"seed_{seed}" / "policy.msgpack", lambda t, d=data: Path(t).write_bytes(d)
        )
        weights[str(seed)] = hashlib.sha256(data).hexdigest()
    meta_path = out / "agent.json"
    if meta_path.is_file():
        try:
            old = files.read_json(meta_path)
        except (OSError, ValueError):
            old = None  # damaged: rewritten for the seeds saved now
        if isinstance(old, dict) and old.get("config") == cfg.to_dict():
            seeds = sorted(set(old["seeds"]) | set(seeds))
            weights = {**old.get("weights", {}), **weights}
    meta = {
        "format": FORMAT,
        "config": cfg.to_dict(),
        "env": spec.__dict__,
        "seeds": seeds,
        "weights": weights,
    }
    files.write_json(meta_path, files.sealed(meta))
    card = model_card(out, cfg, spec, seeds, metrics, evaluations, episodes)
    files.write_text(out / "README.md", card)


@dataclass
class Policy:
    """A trained policy. act(obs) samples an action from the policy's distribution;
    deterministic=True takes the most likely one (a Gaussian's mean, clipped to the bounds).
    A DQN agent always acts greedily. obs is one observation or a batch (a leading axis), as
    SB3's `predict` takes them."""

    config: TrainConfig
    env: envs.EnvSpec
    seed: int
    params: dict

    def _rows(self, obs) -> tuple[np.ndarray, bool]:
        """obs as (rows, obs_dim) float32, and whether it was one observation."""
        x = np.asarray(obs, np.float32)
        d = self.env.obs_dim
        if x.shape == (d,):
            return x.reshape(1, d), True
        if x.ndim == 2 and x.shape[1] == d:
            return x, False
        raise ValueError(
            f"obs has shape {tuple(x.shape)}; {self.env.id} takes ({d},) or (batch, {d})"
        )

    def output(self, obs) -> np.ndarray:
        """What the network gives for one observation (or each row of a batch): the action
        distribution's parameters (logits, Gaussian means and log standard deviations) or a Q
        network's action values."""
        x, one = self._rows(obs)
        # the one parameter set seen by every row (numpy_forward's leading axis), not copied
        batched = jax.tree.map(
            lambda p: np.broadcast_to(np.asarray(p), (len(x), *np.shape(p))), self.params
        )
        out = numpy_forward(batched, x, self.config.activation)
        return out[0] if one else out

    @cached_property
    def dist(self):
        return policies.for_env(self.env, self.config.algo)

    def act(self, obs, deterministic: bool = False, rng: np.random.Generator | None = None):
        """An action the env takes: an int (an int32 array for a batch) for discrete actions, a
        clipped float32 array (one row per observation for a batch) for continuous ones. A
        batch draws from `rng` row after row, as as many single calls would."""
        x, one = self._rows(obs)
        z = self.output(x)
        if deterministic or self.config.algo in VALUE_BASED:  # a Q network acts greedily
            a = self.dist.np_mode(z)
        else:
            rng = rng if rng is not None else np.random.default_rng()
            a = self.dist.np_sample([rng] * len(x), z)
        if one:
            return self.dist.np_env_action(a[0])
        return a.astype(np.int32) if self.dist.discrete else self.dist.np_env_action(a)

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's spelling: (action, None), the action as `act` gives it (no recurrent state)."""
        return self.act(observation, deterministic=deterministic), None


def load(path: str | Path, seed: int | None = None, *, trust_unsealed: bool = False) -> Policy:
    """Load the policy of one trained seed (default: the first) from a `--save` folder. An
    agent without a seal (saved before agents were sealed, or its seal removed) cannot be
    verified: refused unless `trust_unsealed`."""
    path = Path(path)
    meta_path = path / "agent.json"
    if not meta_path.is_file():
        raise ConfigError(
            f"{path} is not a saved agent (no agent.json); save one with "
            "`bcrl train ... --save DIR`"
        )
    meta = _read_meta(meta_path, trust_unsealed)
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
    except (KeyError, TypeError, AttributeError) as e:
        raise ConfigError(f"{meta_path}: not a valid agent description ({e})") from None
    for name, low in (("obs_dim", 1), ("n_actions", 0), ("max_steps", 1), ("action_dim", 0)):
        v = getattr(spec, name)
        if isinstance(v, bool) or not isinstance(v, int) or v < low:
            raise ConfigError(f"{meta_path}: env {name} must be an integer >= {low}, got {v!r}")
    try:
        envs.resolve(spec.id)  # only ids bcrl's registry knows: loading never imports a module
    except ConfigError as e:
        if not str(e).startswith("unknown env"):
            raise
        raise ConfigError(
            f"{path} was trained on {spec.id!r}, which this session has not registered (your "
            "own env? register it first, with bcrl.register_env or gymnasium.register)"
        ) from None
    # a Q network has the shape of a categorical policy's (one output per action)
    net = policy_network(cfg, policies.for_env(spec, cfg.algo))
    template = init_mlp(jax.random.PRNGKey(0), net, spec.obs_dim)
    weights_path = path / f"seed_{seed}" / "policy.msgpack"
    try:
        raw = weights_path.read_bytes()
    except OSError as e:
        raise ConfigError(f"{weights_path} is missing or unreadable ({e.strerror})") from None
    want_hash = meta.get("weights", {}).get(str(seed))
    if want_hash is not None:
        if hashlib.sha256(raw).hexdigest() != want_hash:
            raise ConfigError(
                f"{weights_path} does not match its SHA-256 in agent.json: the file was changed, "
                "damaged or mixed up with another seed's"
            )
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


AGENT_FIELDS = {"format", "config", "env", "seeds", "weights", files.SEAL}  # agent.json's


def _read_meta(meta_path: Path, trust_unsealed: bool = False) -> dict:
    """agent.json, verified: a JSON object with a matching seal (an unsealed one only where
    `trust_unsealed`, with a warning), this format, and a non-empty list of seeds."""

    try:
        meta = files.read_json(meta_path)
    except (OSError, ValueError) as e:  # truncated, not JSON, not UTF-8
        raise ConfigError(
            f"{meta_path} is unreadable ({type(e).__name__}): save the agent again"
        ) from None
    if not isinstance(meta, dict):
        raise ConfigError(f"{meta_path} is not an agent description (not a JSON object)")
    problem = files.seal_problem(meta, AGENT_FIELDS)
    if problem == "unsealed" and not trust_unsealed:
        raise ConfigError(
            f"{meta_path} is unsealed (saved before agents were sealed, or its seal removed): "
            "its config and weights cannot be verified; `trust_unsealed` loads it anyway"
        )
    if problem == "unsealed":
        print(
            f"bcrl: warning: {meta_path} predates sealed agents: its config and weights are "
            "not verified",
            file=sys.stderr,
        )
    elif problem is not None:
        raise ConfigError(f"{meta_path} {problem}; refusing to load it")
    if meta.get("format") != FORMAT:
        raise ConfigError(f"{meta_path}: unknown format {meta.get('format')!r}; expected {FORMAT}")
    seeds = meta.get("seeds")
    if (
        not isinstance(seeds, list)
        or not seeds
        or not all(isinstance(s, int) and not isinstance(s, bool) for s in seeds)
        or not all(0 <= s <= MAX_SEED for s in seeds)
    ):
        raise ConfigError(f"{meta_path}: seeds must be a non-empty list of seeds, got {seeds!r}")
    if not isinstance(meta.get("weights", {}), dict):
        raise ConfigError(f"{meta_path}: weights must map seeds to SHA-256 hashes")
    return meta


def starting_policies(cfg: TrainConfig, spec, seeds):
    """The acting network's weights of each seed of the agent in `cfg.init_from`, stacked in
    the order of `seeds` (a verified load); ConfigError where they cannot start this config."""
    if cfg.algo not in TrainConfig.applies("init_from"):
        raise ConfigError(
            f"`init_from` starts a policy network: algo {cfg.algo} is not one of "
            f"{', '.join(TrainConfig.applies('init_from'))}"
        )
    assert cfg.init_from is not None
    loaded = [load(cfg.init_from, seed=int(s)) for s in seeds]
    src = loaded[0]
    same = (src.config.hidden, src.config.activation, src.env.actions_shape(), src.env.obs_dim)
    want = (cfg.hidden, cfg.activation, spec.actions_shape(), spec.obs_dim)
    if same != want or src.config.algo not in TrainConfig.applies("init_from"):
        theirs = f"{src.config.algo} policy of hidden {list(src.config.hidden)}"
        raise ConfigError(
            f"{cfg.init_from} holds a {theirs}, {src.config.activation}, for {src.env.id}; it "
            f"cannot start hidden {list(cfg.hidden)}, {cfg.activation}, on {spec.id}"
        )
    return jax.tree.map(
        lambda *x: jax.numpy.stack([jax.numpy.asarray(v) for v in x]), *[p.params for p in loaded]
    )
