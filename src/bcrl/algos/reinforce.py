"""REINFORCE and REINFORCE with baseline (the paper's Algorithms 1-4).

    G = discounted returns of the episode (optionally normalized, Equation 1)
    for each chunk of steps, in the order the curriculum gives (t = T-1 .. 0 for backward):
        delta_t = G_t - V(s_t)                 (baseline; plain REINFORCE uses G_t)
        theta  <- Adam step on -sum delta_t * log pi(a_t | s_t)
        phi    <- Adam step on  sum (G_t - V(s_t))^2 / 2
Both networks are re-evaluated with their current parameters at every chunk: this is what
makes the order matter.

Ablations, each a no-op when the episode is one chunk:
    baseline = frozen:          delta_t = G_t - V_{phi_0}(s_t), phi_0 the episode's start
                                (phi still takes its per-step steps on (G_t - V_phi(s_t))^2 / 2)
    gradient_at = episode-start: every step's gradient is taken at (theta_0, phi_0); the
                                steps are applied one after another, so order acts only
                                through the optimizer's state (with SGD, not at all)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from bcrl.algos import fused
from bcrl.algos.common import ActorCritic, TrainState, UpdateInfo
from bcrl.core.returns import discount_weights, discounted_returns, normalize_returns
from bcrl.core.trajectory import Trajectory


class Reinforce(ActorCritic):
    """REINFORCE (algo='reinforce') or REINFORCE with a learned baseline ('reinforce-baseline')."""

    def __init__(self, cfg, spec) -> None:
        super().__init__(cfg, spec)
        # "jax" or "fused", and why auto fell back to jax (None otherwise)
        self.kernel, self.kernel_why = fused.choose(cfg, self)

    @property
    def uses_value(self) -> bool:
        return self.cfg.algo == "reinforce-baseline"

    @property
    def baseline(self) -> bool:
        return self.uses_value

    def chunk_loss(self, params, obs, actions, returns, weights, valid, frozen_v=None):
        """Losses of one optimizer step on a chunk of steps (masked by `valid`); `frozen_v`:
        the episode-start baseline V_{phi_0}(s_t) of the chunk's steps (baseline = frozen)."""
        logp_a = self.dist.log_prob(self.acting_output(params["policy"], obs), actions)
        if self.baseline:
            v = self.v(params["value"], obs)
            delta = returns - v
            advantage = delta if frozen_v is None else returns - frozen_v
            policy_loss = -jnp.sum(weights * jax.lax.stop_gradient(advantage) * logp_a)
            value_loss = 0.5 * jnp.sum(jnp.where(valid, delta**2, 0.0))
        else:
            policy_loss = -jnp.sum(weights * returns * logp_a)
            value_loss = jnp.zeros(())
        return policy_loss + value_loss, (policy_loss, value_loss)

    def returns(self, traj: Trajectory) -> jax.Array:
        valid = traj.valid()
        g = discounted_returns(traj.rewards, valid, self.cfg.gamma)
        return normalize_returns(g, valid) if self.cfg.normalize_returns else g

    def update(
        self, state: TrainState, traj: Trajectory, episode: jax.Array, key: jax.Array
    ) -> tuple[TrainState, UpdateInfo]:
        """Train on one episode: sequential optimizer steps over its chunks, in curriculum order."""
        g = self.returns(traj)
        w_t = discount_weights(self.max_len, self.cfg.gamma, self.cfg.discount_policy_gradient)
        frozen_v = None
        if self.cfg.baseline == "frozen":  # V of the episode's start, for every step at once
            frozen_v = self.v(state.params["value"], traj.obs)
        if self.kernel == "fused":
            return fused.update(self, state, traj, episode, key, g, w_t, frozen_v)

        def gather(idx, valid):
            w = jnp.where(valid, w_t[idx], 0.0)
            own = () if frozen_v is None else (frozen_v[idx],)
            return traj.obs[idx], traj.actions[idx], g[idx], w, valid, *own

        at = state.params if self.cfg.gradient_at == "episode-start" else None
        if not self.cfg.diagnostics:
            return self.train_on_episode(state, traj, episode, key, gather, at)

        def third(idx, valid):
            first = jnp.min(jnp.where(valid, idx, self.max_len))
            return jnp.minimum(3 * first // jnp.maximum(traj.length, 1), 2)

        new, info = self.train_on_episode(state, traj, episode, key, gather, at, third)
        credit = self._credit(state.params, new.params, traj, g)
        return new, info._replace(diagnostics=(*credit, *info.diagnostics))

    def _credit(self, before, after, traj: Trajectory, g: jax.Array) -> tuple:
        """|G_0 - V(s_0)| before and after (NaN without a baseline) and the mean over the
        episode's states of KL(pi_before || pi_after)."""
        if self.baseline:
            err = [
                jnp.abs(g[0] - self.value.apply(p["value"], traj.obs[0])[0])
                for p in (before, after)
            ]
        else:
            err = [jnp.float32(jnp.nan)] * 2
        valid = traj.valid()
        kl = self.dist.kl(
            self.acting_output(before["policy"], traj.obs),
            self.acting_output(after["policy"], traj.obs),
        )
        mean_kl = jnp.sum(jnp.where(valid, kl, 0.0)) / jnp.maximum(valid.sum(), 1)
        return (*err, mean_kl)
