"""A learner's host envs (#47 item 5): stepped in worker processes (`env_workers`), given as a
Gymnasium VectorEnv (`gym.make_vec`), or envpool's (`envpool:` ids). The first two are the same
envs and seeds as stepping them in this process, so they must give the same bits."""

import importlib.util

import gymnasium as gym
import numpy as np
import pytest

import bcrl
from bcrl import envs
from bcrl.config import TrainConfig
from bcrl.envs import host
from bcrl.errors import ConfigError
from bcrl.io.checkpoint import Checkpointer

COLS = ["seed", "episode", "return", "length", "env_steps", "policy_loss", "updates"]
CFG = TrainConfig(
    env="CartPole-v1", algo="reinforce", num_envs=2, episodes=8, seeds=(0, 1), hidden=(8,),
    lr=1e-3, kernel="jax",
)  # fmt: skip
needs_envpool = pytest.mark.skipif(
    importlib.util.find_spec("envpool") is None,
    reason="envpool is not installed (pip install 'bcrl[envpool]')",
)


def _metrics(cfg, **kw):
    return bcrl.train(cfg, progress=False, **kw).metrics[COLS]


@pytest.mark.parametrize(
    "env, algo", [("CartPole-v1", "reinforce"), ("LunarLander-v3", "ppo"), ("Pendulum-v1", "sac")]
)
def test_worker_processes_step_the_same_episodes_as_this_process(env, algo):
    cfg = CFG.replace(env=env, algo=algo, granularity="chunk:16")
    one = _metrics(cfg)
    assert _metrics(cfg.replace(env_workers=2)).equals(one)
    assert _metrics(cfg.replace(env_workers=3)).equals(one)  # shares of 2, 1 and 1 envs


def test_a_run_checkpointed_in_this_process_resumes_in_worker_processes(tmp_path):
    """The envs' RNG states are one list either way, so a checkpoint moves between the two."""
    bcrl.train(CFG, progress=False, checkpoint=Checkpointer(tmp_path, 4, keep=True))
    longer = CFG.replace(episodes=16)
    on = _metrics(
        longer.replace(env_workers=2), checkpoint=Checkpointer(tmp_path, 4, keep=True), resume=True
    )
    assert on.equals(_metrics(longer))


def test_the_worker_count_is_not_part_of_a_runs_name():
    from bcrl.io import store

    assert store.config_key(CFG.replace(env_workers=2)) == store.config_key(CFG)


class _Corridor(gym.Env):
    """An env class only this test module defines: a worker process gets it by pickle."""

    observation_space = gym.spaces.Box(-1.0, 10.0, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.x = int(self.np_random.integers(0, 2))
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x += 1 if action else 0
        done = self.x >= 5
        return np.array([self.x], np.float32), float(done), done, False, {}


def test_your_own_env_steps_in_worker_processes():
    cfg = CFG.replace(env="HostCorridor-v0")
    bcrl.register_env("HostCorridor-v0", _Corridor, max_episode_steps=30)
    assert _metrics(cfg.replace(env_workers=2)).equals(_metrics(cfg))


def test_an_env_that_fails_in_a_worker_is_named():
    class Broken(gym.Wrapper):
        def step(self, action):
            raise ValueError("the simulator crashed")

    group = host.ProcessEnvs(lambda: Broken(gym.make("CartPole-v1")), [0, 1], 2)
    try:
        group.reset(True)
        with pytest.raises(
            RuntimeError, match="worker process 0 failed: ValueError: the simulator"
        ):
            group.step([0, 1], [0, 1])
    finally:
        group.close()


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(env_workers=-1), "env-workers must be an integer in"),
        (dict(env_workers=True), "env-workers must be an integer"),
        (dict(env_workers=65), "env-workers must be an integer in"),
        (dict(env="gymnax:CartPole-v1", env_workers=2), "steps inside the compiled rollout"),
        (dict(env="envpool:CartPole-v1", env_workers=2), "steps inside envpool's own threads"),
    ],
)
def test_bad_worker_counts_are_refused(kw, match):
    with pytest.raises(ConfigError, match=match):
        CFG.replace(**kw)


@pytest.mark.parametrize("mode", ["sync", "async", None])
def test_a_vector_env_is_its_ids_envs(mode, capsys):
    """make_vec's three modes (None: CartPole's own vector class) all stand for 4 CartPole-v1
    envs per seed; bcrl makes them itself, so the episodes equal --num-envs 4's."""
    vec = gym.make_vec("CartPole-v1", num_envs=4, vectorization_mode=mode)
    try:
        got = _metrics(TrainConfig(algo="reinforce", episodes=8, seeds=(0,), hidden=(8,),
                                   lr=1e-3, kernel="jax"), env=vec)  # fmt: skip
    finally:
        vec.close()
    want = _metrics(CFG.replace(num_envs=4, seeds=(0,)))
    assert got.equals(want)
    where = "in worker processes" if mode == "async" else "in this process"
    assert f"4 envs of CartPole-v1 per seed, {where}" in capsys.readouterr().err


@pytest.mark.parametrize(
    "make, cfg, match",
    [
        (lambda: gym.make_vec("CartPole-v1", 2, "sync", sutton_barto_reward=True), CFG,
         r"env options \{'sutton_barto_reward': True\}"),
        (lambda: gym.vector.SyncVectorEnv([lambda: gym.make("CartPole-v1")] * 2), CFG,
         "has no env id"),
        (lambda: gym.make_vec("CartPole-v1", 2, "sync"), CFG.replace(num_envs=4),
         "num_envs 4 differs from the VectorEnv's 2"),
        (lambda: gym.make_vec("CartPole-v1", 2, "sync"), CFG.replace(env="Acrobot-v1"),
         "env 'Acrobot-v1' differs from the VectorEnv's 'CartPole-v1'"),
    ],
)  # fmt: skip
def test_a_vector_env_bcrl_cannot_copy_is_refused(make, cfg, match):
    vec = make()
    try:
        with pytest.raises(ConfigError, match=match):
            bcrl.train(cfg, progress=False, env=vec)
    finally:
        vec.close()


def test_an_envpool_id_without_envpool_names_the_extra(monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "envpool", None)  # import fails
    envs.resolve.cache_clear()
    with pytest.raises(ConfigError, match=r"needs envpool.*pip install 'bcrl\[envpool\]'"):
        envs.resolve("envpool:CartPole-v1")
    envs.resolve.cache_clear()


@needs_envpool
def test_an_unknown_envpool_task_is_refused():
    with pytest.raises(ConfigError, match="envpool has no task 'CartPool-v1'"):
        envs.resolve("envpool:CartPool-v1")


@needs_envpool
@pytest.mark.parametrize(
    "env, algo", [("envpool:CartPole-v1", "ppo"), ("envpool:Pendulum-v1", "sac")]
)
def test_envpool_runs_repeat_and_resume_exactly(tmp_path, env, algo):
    """envpool takes seeds only when a pool is made; a pool per round seeded by its round
    makes a run repeatable and a resumed run equal to an uninterrupted one."""
    cfg = CFG.replace(env=env, algo=algo, granularity="chunk:16")
    spec = envs.resolve(env)
    assert spec.backend == "envpool" and spec.max_steps in (200, 500)
    whole = _metrics(cfg.replace(episodes=12))
    assert _metrics(cfg.replace(episodes=12)).equals(whole)
    assert whole.groupby("seed")["return"].sum().nunique() == 2  # the seeds differ
    bcrl.train(cfg, progress=False, checkpoint=Checkpointer(tmp_path, 4, keep=True))
    on = _metrics(cfg.replace(episodes=12), checkpoint=Checkpointer(tmp_path, 4, keep=True),
                  resume=True)  # fmt: skip
    assert on.equals(whole)


@needs_envpool
def test_a_saved_envpool_agent_evaluates_on_its_env(tmp_path):
    res = bcrl.train(CFG.replace(env="envpool:CartPole-v1", seeds=(0,)), progress=False)
    res.save_agent(tmp_path / "agent")
    policy, ev = bcrl.evaluate_agent(tmp_path / "agent", episodes=3, deterministic=True)
    assert policy.env.id == "envpool:CartPole-v1"
    assert len(ev.returns) == 3 and (ev.returns >= 1).all()
