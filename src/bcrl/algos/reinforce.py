"""REINFORCE and REINFORCE with baseline (the paper's Algorithms 1-4).

    G = discounted returns of the episode (optionally normalized, Equation 1)
    for each chunk of steps, in the order the curriculum gives (t = T-1 .. 0 for backward):
        delta_t = G_t - V(s_t)                 (baseline; plain REINFORCE uses G_t)
        theta  <- Adam step on -sum delta_t * log pi(a_t | s_t)
        phi    <- Adam step on  sum (G_t - V(s_t))^2 / 2
Both networks are re-evaluated with their current parameters at every chunk: this is what
makes the order matter.

Ablations (#13), each a no-op when the episode is one chunk:
    baseline = frozen:          delta_t = G_t - V_{phi_0}(s_t), phi_0 the episode's start
                                (phi still takes its per-step steps on (G_t - V_phi(s_t))^2 / 2)
    gradient_at = episode-start: every step's gradient is taken at (theta_0, phi_0); the
                                steps are applied one after another, so order acts only
                                through the optimizer's state (with SGD, not at all)
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from bcrl import order as curriculum
from bcrl.algos.common import (
    Algorithm,
    TrainState,
    UpdateInfo,
    by_third,
    episode_info,
    guard_divergence,
    make_optimizer,
)
from bcrl.config import TrainConfig
from bcrl.envs import EnvSpec
from bcrl.networks import MLP, init_mlp, policy_network
from bcrl.returns import discount_weights, discounted_returns, normalize_returns
from bcrl.trajectory import Trajectory


class Reinforce(Algorithm):
    """REINFORCE (algo='reinforce') or REINFORCE with a learned baseline ('reinforce-baseline')."""

    def __init__(self, cfg: TrainConfig, spec: EnvSpec):
        super().__init__(cfg, spec)
        self.baseline = cfg.algo == "reinforce-baseline"
        self.policy = policy_network(cfg, self.dist)
        self.value = MLP(tuple(cfg.hidden), 1, cfg.activation)
        self.optimizers = {"policy": make_optimizer(cfg, cfg.lr)}
        if self.baseline:
            self.optimizers["value"] = make_optimizer(cfg, cfg.critic_lr)

    def init(self, key: jax.Array) -> TrainState:
        k_pi, k_v = jax.random.split(key)
        params = {"policy": init_mlp(k_pi, self.policy, self.obs_dim)}
        if self.baseline:
            params["value"] = init_mlp(k_v, self.value, self.obs_dim)
        opt_state = {k: self.optimizers[k].init(p) for k, p in params.items()}
        return TrainState(params, opt_state, jnp.bool_(False))

    def logits(self, policy_params, obs: jax.Array) -> jax.Array:
        return self.policy.apply(policy_params, obs)

    def chunk_loss(self, params, obs, actions, returns, weights, valid, frozen_v=None):
        """Losses of one optimizer step on a chunk of steps (masked by `valid`); `frozen_v`:
        the episode-start baseline V_{phi_0}(s_t) of the chunk's steps (baseline = frozen)."""
        logp_a = self.dist.log_prob(self.logits(params["policy"], obs), actions)
        if self.baseline:
            v = self.value.apply(params["value"], obs)[:, 0]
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
        sched = curriculum.schedule(
            self.order, self.granularity, traj.length, self.max_len, episode, key
        )

        frozen_v = None
        if self.cfg.baseline == "frozen":  # V of the episode's start, for every step at once
            frozen_v = self.value.apply(state.params["value"], traj.obs)[:, 0]

        def gather(idx, valid):
            w = jnp.where(valid, w_t[idx], 0.0)
            own = () if frozen_v is None else (frozen_v[idx],)
            return traj.obs[idx], traj.actions[idx], g[idx], w, valid, *own

        at = state.params if self.cfg.gradient_at == "episode-start" else None
        if not self.cfg.diagnostics:
            carry = (state.params, state.opt_state, jnp.zeros(4))
            params, opt_state, loss_sum = self.sequential_steps(carry, sched, gather, at)
            new = guard_divergence(state, TrainState(params, opt_state, state.diverged), loss_sum)
            return new, episode_info(loss_sum, sched.n_chunks, new.diverged)

        def third(idx, valid):
            first = jnp.min(jnp.where(valid, idx, self.max_len))
            return jnp.minimum(3 * first // jnp.maximum(traj.length, 1), 2)

        carry = (state.params, state.opt_state, jnp.zeros(4), jnp.zeros((3, 3)))
        params, opt_state, loss_sum, per_third = self.sequential_steps(
            carry, sched, gather, at, third
        )
        new = guard_divergence(state, TrainState(params, opt_state, state.diverged), loss_sum)
        info = episode_info(loss_sum, sched.n_chunks, new.diverged)
        diag = (*self._credit(state.params, new.params, traj, g), *by_third(per_third))
        return new, info._replace(diagnostics=diag)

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
            self.logits(before["policy"], traj.obs), self.logits(after["policy"], traj.obs)
        )
        mean_kl = jnp.sum(jnp.where(valid, kl, 0.0)) / jnp.maximum(valid.sum(), 1)
        return (*err, mean_kl)
