"""A2C: synchronous advantage actor-critic over one episode, trained in curriculum order.

    R_t, boot_t, coef_t = n-step sums of the episode's rewards          (returns.n_step_targets)
    for each chunk of steps, in the order the curriculum gives (t = T-1 .. 0 for backward):
        y_t = R_t + coef_t * V(s_{t+n})     (a constant for the gradient; 0 at a terminal s_T)
        A_t = y_t - V(s_t)
        theta <- step on -sum A_t log pi(a_t | s_t) - c_H H(pi(. | s_t))
        phi   <- step on  sum (y_t - V(s_t))^2 / 2
V is evaluated with the current parameters at every chunk, targets included: with backward
order and per-step updates, V(s_{t+1}) was just trained when y_t is formed, so one sweep
carries the end of the episode back to its start (with forward order it cannot).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp

from bcrl.algos import fused
from bcrl.algos.common import JointRounds, TrainState, UpdateInfo
from bcrl.core.returns import n_step_targets
from bcrl.core.trajectory import Trajectory


class A2C(JointRounds):
    def __init__(self, cfg, spec) -> None:
        super().__init__(cfg, spec)
        # "jax" or "fused", and why auto fell back to jax (None otherwise)
        self.kernel, self.kernel_why = fused.choose(cfg, self)

    def chunk_loss(self, params, obs, actions, boot_obs, r_sum, coef, valid):
        v = self.v(params["value"], obs)
        y = r_sum + coef * jax.lax.stop_gradient(self.v(params["value"], boot_obs))
        adv = jax.lax.stop_gradient(y - v)
        out = self.acting_output(params["policy"], obs)
        logp_a, entropy = self.dist.log_prob(out, actions), self.dist.entropy(out)
        policy_loss = -jnp.sum(jnp.where(valid, adv * logp_a + self.cfg.entropy_coef * entropy, 0))
        value_loss = 0.5 * jnp.sum(jnp.where(valid, (y - v) ** 2, 0.0))
        return policy_loss + value_loss, (policy_loss, value_loss)

    def update(
        self, state: TrainState, traj: Trajectory, episode: jax.Array, key: jax.Array
    ) -> tuple[TrainState, UpdateInfo]:
        """One episode, or N side by side (num_envs): one sweep over all their steps."""
        boot_obs, r_sum, coef = traj.per_episode(self._targets)
        if self.kernel == "fused":  # one episode (num_envs 1): R_t + coef_t V(s_boot) inside
            ones = jnp.ones(self.max_len, jnp.float32)
            return fused.update(self, state, traj, episode, key, r_sum, ones, boot=(boot_obs, coef))
        obs, actions = traj.steps(traj.obs), traj.steps(traj.actions)

        def gather(idx, valid):
            return obs[idx], actions[idx], boot_obs[idx], r_sum[idx], coef[idx], valid

        return self.train_on_episode(state, traj, episode, key, gather)

    def _targets(self, traj: Trajectory) -> tuple:
        """Per step of one episode: the state bootstrapped from, R_t and its coefficient."""
        valid = traj.valid()
        r_sum, boot, coef = n_step_targets(
            traj.rewards, valid, traj.terminated, self.cfg.gamma, self.cfg.n_steps
        )
        # s_0 .. s_T: the episode's states and the one after its last step
        states = (
            jnp.concatenate([traj.obs, jnp.zeros((1, self.obs_dim))])
            .at[traj.length]
            .set(traj.last_obs)
        )
        return states[boot], r_sum, coef
