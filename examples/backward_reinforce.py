"""Backward REINFORCE with baseline, top to bottom: the paper's Algorithm 4 with one optimizer
step per time step, t = T-1 down to 0 (Ko, "Backward Curriculum Reinforcement Learning", 2023).

A reading reference in one file, in the style of PureJaxRL: JAX, Flax, Optax and gymnax only,
no bcrl. It computes what `bcrl.train(TrainConfig(env="gymnax:CartPole-v1"))` computes for one
seed on the JAX path (same networks, keys, rollout and update; tests/e2e/test_example.py checks the
episodes match), so the library's pieces can be read against it.

    python examples/backward_reinforce.py --seed 0 --episodes 300
"""

import argparse

import flax.linen as nn
import gymnax
import jax
import jax.numpy as jnp
import optax

GAMMA, LR, HIDDEN = 0.99, 1e-4, (128, 128)


class MLP(nn.Module):
    out: int

    @nn.compact
    def __call__(self, x):
        for h in HIDDEN:
            x = nn.relu(nn.Dense(h)(x))
        return nn.Dense(self.out)(x)


def make_train(env_name="CartPole-v1"):
    env, env_params = gymnax.make(env_name)
    n_actions = env.action_space(env_params).n
    obs_dim = env.observation_space(env_params).shape[0]
    max_len = env_params.max_steps_in_episode
    policy, value = MLP(n_actions), MLP(1)
    tx = optax.adam(LR)  # one Adam per network, each at LR

    def init(key):
        k_pi, k_v = jax.random.split(key)
        x = jnp.zeros((obs_dim,), jnp.float32)
        params = {"policy": policy.init(k_pi, x), "value": value.init(k_v, x)}
        return params, {k: tx.init(p) for k, p in params.items()}

    def rollout(params, key):
        """One episode with the current policy, padded to max_len."""
        k_reset, k_run = jax.random.split(key)
        obs, state = env.reset_env(k_reset, env_params)
        buf = (
            jnp.zeros((max_len, obs_dim), jnp.float32),
            jnp.zeros(max_len, jnp.int32),
            jnp.zeros(max_len, jnp.float32),
        )

        def step(c):
            t, _, obs, state, (o, a, r) = c
            k_act, k_env = jax.random.split(jax.random.fold_in(k_run, t))
            action = jax.random.categorical(k_act, policy.apply(params["policy"], obs))
            action = action.astype(jnp.int32)
            nxt, state, reward, term, _ = env.step_env(k_env, state, action, env_params)
            done = term | env.is_truncated(state, env_params)
            buf = (o.at[t].set(obs), a.at[t].set(action), r.at[t].set(reward))
            return t + 1, done, nxt.astype(jnp.float32), state, buf

        start = (jnp.int32(0), jnp.bool_(False), obs.astype(jnp.float32), state, buf)
        t, _, _, _, buf = jax.lax.while_loop(lambda c: ~c[1] & (c[0] < max_len), step, start)
        return (*buf, t)

    def returns_to_go(rewards, valid):
        """G_t = r_t + gamma G_{t+1}, 0 on padding."""
        rewards = jnp.where(valid, rewards, 0.0)
        step = lambda n, r: (r + GAMMA * n,) * 2  # noqa: E731 - carry and output alike
        _, g = jax.lax.scan(step, jnp.float32(0), rewards, reverse=True)
        return jnp.where(valid, g, 0.0)

    def loss(params, obs, action, g):
        """One step's losses: -(G_t - V(s_t)) log pi(a_t|s_t) and (G_t - V(s_t))^2 / 2."""
        logp = jax.nn.log_softmax(policy.apply(params["policy"], obs))
        logp_a = jnp.take_along_axis(logp, action[:, None], axis=-1)[:, 0]
        delta = g - value.apply(params["value"], obs)[..., 0]
        policy_loss = -jnp.sum(jax.lax.stop_gradient(delta) * logp_a)
        return policy_loss + 0.5 * jnp.sum(delta**2)

    def update(params, opt_state, obs, actions, g, length):
        """The curriculum: one Adam step per time step, latest first, each re-evaluating both
        networks with the parameters the previous step left (summed into one step, the order
        would not matter)."""

        def one_step(k, carry):
            params, opt_state = carry
            t = length - 1 - k  # backward: T-1, T-2, ..., 0
            idx = t[None]
            grads = jax.grad(loss)(params, obs[idx], actions[idx], g[idx])
            for name in ("policy", "value"):
                upd, opt_state[name] = tx.update(grads[name], opt_state[name], params[name])
                params[name] = optax.apply_updates(params[name], upd)
            return params, opt_state

        return jax.lax.fori_loop(0, length, one_step, (dict(params), dict(opt_state)))

    @jax.jit
    def episode(params, opt_state, run_key, i):
        k_rollout, _ = jax.random.split(jax.random.fold_in(run_key, i))
        obs, actions, rewards, length = rollout(params, k_rollout)
        g = returns_to_go(rewards, jnp.arange(max_len) < length)
        params, opt_state = update(params, opt_state, obs, actions, g, length)
        return params, opt_state, rewards.sum(), length

    def train(seed, episodes):
        init_key, run_key = jax.random.split(jax.random.PRNGKey(seed))
        params, opt_state = init(init_key)
        returns, lengths = [], []
        for i in range(episodes):
            params, opt_state, ret, length = episode(params, opt_state, run_key, i)
            returns.append(float(ret))
            lengths.append(int(length))
        return params, returns, lengths

    return train


def block_means(returns, block: int = 50) -> list[str]:
    """'episodes 0-49: mean return ...' per block of 50 episodes; the last block, if shorter,
    is labelled and averaged over the episodes it holds."""
    out = []
    for i in range(0, len(returns), block):
        part = returns[i : i + block]
        out.append(f"episodes {i}-{i + len(part) - 1}: mean return {sum(part) / len(part):.1f}")
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--episodes", type=int, default=300)
    args = ap.parse_args()
    _, returns, _ = make_train()(args.seed, args.episodes)
    for line in block_means(returns):
        print(line)
