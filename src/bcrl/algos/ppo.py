"""PPO on one episode at a time, its minibatches taken in curriculum order.

    with the parameters that collected the episode:
        log pi_old(a_t | s_t), V_old(s_t), GAE advantages A_t, returns R_t = A_t + V_old(s_t)
        A_t normalized over the episode's steps
    for epoch = 1 .. E:
        for each minibatch (a chunk of the granularity), in the order the curriculum gives:
            forward: t = 0 .. T-1 in consecutive chunks; backward: the latest steps first;
            random: a fresh permutation every epoch (the usual shuffled PPO)
            rho = pi(a_t | s_t) / pi_old(a_t | s_t)
            theta <- step on -sum min(rho A_t, clip(rho, 1 - eps, 1 + eps) A_t) - c_H H
            phi   <- step on  sum (R_t - V(s_t))^2 / 2
The advantages are fixed for the episode, so order acts only through which parameters each
minibatch sees; it is the weakest coupling of the algorithms here, and a fair test of the claim
that backward ordering helps "any" algorithm.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp

from bcrl.algos.common import (
    JointRounds,
    StepStats,
    TrainState,
    UpdateInfo,
    episode_info,
    guard_divergence,
)
from bcrl.core import order as curriculum
from bcrl.core.returns import gae, normalize_returns
from bcrl.core.trajectory import Trajectory


class PPO(JointRounds):
    """Clipped-ratio policy steps and value steps on minibatches, several epochs per episode."""

    def chunk_loss(self, params, obs, actions, logp_old, adv, returns, valid):
        out = self.acting_output(params["policy"], obs)
        logp_a, entropy = self.dist.log_prob(out, actions), self.dist.entropy(out)
        ratio = jnp.exp(logp_a - logp_old)
        eps = self.cfg.clip_eps
        clipped = jnp.minimum(ratio * adv, jnp.clip(ratio, 1.0 - eps, 1.0 + eps) * adv)
        policy_loss = -jnp.sum(jnp.where(valid, clipped + self.cfg.entropy_coef * entropy, 0.0))
        v = self.v(params["value"], obs)
        value_loss = 0.5 * jnp.sum(jnp.where(valid, (returns - v) ** 2, 0.0))
        return policy_loss + value_loss, (policy_loss, value_loss)

    def advantages(self, params, traj: Trajectory):
        """(log pi_old(a_t|s_t), GAE advantages normalized over all the steps, returns) under
        `params`, for one episode or N side by side (num_envs), laid out as `traj.steps`."""
        valid = traj.valid()
        logp_old = self.dist.log_prob(self.acting_output(params["policy"], traj.obs), traj.actions)
        values = self.v(params["value"], traj.obs)
        last = jnp.where(traj.terminated, 0.0, self.v(params["value"], traj.last_obs))
        estimate = partial(gae, gamma=self.cfg.gamma, lam=self.cfg.gae_lambda)
        if traj.length.ndim == 1:
            estimate = jax.vmap(estimate)
        adv = estimate(traj.rewards, values, last, valid)
        returns = jnp.where(valid, adv + values, 0.0)
        return tuple(map(traj.steps, (logp_old, normalize_returns(adv, valid), returns)))

    def update(
        self, state: TrainState, traj: Trajectory, episode: jax.Array, key: jax.Array
    ) -> tuple[TrainState, UpdateInfo]:
        logp_old, adv, returns = self.advantages(state.params, traj)
        obs, actions = traj.steps(traj.obs), traj.steps(traj.actions)

        def gather(idx, valid):
            return obs[idx], actions[idx], logp_old[idx], adv[idx], returns[idx], valid

        def epoch(carry, epoch_key):
            sched = curriculum.schedule(
                self.order, self.granularity, traj.length, self.max_len, episode, epoch_key
            )
            return self.sequential_steps(carry, sched, gather), sched.n_chunks

        carry = (state.params, state.opt_state, StepStats.zero())
        keys = jax.random.split(key, self.cfg.epochs)
        (params, opt_state, stats), n_chunks = jax.lax.scan(epoch, carry, keys)
        new = guard_divergence(state, TrainState(params, opt_state, state.diverged), stats)
        return new, episode_info(stats, n_chunks.sum(), new.diverged)
