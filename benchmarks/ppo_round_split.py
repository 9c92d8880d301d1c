"""Where a bcrl PPO round's time goes (#46 item 3), at the peer benchmark's settings: the
update of one full round (4 envs x 500 steps, 4 epochs of minibatches of 128) against the
compiled rollout of a round, per env step, both for a lone seed and its twin (the batch of 2 a
single seed trains in). Prints its two lines; nothing is written.

    python -m benchmarks.ppo_round_split
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp

from bcrl import TrainConfig, envs
from bcrl.algos import make_algorithm
from bcrl.core.trajectory import Trajectory
from bcrl.envs.rollout import gymnax_rollout
from bcrl.episodes import env_bundle
from benchmarks.algos import ALGOS

S, N, T = 2, 4, 500  # a lone seed and its twin; envs; CartPole's time limit


def main() -> int:
    spec = envs.resolve("gymnax:CartPole-v1")
    cfg = TrainConfig(**{**ALGOS["ppo"]["bcrl"], "order": "forward"})
    algo, bundle = make_algorithm(cfg, spec), env_bundle(spec)
    state = jax.vmap(algo.init)(jax.random.split(jax.random.PRNGKey(0), S))
    traj = Trajectory(
        obs=jnp.full((S, N, T, 4), 0.01),
        actions=jnp.zeros((S, N, T), jnp.int32),
        rewards=jnp.ones((S, N, T)),
        length=jnp.full((S, N), T, jnp.int32),
        terminated=jnp.zeros((S, N), bool),
        last_obs=jnp.zeros((S, N, 4)),
    )
    update = jax.jit(jax.vmap(algo.update_round, in_axes=(0, 0, None, 0)))
    keys = jax.random.split(jax.random.PRNGKey(1), S * N).reshape(S, N, 2)
    args = (state, traj, jnp.arange(N), keys)
    jax.block_until_ready(update(*args))
    t = time.perf_counter()
    for _ in range(10):
        out = update(*args)
    jax.block_until_ready(out)
    u = (time.perf_counter() - t) / 10

    def round_of(params, key):
        def one(k):
            return gymnax_rollout(
                bundle.env, bundle.params, algo.acting_output, algo.dist, params, k, T, 4
            )

        return jax.vmap(one)(jax.random.split(key, N))

    roll = jax.jit(jax.vmap(round_of))
    ks, policy = jax.random.split(jax.random.PRNGKey(2), S), state.params["policy"]
    played = jax.block_until_ready(roll(policy, ks))
    t = time.perf_counter()
    for _ in range(50):
        played = roll(policy, ks)
    jax.block_until_ready(played)
    r = (time.perf_counter() - t) / 50 / float(played.length.max(-1).mean())
    print(f"update of a {N}x{T} round, a seed and its twin: {u * 1e3:.1f} ms")
    print(f"rollout, a seed and its twin: {r * 1e6:.1f} us per step of the round "
          f"({r * T * 1e3:.1f} ms for {T} steps)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
