"""Evaluation during training (`eval_every`, `eval_episodes`): every N training episodes, each
seed's current policy plays M episodes with the sampled policy and M with the deterministic
one (the argmax action, or the Gaussian's mean; a Q-network acts greedily in both modes, as
`bcrl evaluate` does).

The evaluation episodes are fixed: episode j starts from the same state and draws the same
random numbers at every evaluation point, for every seed and every order (common random
numbers, so two curves differ by their policies only). Their streams are never a training
seed's: gymnax keys come from `fold_in(PRNGKey(EVAL_STREAM), j)` (training keys are `split`
children of the seed's key); Gymnasium envs are reset with seed `EVAL_ENV_SEED - j` (training
envs with the training seed; a training seed that large would share a start state). Nothing
here touches the training state or its random numbers, so a run trains the same with
evaluation on or off.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
import pandas as pd

from bcrl import envs
from bcrl.config import EVAL_MODES, VALUE_BASED
from bcrl.envs.rollout import GymnasiumRollout, gymnax_rollout

EVAL_STREAM = 0x5EED_E7A1
EVAL_ENV_SEED = 2**31 - 1
COLUMNS = ("seed", "episode", "mode", "mean", "std", "min", "max", "length")
_DTYPES = ("int64", "int64", "object", "float64", "float64", "float64", "float64", "float64")


def _rows(seeds, episode: int, mode: str, returns: np.ndarray, lengths: np.ndarray) -> list:
    """returns, lengths: (seeds, M)."""
    return [
        {
            "seed": int(s),
            "episode": int(episode),
            "mode": mode,
            "mean": float(returns[j].mean()),
            "std": float(returns[j].std()),
            "min": float(returns[j].min()),
            "max": float(returns[j].max()),
            "length": float(lengths[j].mean()),
        }
        for j, s in enumerate(seeds)
    ]


@partial(jax.jit, static_argnums=(0, 1, 2, 3))
def _gymnax_eval(algo, env_bundle, n_episodes: int, deterministic: bool, policy_params):
    """(seeds, M) returns and lengths, all M episodes of all seeds in one compiled call."""
    spec = env_bundle.spec
    keys = jax.vmap(lambda j: jax.random.fold_in(jax.random.PRNGKey(EVAL_STREAM), j))(
        jnp.arange(n_episodes)
    )

    def episode(params, key):
        traj = gymnax_rollout(
            env_bundle.env,
            env_bundle.params,
            algo.acting_output,
            algo.dist,
            params,
            key,
            spec.max_steps,
            spec.obs_dim,
            None,
            deterministic,
        )
        return traj.rewards.sum(), traj.length

    per_seed = jax.vmap(lambda p: jax.vmap(lambda k: episode(p, k))(keys))
    return per_seed(policy_params)


class Evaluator:
    """Evaluates a batch's policies; `rows` collects what it measured (checkpointed with the
    batch, so a resumed run keeps its earlier evaluations)."""

    def __init__(self, cfg, spec, algo, bundle=None):
        self.cfg, self.spec, self.algo, self.bundle = cfg, spec, algo, bundle
        self.every = cfg.eval_every
        self.rows: list[dict] = []

    def due(self, done: int) -> bool:
        return done % self.every == 0

    def __call__(self, seeds, done: int, policy_params) -> list[dict]:
        """policy_params: batched (leading axis), the first len(seeds) being `seeds`' (a
        batch may hold a discarded copy, evaluated alongside so the numbers do not depend on
        the batch size). Returns the new rows."""
        greedy = self.cfg.algo in VALUE_BASED
        new = []
        for mode in EVAL_MODES:
            det = mode == "deterministic" or greedy
            if self.spec.backend == "gymnax":
                m = self.cfg.eval_episodes
                r, n = _gymnax_eval(self.algo, self.bundle, m, det, policy_params)
                r, n = np.asarray(r), np.asarray(n)
            else:
                r, n = self._gymnasium(policy_params, det)
            new += _rows(seeds, done, mode, r[: len(seeds)], n[: len(seeds)])
        self.rows += new
        return new

    def _gymnasium(self, policy_params, deterministic):
        params = jax.tree.map(np.asarray, policy_params)
        b, m = len(jax.tree.leaves(params)[0]), self.cfg.eval_episodes
        returns, lengths = np.zeros((b, m)), np.zeros((b, m))
        for j in range(m):  # episode j: the same env seed and action stream for every seed
            play = GymnasiumRollout(
                envs.host_source(self.spec),
                [EVAL_ENV_SEED - j] * b,
                self.spec.max_steps,
                self.spec.obs_dim,
                self.cfg.activation,
                self.algo.dist,
            )
            try:
                traj = play.collect(params, deterministic=deterministic)
            finally:
                play.close()
            returns[:, j], lengths[:, j] = traj.rewards.sum(1), traj.length
        return returns, lengths

    def frame(self, ends: dict[int, int]) -> pd.DataFrame:
        """The rows as a table; a seed's rows after its last trained episode (a diverged
        seed's) are dropped."""
        rows = [r for r in self.rows if r["episode"] <= ends.get(r["seed"], -1)]
        return pd.DataFrame(rows, columns=list(COLUMNS)).astype(
            dict(zip(COLUMNS, _DTYPES, strict=True))
        )
