import dataclasses
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from bcrl.core.trajectory import Trajectory
from bcrl.envs import EnvSpec


def tiny_spec(max_steps: int = 8, obs_dim: int = 2, n_actions: int = 2) -> EnvSpec:
    return EnvSpec("test", "gymnax", "test", obs_dim, n_actions, max_steps, None)


def make_traj(
    obs, actions, rewards, max_len: int, terminated: bool = True, last_obs=None
) -> Trajectory:
    """A trajectory of len(rewards) valid steps zero-padded to max_len."""
    obs, actions, rewards = np.asarray(obs, np.float32), np.asarray(actions), np.asarray(rewards)
    T = len(rewards)
    pad = max_len - T
    return Trajectory(
        obs=jnp.asarray(np.pad(obs, ((0, pad), (0, 0)))),
        actions=jnp.asarray(np.pad(actions, (0, pad)), jnp.int32),
        rewards=jnp.asarray(np.pad(rewards, (0, pad)), jnp.float32),
        length=jnp.int32(T),
        terminated=jnp.bool_(terminated),
        last_obs=jnp.asarray(np.zeros(obs.shape[1]) if last_obs is None else last_obs, jnp.float32),
    )


def random_episode(T: int, obs_dim: int = 2, seed: int = 0):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(T, obs_dim)), rng.integers(0, 2, T), rng.normal(size=T) + 1.0


def tree_equal(a, b) -> bool:
    return all(
        np.array_equal(np.asarray(x), np.asarray(y))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


def tree_max_diff(a, b) -> float:
    return max(
        float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
        for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True)
    )


@pytest.fixture
def replace():
    return dataclasses.replace


def sweep_process(spec, out, *extra):
    """`bcrl sweep SPEC --out OUT` as a child process, to be killed."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "bcrl",
            "sweep",
            str(spec),
            "--out",
            str(out),
            "--no-progress",
            *extra,
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.fixture(autouse=True, scope="module")
def _free_compiled_programs():
    """One pytest process compiles thousands of XLA programs; each keeps memory maps, and the
    whole suite in one process reached the kernel's limit of 65,530 maps (vm.max_map_count),
    where XLA aborts (SIGABRT). Dropping JAX's caches after each test module keeps it low."""
    yield
    from bcrl import episodes

    episodes._BUNDLES.clear()
    episodes._batched_update.cache_clear()
    jax.clear_caches()


# a two-arm spec of 6 episodes, for tests that need a tiny reproduction
SMALL = """
name = "small"
env = "gymnax:CartPole-v1"
[defaults]
hidden = [8]
[[panels]]
id = "a"
episodes = 6
runs = [{ label = "forward", order = "forward" }, { label = "backward", order = "backward" }]
"""


def read_scalars(event_dir):
    """tag -> [(step, value)] from tensorboardX event files (TFRecord framing)."""
    import struct

    from tensorboardX.proto import event_pb2

    out = {}
    for path in sorted(event_dir.glob("events.out.tfevents.*")):
        data = path.read_bytes()
        i = 0
        while i < len(data):
            (n,) = struct.unpack("<Q", data[i : i + 8])
            event = event_pb2.Event.FromString(data[i + 12 : i + 12 + n])
            i += 12 + n + 4
            for v in event.summary.value:
                out.setdefault(v.tag, []).append((event.step, v.simple_value))
    return out
