"""Soft actor-critic (algo 'sac', continuous actions; Haarnoja et al. 2018, with the learned
temperature of their follow-up), as CleanRL's `sac_continuous_action.py` and Stable-Baselines3
build it: twin Q networks with Polyak-averaged targets, a tanh-squashed Gaussian policy
(`bcrl.core.policies.TanhGaussian`), the temperature alpha tuned toward an entropy of
-(action dimensions).

Replay is where the curriculum enters. Each episode played is stored in a memory of whole
episodes (`bcrl.algos.replay`); once `warmup_episodes` are stored:

    order forward, backward (or any curriculum order but random): replay_ratio times, pick
        one stored episode uniformly and train on its chunks of K transitions (K: the
        granularity) in curriculum order; backward takes the episode's last K transitions
        first, as DQN-EBU's sweep does
    order random: ceil(replay_ratio T / K) minibatches of K transitions drawn uniformly over
        the whole memory, the usual SAC replay and the control (T: the episode just played;
        as many transitions as the sweeps). Unlike the other algorithms' random order, this is
        not a permutation of one episode: the issue asking for SAC (#15) names uniform replay
        as the control.

Each minibatch is one step of each optimizer, in this order (the critic first, then the actor
against the critic just updated, as CleanRL does):

    critic:  y = r + gamma alive (min_i Q~_i(s', a') - alpha log pi(a'|s')),  a' ~ pi(.|s')
             L_Q = mean (Q_1(s, a) - y)^2 + mean (Q_2(s, a) - y)^2
    actor:   L_pi = mean alpha log pi(a~|s) - min_i Q_i(s, a~),  a~ ~ pi(.|s) reparameterized
    alpha:   L_alpha = -mean log(alpha) (log pi(a~|s) + target entropy)
    targets: Q~ <- tau Q + (1 - tau) Q~

(alive: s' is not its episode's terminal state; a time limit still bootstraps.) The policy
network and alpha use --lr, the Q networks --value-lr (default --lr). Reported per episode:
policy_loss = L_pi and value_loss = L_Q (means over the optimizer steps, each before its step)
and their gradient norms.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax

from bcrl.algos import replay
from bcrl.algos.common import (
    StepStats,
    make_optimizer,
)
from bcrl.core import order as curriculum
from bcrl.core.networks import MLP, init_mlp, policy_network
from bcrl.core.policies import TanhGaussian
from bcrl.core.trajectory import Trajectory
from bcrl.errors import ConfigError


class SACState(NamedTuple):
    # {"policy": ..., "q": twin Q networks stacked on a leading axis of 2, "alpha": {"log_alpha"}}
    params: dict
    opt_state: dict
    diverged: jax.Array
    target: dict  # the target Q networks (stacked like params["q"])
    memory: Trajectory  # leaves with a leading axis of buffer_episodes
    stored: jax.Array  # () int32: episodes stored so far
    steps: jax.Array  # () int32: minibatches trained on so far


class SAC(replay.ReplayAlgorithm):
    acting = "policy"

    def __init__(self, cfg, spec) -> None:
        super().__init__(cfg, spec)
        if not isinstance(self.dist, TanhGaussian):
            raise ConfigError(
                f"`algo` sac needs continuous (Box) actions; {spec.id} has {spec.n_actions} "
                "discrete ones (use dqn, dqn-ebu or a policy-gradient algorithm)"
            )
        self.squashed: TanhGaussian = self.dist
        self.policy = policy_network(cfg, self.dist)
        self.q = MLP(tuple(cfg.hidden), 1, cfg.activation)
        self.optimizers = {
            "policy": make_optimizer(cfg, cfg.lr),
            "q": make_optimizer(cfg, cfg.value_rate),
            "alpha": make_optimizer(cfg, cfg.lr),
        }
        self.minibatch_size = self.granularity.steps_per_update or spec.max_steps
        self.uniform = self.order.shuffles  # random order: the usual uniform replay
        self.target_entropy = -float(self.squashed.dim)

    def init(self, key: jax.Array) -> SACState:
        k_pi, k_q = jax.random.split(key)
        q_in = self.obs_dim + self.squashed.dim
        twin = jax.vmap(lambda k: init_mlp(k, self.q, q_in))(jax.random.split(k_q))
        params = {
            "policy": init_mlp(k_pi, self.policy, self.obs_dim),
            "q": twin,
            "alpha": {"log_alpha": jnp.zeros(())},  # alpha = 1 at the start, as CleanRL's
        }
        memory = replay.empty_memory(
            self.cfg.buffer_episodes, self.max_len, self.obs_dim, self.dist
        )
        return SACState(
            params,
            {k: self.optimizers[k].init(p) for k, p in params.items()},
            jnp.bool_(False),
            jax.tree.map(jnp.copy, twin),
            memory,
            jnp.int32(0),
            jnp.int32(0),
        )

    def acting_output(self, policy_params, obs) -> jax.Array:
        out: jax.Array = self.policy.apply(policy_params, obs)  # type: ignore[assignment]
        return out

    def q_values(self, twin_params, obs, actions) -> jax.Array:
        """(2, batch) values of both Q networks."""
        x = jnp.concatenate([obs, actions], axis=-1)

        def one(p) -> jax.Array:
            q: jax.Array = self.q.apply(p, x)  # type: ignore[assignment]
            return q[..., 0]

        return jax.vmap(one)(twin_params)

    def _apply(self, name, params, opt_state, grads):
        params, opt_state = dict(params), dict(opt_state)
        upd, opt_state[name] = self.optimizers[name].update(grads, opt_state[name], params[name])
        params[name] = optax.apply_updates(params[name], upd)
        return params, opt_state

    def _step(self, carry, b: replay.Transitions, valid, key):
        """One minibatch: one step of the critic, the actor and alpha, then the targets."""
        state, stats = carry
        k_next, k_pi = jax.random.split(key)
        count = jnp.maximum(valid.sum(), 1).astype(jnp.float32)

        def mean(x):
            return jnp.sum(jnp.where(valid, x, 0.0)) / count

        p = state.params
        alpha = jnp.exp(p["alpha"]["log_alpha"])
        out_next = self.acting_output(p["policy"], b.next_obs)
        a_next, logp_next = self.squashed.sample_with_log_prob(k_next, out_next)
        soft_next = self.q_values(state.target, b.next_obs, a_next).min(0) - alpha * logp_next
        y = jax.lax.stop_gradient(b.rewards + self.cfg.gamma * jnp.where(b.alive, soft_next, 0.0))

        def critic_loss(q_params):
            q = self.q_values(q_params, b.obs, b.actions)
            return mean((q[0] - y) ** 2) + mean((q[1] - y) ** 2)

        loss_q, g_q = jax.value_and_grad(critic_loss)(p["q"])
        params, opt_state = self._apply("q", p, state.opt_state, g_q)

        def actor_loss(policy_params):
            out = self.acting_output(policy_params, b.obs)
            a, logp = self.squashed.sample_with_log_prob(k_pi, out)
            q = self.q_values(params["q"], b.obs, a).min(0)
            return mean(alpha * logp - q), logp

        (loss_pi, logp), g_pi = jax.value_and_grad(actor_loss, has_aux=True)(params["policy"])
        params, opt_state = self._apply("policy", params, opt_state, g_pi)

        gap = jax.lax.stop_gradient(logp + self.target_entropy)
        g_alpha = jax.grad(lambda a: -mean(a["log_alpha"] * gap))(params["alpha"])
        params, opt_state = self._apply("alpha", params, opt_state, g_alpha)

        tau = self.cfg.tau
        target = jax.tree.map(lambda t, q: (1.0 - tau) * t + tau * q, state.target, params["q"])
        state = state._replace(
            params=params, opt_state=opt_state, target=target, steps=state.steps + 1
        )
        norms = optax.tree.norm(g_pi), optax.tree.norm(g_q)
        return state, stats.add(StepStats(loss_pi, loss_q, *norms))

    def _sweep(self, state, key, episode, ready):
        """One stored episode, its chunks in curriculum order."""
        k_pick, k_order, k_noise = jax.random.split(key, 3)
        ep = replay.pick(state.memory, state.stored, k_pick)
        transitions = replay.episode_transitions(ep)
        sched = curriculum.schedule(
            self.order, self.granularity, ep.length, self.max_len, episode, k_order
        )
        sched = sched._replace(n_chunks=jnp.where(ready, sched.n_chunks, 0))

        def step(carry, idx, ok):
            batch = jax.tree.map(lambda x: x[idx], transitions)
            return self._step(carry, batch, ok, jax.random.fold_in(k_noise, carry[0].steps))

        carry = curriculum.apply_sequentially(step, (state, StepStats.zero()), sched)
        return carry, sched.n_chunks

    def _uniform_replay(self, state, key, n_updates):
        k_batch, k_noise = jax.random.split(key)
        k = self.minibatch_size

        def step(u, carry):
            batch = replay.uniform(carry[0].memory, jax.random.fold_in(k_batch, u), k)
            return self._step(carry, batch, jnp.ones(k, bool), jax.random.fold_in(k_noise, u))

        carry = jax.lax.fori_loop(0, n_updates, step, (state, StepStats.zero()))
        return carry, n_updates
