"""Your own environments (#11 item 2): a gymnax Environment instance or a Gymnasium env
factory trains like a registered id; a Gymnasium env that fails Gymnasium's env checker is
refused with the checker's message."""

import gymnasium as gym
import numpy as np
import pandas as pd
import pytest

import bcrl
from bcrl import envs
from bcrl.cli import main
from bcrl.errors import ConfigError


class Corridor(gym.Env):
    """Walk right from cell 0 to the last cell; reward 1 only there."""

    def __init__(self, n: int = 5):
        self.n = n
        self.observation_space = gym.spaces.Box(0.0, 1.0, (n,), np.float32)
        self.action_space = gym.spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.pos = 0
        return np.eye(self.n, dtype=np.float32)[0], {}

    def step(self, action):
        self.pos = max(0, min(self.n - 1, self.pos + (1 if action == 1 else -1)))
        done = self.pos == self.n - 1
        return np.eye(self.n, dtype=np.float32)[self.pos], float(done), done, False, {}


class OutOfBounds(Corridor):
    """Observations outside the declared space: the checker's error."""

    def reset(self, seed=None, options=None):
        obs, info = super().reset(seed=seed)
        return obs + 5.0, info


def _cfg(env, **kw):
    return bcrl.TrainConfig(env=env, episodes=6, seeds=(0, 1), hidden=(8,), lr=1e-3, **kw)


def test_a_gymnax_instance_trains_exactly_as_its_registered_id():
    import gymnax

    env, params = gymnax.make("CartPole-v1")
    mine = bcrl.train(_cfg("gymnax:MyCartPole"), env=(env, params))
    theirs = bcrl.train(_cfg("gymnax:CartPole-v1"))
    pd.testing.assert_frame_equal(
        mine.metrics.drop(columns="wall_time_s"), theirs.metrics.drop(columns="wall_time_s")
    )
    assert mine.spec.backend == "gymnax" and mine.spec.solve_threshold is None
    # the same object again is fine; another env under the taken name is refused
    envs.register("gymnax:MyCartPole", env, params)
    with pytest.raises(ConfigError, match="already registered with another env"):
        envs.register("gymnax:MyCartPole", gymnax.make("Acrobot-v1")[0])
    with pytest.raises(ConfigError, match="one of gymnax's own"):
        envs.register("gymnax:Acrobot-v1", env)


def test_a_gymnasium_factory_trains_after_passing_the_env_checker():
    result = bcrl.train(_cfg("OwnCorridor-v0"), env=Corridor)
    assert result.spec.backend == "gymnasium" and result.spec.obs_dim == 5
    assert len(result.metrics) == 12 and (result.metrics["return"] <= 1).all()
    with pytest.raises(ConfigError, match="already registered in Gymnasium"):
        envs.register("OwnCorridor-v0", OutOfBounds)
    with pytest.raises(ConfigError, match="no ':'"):
        envs.register("my.module:Env", Corridor)


def test_an_env_failing_the_checker_is_refused_with_its_message():
    with pytest.raises(ConfigError) as e:
        envs.register("OutOfBounds-v0", OutOfBounds)
    msg = str(e.value)
    assert msg.startswith("env 'OutOfBounds-v0' fails Gymnasium's env checker: ")
    assert "observation" in msg.lower() and "\n" not in msg
    assert "OutOfBounds-v0" not in gym.registry  # nothing registered


def test_an_env_registered_directly_in_gymnasium_is_checked_before_training(tmp_path, capsys):
    gym.register(id="DirectOutOfBounds-v0", entry_point=OutOfBounds, max_episode_steps=20)
    out = tmp_path / "run"
    assert main(["train", "--env", "DirectOutOfBounds-v0", "--out", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "fails Gymnasium's env checker" in err[0]
    assert not out.exists()


def test_bad_custom_envs_name_what_is_wrong():
    with pytest.raises(ConfigError, match="needs a gymnax Environment instance"):
        envs.register("gymnax:Bad", Corridor)
    with pytest.raises(ConfigError, match="a Gymnasium env, or a callable returning one"):
        envs.register("Bad-v0", 42)

    def broken():
        raise RuntimeError("no display")

    with pytest.raises(ConfigError, match=r"creating it failed \(RuntimeError: no display\)"):
        envs.register("Broken-v0", broken)


def test_your_env_without_an_env_name_is_named_after_itself():
    """The config's default env (CartPole-v1) is Gymnasium's: `env=` with no name refused with
    'already registered in Gymnasium; pick another id' (#23). Now it is named after the env."""

    class UnnamedHallway(Corridor):  # a name no other test registers
        pass

    cfg = bcrl.TrainConfig(episodes=2, hidden=(8,))
    result = bcrl.train(cfg, env=UnnamedHallway, progress=False)
    assert result.config.env == "UnnamedHallway-v0" and len(result.metrics) == 2
