"""DQN with uniform replay (algo 'dqn', the control) and with the episodic backward update of
Lee et al., NeurIPS 2019 (algo 'dqn-ebu').

After each episode it is stored in a replay memory of whole episodes; then, once
`warmup_episodes` are stored:

    dqn-ebu:  replay_ratio times: sample one stored episode; with the target network Q~
              at s_1 .. s_T:
                  y_{T-1} = r_{T-1} + gamma max_a Q~(s_T, a)      (0 bootstrap if terminal)
                  for k = T-2 .. 0:
                      Q~(s_{k+1}, a_{k+1}) <- beta y_{k+1} + (1 - beta) Q~(s_{k+1}, a_{k+1})
                      y_k = r_k + gamma max_a Q~(s_{k+1}, a)
              then one optimizer step per chunk of (s_t, a_t, y_t), in curriculum order
              (backward: the episode's last transitions first, as in the paper)
    dqn:      ceil(replay_ratio T / B) optimizer steps (T: the episode just played; B: the
              chunk size), each on B transitions drawn uniformly from the memory,
              y = r + gamma max_a Q~(s', a)

Loss: Huber(y - Q(s, a)). Q~ is copied from Q every `target_every` optimizer steps. Acting is
epsilon-greedy on Q, epsilon linear from epsilon_start to epsilon_end over epsilon_episodes.
The Q network is params["q"] (`acting`: it is what acts and what `--save` keeps); its TD loss
is reported as policy_loss, its gradient norm as policy_grad_norm.
"""

from __future__ import annotations

from typing import NamedTuple, cast

import jax
import jax.numpy as jnp
import optax

from bcrl.algos import replay
from bcrl.algos.common import (
    StepStats,
    apply_gradients,
    make_optimizer,
)
from bcrl.algos.replay import next_states
from bcrl.core import order as curriculum
from bcrl.core.networks import MLP, init_mlp
from bcrl.core.trajectory import Trajectory
from bcrl.errors import ConfigError


class DQNState(NamedTuple):
    params: dict  # {"q": Q network}
    opt_state: dict
    diverged: jax.Array
    target: dict  # target network parameters
    memory: Trajectory  # leaves with a leading axis of buffer_episodes
    stored: jax.Array  # () int32: episodes stored so far (the ring's write position)
    steps: jax.Array  # () int32: optimizer steps so far


def ebu_targets(q_next: jax.Array, traj: Trajectory, gamma: float, beta: float) -> jax.Array:
    """The episodic backward update's targets y_t for t < T (0 beyond); q_next[t] = Q~(s_{t+1})."""
    valid = traj.valid()
    length = traj.length
    t_all = jnp.arange(q_next.shape[0])
    next_action = jnp.concatenate([traj.actions[1:], traj.actions[:1]])

    def back(y_next, x):
        t, q, r, a_next = x
        last = t == length - 1
        diffused = q.at[a_next].set(beta * y_next + (1.0 - beta) * q[a_next])
        boot = jnp.where(last, jnp.where(traj.terminated, 0.0, q.max()), diffused.max())
        y = jnp.where(t < length, r + gamma * boot, 0.0)
        return y, y

    _, y = jax.lax.scan(
        back, jnp.zeros(()), (t_all, q_next, traj.rewards, next_action), reverse=True
    )
    return jnp.where(valid, y, 0.0)


class DQN(replay.ReplayAlgorithm):
    acting = "q"

    def __init__(self, cfg, spec):
        super().__init__(cfg, spec)
        if not self.dist.discrete:
            raise ConfigError(
                f"`algo` {cfg.algo} needs discrete actions; {spec.id} has {spec.action_dim} "
                "continuous ones (use reinforce, reinforce-baseline, a2c or ppo)"
            )
        self.uniform = cfg.algo == "dqn"  # dqn-ebu sweeps stored episodes
        self.q = MLP(tuple(cfg.hidden), spec.n_actions, cfg.activation)
        self.optimizers = {"q": make_optimizer(cfg, cfg.lr)}
        self.minibatch_size = self.granularity.steps_per_update or spec.max_steps

    def init(self, key: jax.Array) -> DQNState:
        params = {"q": init_mlp(key, self.q, self.obs_dim)}
        memory = replay.empty_memory(
            self.cfg.buffer_episodes, self.max_len, self.obs_dim, self.dist
        )
        opt_state = {"q": self.optimizers["q"].init(params["q"])}
        return DQNState(
            params,
            opt_state,
            jnp.bool_(False),
            jax.tree.map(jnp.copy, params["q"]),  # its own buffers (donation)
            memory,
            jnp.int32(0),
            jnp.int32(0),
        )

    def acting_output(self, q_params, obs):
        return self._q(q_params, obs)  # action values; acting is epsilon-greedy

    def _q(self, q_params, obs) -> jax.Array:
        return cast(jax.Array, self.q.apply(q_params, obs))

    def epsilon(self, episode):
        c = self.cfg
        frac = jnp.minimum(episode / c.epsilon_episodes, 1.0)
        return c.epsilon_start + frac * (c.epsilon_end - c.epsilon_start)

    def td_loss(self, q_params, obs, actions, targets, valid):
        q = jnp.take_along_axis(self._q(q_params, obs), actions[:, None], axis=-1)[:, 0]
        return jnp.sum(jnp.where(valid, optax.huber_loss(q, targets), 0.0))

    def _step(self, carry, obs, actions, targets, valid):
        """One optimizer step on a minibatch; the target network follows every target_every."""
        state, stats = carry
        loss, grads = jax.value_and_grad(self.td_loss)(
            state.params["q"], obs, actions, targets, valid
        )
        params, opt_state, norms = apply_gradients(
            self.optimizers, state.params, state.opt_state, {"q": grads}, names=("q",)
        )
        steps = state.steps + 1
        copy = steps % self.cfg.target_every == 0
        target = jax.tree.map(lambda p, t: jnp.where(copy, p, t), params["q"], state.target)
        state = state._replace(params=params, opt_state=opt_state, target=target, steps=steps)
        zero = jnp.zeros((), jnp.float32)
        return state, stats.add(StepStats(loss, zero, norms[0], zero))

    def _sweep(self, state, key, episode, ready):
        """dqn-ebu: EBU targets of one sampled episode, then its chunks in curriculum order."""
        k_pick, k_order = jax.random.split(key)
        ep = replay.pick(state.memory, state.stored, k_pick)
        q_next = self._q(state.target, next_states(ep))
        y = ebu_targets(q_next, ep, self.cfg.gamma, self.cfg.ebu_beta)
        sched = curriculum.schedule(
            self.order, self.granularity, ep.length, self.max_len, episode, k_order
        )
        sched = sched._replace(n_chunks=jnp.where(ready, sched.n_chunks, 0))

        def step(carry, idx, ok):
            return self._step(carry, ep.obs[idx], ep.actions[idx], y[idx], ok)

        carry = curriculum.apply_sequentially(step, (state, StepStats.zero()), sched)
        return carry, sched.n_chunks

    def _uniform_replay(self, state, key, n_updates):
        """dqn: n_updates steps on minibatches drawn uniformly over the stored transitions."""

        def step(u, carry):
            b = replay.uniform(carry[0].memory, jax.random.fold_in(key, u), self.minibatch_size)
            q_next = self._q(carry[0].target, b.next_obs).max(axis=-1)
            y = b.rewards + self.cfg.gamma * jnp.where(b.alive, q_next, 0.0)
            return self._step(carry, b.obs, b.actions, y, jnp.ones(self.minibatch_size, bool))

        carry = jax.lax.fori_loop(0, n_updates, step, (state, StepStats.zero()))
        return carry, n_updates
