"""Collect one episode per seed with the current policy.

gymnax: a compiled `while_loop` over the env's own step function, ending at the true episode
end (no wasted steps after `done`; gymnax's auto-reset is bypassed by calling `step_env`).
Gymnasium: a host loop over one env per seed; the policy runs in NumPy for all seeds at once, so
an env step costs no dispatch into XLA.

Actions: sampled from the policy's action distribution (`bcrl.core.policies`: categorical for
discrete actions, Gaussian for continuous ones, whose samples are clipped to the bounds only at
the env) or, given an `epsilon`, epsilon-greedy on the network's outputs read as action values
(DQN).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from bcrl.core.networks import numpy_forward
from bcrl.core.policies import Categorical, DiagGaussian
from bcrl.core.trajectory import Trajectory
from bcrl.envs import host


def epsilon_greedy_logits(q: jax.Array, epsilon) -> jax.Array:
    """Log-probabilities of epsilon-greedy on q: categorical sampling from them is exactly
    epsilon-greedy (uniform with probability epsilon, else the argmax)."""
    n = q.shape[-1]
    greedy = jax.nn.one_hot(jnp.argmax(q, axis=-1), n)
    return jnp.log((1.0 - epsilon) * greedy + epsilon / n)


def gymnax_rollout(
    env,
    env_params,
    logits_fn: Callable,
    dist: Categorical | DiagGaussian,
    policy_params,
    key: jax.Array,
    max_len: int,
    obs_dim: int,
    epsilon=None,
    deterministic: bool = False,
    play=True,
) -> Trajectory:
    """One episode of one seed, traceable (vmap it over seeds); `logits_fn` gives the
    parameters of `dist`. `deterministic`: the distribution's mode instead of a sample.
    `play` false (traced, per seed): an episode of no steps, for a seed whose result is
    thrown away, so its lane does not keep the seeds beside it waiting."""
    k_reset, k_run = jax.random.split(key)
    obs, env_state = env.reset_env(k_reset, env_params)
    obs = obs.reshape(-1).astype(jnp.float32)  # grid observations (DeepSea) are flattened
    buf = Trajectory(
        obs=jnp.zeros((max_len, obs_dim), jnp.float32),
        actions=jnp.zeros((max_len, *dist.action_shape), dist.action_dtype),
        rewards=jnp.zeros(max_len, jnp.float32),
        length=jnp.int32(0),
        terminated=jnp.bool_(False),
        last_obs=jnp.zeros(obs_dim, jnp.float32),
    )

    def running(c):
        t, done = c[0], c[1]
        return (~done) & (t < max_len)

    def env_step(c):
        t, _, obs, env_state, buf = c
        k_act, k_env = jax.random.split(jax.random.fold_in(k_run, t))
        logits = logits_fn(policy_params, obs)
        if epsilon is not None:
            logits = epsilon_greedy_logits(logits, epsilon)
        action = dist.mode(logits) if deterministic else dist.sample(k_act, logits)
        next_obs, env_state, reward, terminated, _ = env.step_env(
            k_env, env_state, dist.env_action(action), env_params
        )
        next_obs = next_obs.reshape(-1).astype(jnp.float32)
        truncated = env.is_truncated(env_state, env_params)
        buf = buf._replace(
            obs=buf.obs.at[t].set(obs),
            actions=buf.actions.at[t].set(action),
            rewards=buf.rewards.at[t].set(reward.astype(jnp.float32)),
            terminated=jnp.asarray(terminated, bool),
        )
        return t + 1, terminated | truncated, next_obs, env_state, buf

    no_steps = jnp.bool_(False) if play is True else jnp.logical_not(play)
    t, _, last_obs, _, buf = jax.lax.while_loop(
        running, env_step, (jnp.int32(0), no_steps, obs, env_state, buf)
    )
    return buf._replace(length=t, last_obs=last_obs)


def env_seed(seed: int, j: int) -> int:
    """The seed of a seed's j-th env (num_envs): the seed itself for the first, so one env per
    seed is what it always was; others drawn from (seed, j), so no two seeds share an env."""
    return seed if j == 0 else int(np.random.SeedSequence([seed, j]).generate_state(1)[0])


class GymnasiumRollout:
    """`num_envs` host envs and NumPy generators per seed; `collect` plays one episode each.

    Seeding: each env is reset with `seed=env_seed(seed, j)` once, then continues its own RNG;
    its actions are drawn from `np.random.default_rng` of the same seed. A seed's episodes never
    depend on other seeds. The envs step in this process, in `env_workers` processes, or in
    envpool (`bcrl.envs.host`): the same episodes either way, where the envs are the same.
    """

    def __init__(
        self,
        make_env,
        seeds,
        max_len: int,
        obs_dim: int,
        activation: str,
        dist: Categorical | DiagGaussian,
        num_envs: int = 1,
        env_workers: int = 0,
    ):
        self.num_envs = num_envs
        self.seeds = [env_seed(s, j) for s in seeds for j in range(num_envs)]  # one per env
        self.envs = host.make_group(make_env, self.seeds, env_workers)
        self.dist = dist
        self.rngs = [np.random.default_rng(s) for s in self.seeds]
        self.max_len, self.obs_dim, self.activation = max_len, obs_dim, activation
        self.first = True

    def collect(
        self, policy_params, epsilon: float | None = None, deterministic: bool = False
    ) -> Trajectory:
        """policy_params: the batched (seeds-first) Flax params, on host as NumPy arrays.
        `deterministic`: the distribution's mode instead of a sample (no random numbers).
        With num_envs N > 1 every field has a leading (seeds, N)."""
        n = len(self.seeds)
        if self.num_envs > 1:  # one row of parameters per env, once per episode
            policy_params = jax.tree.map(lambda x: np.repeat(x, self.num_envs, 0), policy_params)
        obs = np.zeros((n, self.max_len, self.obs_dim), np.float32)
        actions = np.zeros((n, self.max_len, *self.dist.action_shape), self.dist.action_dtype)
        rewards = np.zeros((n, self.max_len), np.float32)
        length = np.zeros(n, np.int32)
        terminated = np.zeros(n, bool)
        last_obs = np.zeros((n, self.obs_dim), np.float32)
        current = self.envs.reset(self.first).astype(np.float32)
        self.first = False
        active = np.arange(n)
        params_active, rngs_active = policy_params, self.rngs  # re-sliced when an env ends
        for t in range(self.max_len):
            logits = numpy_forward(params_active, current[active], self.activation)
            drawn = (
                self.dist.np_mode(logits)
                if deterministic
                else self.dist.np_sample(rngs_active, logits, epsilon)
            )
            obs[active, t], actions[active, t] = current[active], drawn
            env_actions = [self.dist.np_env_action(a) for a in drawn]
            term, trunc = self.envs.step_into(active, env_actions, rewards[:, t], current)
            ended = term | trunc
            if ended.any():
                done = active[ended]
                length[done], terminated[done] = t + 1, term[ended]
                last_obs[done] = current[done]
                active = active[~ended]
                if len(active) == 0:
                    break
                params_active = jax.tree.map(lambda x, a=active: x[a], policy_params)
                rngs_active = [self.rngs[i] for i in active]
        length[active] = self.max_len  # hit our cap without the env's own time limit
        last_obs[active] = current[active]
        traj = Trajectory(obs, actions, rewards, length, terminated, last_obs)  # type: ignore[arg-type]
        if self.num_envs > 1:
            traj = Trajectory(*(x.reshape(-1, self.num_envs, *x.shape[1:]) for x in traj))
        return traj  # NumPy arrays: the jitted update takes them as it takes jax.Arrays

    def rng_state(self) -> dict:
        """The RNG states of the action samplers and envs, JSON-serializable (checkpoints)."""
        return {
            "first": self.first,
            "actions": [r.bit_generator.state for r in self.rngs],
            "envs": self.envs.rng_state(),
        }

    def set_rng_state(self, state: dict) -> None:
        self.first = state["first"]
        for r, s in zip(self.rngs, state["actions"], strict=True):
            r.bit_generator.state = s
        self.envs.set_rng_state(state["envs"])

    def close(self):
        self.envs.close()


class GymnaxEnv:
    """A gymnax env behind the Gymnasium calls `play` makes (reset, step, close), its steps
    compiled. gymnax's own GymnaxToGymWrapper steps uncompiled (milliseconds a step) and
    resets inside `step`."""

    def __init__(self, env, env_params):  # `envs.make_gymnax(spec)`'s pair
        self._env, self._params = env, env_params
        self._reset, self._step = jax.jit(self._env.reset_env), jax.jit(self._env.step_env)
        self._truncated = jax.jit(self._env.is_truncated)
        self._split, self._prng_key = jax.random.split, jax.random.PRNGKey
        self._key: Any = None  # set by the first reset
        self._state: Any = None

    def reset(self, seed=None):
        if seed is not None or self._key is None:
            self._key = self._prng_key(0 if seed is None else seed)
        self._key, k = self._split(self._key)
        obs, self._state = self._reset(k, self._params)
        return np.asarray(obs, np.float32).ravel(), {}

    def step(self, action):
        self._key, k = self._split(self._key)
        obs, self._state, r, term, _ = self._step(k, self._state, action, self._params)
        trunc = bool(self._truncated(self._state, self._params))
        return np.asarray(obs, np.float32).ravel(), float(r), bool(term), trunc, {}

    def close(self) -> None:
        pass


def play(policy, env, episodes: int, deterministic: bool, seed: int, before_step=None):
    """The one way a saved agent plays (evaluate, render; a gymnax env through `GymnaxEnv`;
    `policy` anything with `act(obs, deterministic, rng)`, a `bcrl.load` policy):
    `episodes` episodes, the first reset with `seed`, actions drawn from an RNG seeded with it.
    before_step(ep, step, return so far) runs before each step (render draws a frame).
    Returns (the episodes' returns, their lengths)."""
    rng = np.random.default_rng(seed)
    returns, steps = [], []
    for ep in range(episodes):
        obs, _ = env.reset(seed=seed if ep == 0 else None)
        total, n, done = 0.0, 0, False
        while not done:
            if before_step:
                before_step(ep, n, total)
            obs, r, term, trunc, _ = env.step(policy.act(obs, deterministic, rng))
            total, n, done = total + float(r), n + 1, term or trunc
        returns.append(total)
        steps.append(n)
    return returns, steps
