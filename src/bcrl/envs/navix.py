"""navix (MiniGrid in JAX) through the calls bcrl's compiled rollout makes of a gymnax env.

Ids are `navix:<navix id>`, e.g. `navix:Navix-Empty-5x5-v0`, `navix:Navix-DoorKey-5x5-v0`;
the optional `navix` extra installs it. Observations are navix's default symbolic grid
(height x width x 3 small integers), flattened; actions are navix's discrete ones. The episode
ends when navix says TERMINATION (the goal) or TRUNCATION (its `max_steps`). navix keeps its
randomness in the timestep (seeded by the reset key), so the step keys of the rollout go unused.
"""

from __future__ import annotations

from bcrl.errors import ConfigError

NAVIX_PREFIX = "navix:"
EXAMPLES = ("Navix-Empty-5x5-v0", "Navix-DoorKey-5x5-v0", "Navix-Empty-8x8-v0")


class NavixAsGymnax:
    """reset_env / step_env / is_truncated over a navix env; the params are unused (None)."""

    def __init__(self, env):
        self.env = env

    def reset_env(self, key, params):
        ts = self.env.reset(key)
        return ts.observation, ts

    def step_env(self, key, ts, action, params):
        import navix as nx

        ts = self.env.step(ts, action)
        return ts.observation, ts, ts.reward, ts.step_type == nx.StepType.TERMINATION, {}

    def is_truncated(self, ts, params):
        import navix as nx

        return ts.step_type == nx.StepType.TRUNCATION


def make(name: str):
    import navix as nx

    return NavixAsGymnax(nx.make(name)), None


def describe(env_id: str) -> dict:
    """EnvSpec fields of a navix id; raises ConfigError naming what is wrong."""

    try:
        import jax
        import navix as nx
    except ImportError as e:
        raise ConfigError(
            f"env {env_id!r} needs navix ({e}); install it with pip install -e '.[navix]'"
        ) from None
    name = env_id[len(NAVIX_PREFIX) :]
    if name not in nx.registry():
        known = nx.registry()
        some = ", ".join(n for n in EXAMPLES if n in known)
        raise ConfigError(
            f"unknown navix env {name!r} in {env_id!r}; e.g. {some} ({len(known)} in navix)"
        )
    env = nx.make(name)
    obs = env.reset(jax.random.PRNGKey(0)).observation
    return {
        "obs_dim": int(obs.size),
        "n_actions": int(env.action_space.maximum) + 1,
        "max_steps": int(env.max_steps),
    }
