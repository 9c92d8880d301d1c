"""The envs a host rollout steps: every seed's envs of a batch, as one group.

Three kinds, one interface (`reset`, `step` of the envs still playing, `rng_state`, `close`):
- `LocalEnvs`: Gymnasium envs stepped one after another in this process (the default);
- `ProcessEnvs`: the same envs split over worker processes that step their share at once
  (`env_workers`); each env and its seed are those `LocalEnvs` would hold, so the episodes
  are the same bits, and the RNG states are the same list (a checkpoint resumes under either);
- `EnvpoolEnvs`: envpool's C++ envs (`envpool:` ids), stepped as one batch by its threads.

A rollout plays one whole episode per env and then resets them all, so a group never uses a
vector env's auto-reset (Gymnasium's `make_vec` and envpool reset an env on the step after it
ends, which would draw from its RNG and change the next episode). This module imports no JAX:
the worker processes start with NumPy, Gymnasium and the env only.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import subprocess
import sys
from collections.abc import Callable, Sequence
from multiprocessing.connection import Connection
from typing import Any

import cloudpickle
import numpy as np

from bcrl.errors import ConfigError

ENVPOOL_PREFIX = "envpool:"


def round_seed(seed: int, rnd: int) -> int:
    """envpool seeds an env only when its pool is made: the seed of an env's pool in round
    `rnd` (the env's own seed in round 0), in envpool's int32 range."""
    if rnd:
        seed = int(np.random.SeedSequence([seed, rnd]).generate_state(1)[0])
    return seed % (2**31 - 1)


def _obs(o) -> np.ndarray:
    return np.asarray(o, np.float32).reshape(-1)


class _Group:
    """`step_into` by way of `step`: what a rollout calls at every env step."""

    def step(self, which: Sequence[int], actions: Sequence) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def step_into(self, which, actions: Sequence, rewards: np.ndarray, obs: np.ndarray):
        """Step envs `which`, writing their rewards into `rewards[which]` and their next
        observations into `obs[which]`; returns (terminated, truncated) of each."""
        o, r, term, trunc = self.step(which, actions)
        rewards[which], obs[which] = r, o
        return term, trunc


class LocalEnvs(_Group):
    """Gymnasium envs in this process, one per entry of `seeds` (reset with it first)."""

    def __init__(self, make_env: Callable, seeds: Sequence[int]):
        self.seeds = list(seeds)
        self.envs = [make_env() for _ in self.seeds]

    def reset(self, first: bool) -> np.ndarray:
        seeds: list[int | None] = list(self.seeds) if first else [None] * len(self.envs)
        return np.stack([_obs(e.reset(seed=s)[0]) for e, s in zip(self.envs, seeds, strict=True)])

    def step(self, which: Sequence[int], actions: Sequence) -> tuple[np.ndarray, ...]:
        """(obs, rewards, terminated, truncated) of envs `which` stepped with `actions` (what
        a worker process answers)."""
        out = [self.envs[i].step(a)[:4] for i, a in zip(which, actions, strict=True)]
        return (
            np.stack([_obs(o[0]) for o in out]),
            np.array([o[1] for o in out], np.float64),
            np.array([o[2] for o in out], bool),
            np.array([o[3] for o in out], bool),
        )

    def step_into(self, which, actions, rewards, obs):
        """In place, env by env: this runs at every env step of a host rollout."""
        n = len(which)
        term, trunc = np.empty(n, bool), np.empty(n, bool)
        for k, (i, a) in enumerate(zip(which, actions, strict=True)):
            o, rewards[i], term[k], trunc[k], _ = self.envs[i].step(a)
            obs[i] = o
        return term, trunc

    def rng_state(self) -> list:
        return [e.unwrapped.np_random.bit_generator.state for e in self.envs]

    def set_rng_state(self, states: list) -> None:
        for e, s in zip(self.envs, states, strict=True):
            gen = np.random.Generator(getattr(np.random, s["bit_generator"])())
            gen.bit_generator.state = s
            e.unwrapped.np_random = gen

    def close(self) -> None:
        for env in self.envs:
            env.close()


def serve(fd: int) -> None:
    """A worker process's loop (`python -c`, started by `ProcessEnvs`): its share of the envs as
    `LocalEnvs`, driven by the parent's calls over the socket `fd`."""
    conn = Connection(fd)
    payload, seeds = conn.recv()
    envs = LocalEnvs(cloudpickle.loads(payload), seeds)
    while True:
        try:
            name, args = conn.recv()
        except EOFError:  # the parent is gone (killed): nothing left to step for
            envs.close()
            return
        if name == "close":
            envs.close()
            conn.send(None)
            return
        try:
            conn.send((True, getattr(envs, name)(*args)))
        except Exception as e:  # noqa: BLE001 - the env's failure, named in the parent
            conn.send((False, f"{type(e).__name__}: {e}"))


class ProcessEnvs(_Group):
    """`LocalEnvs` split over `workers` processes (contiguous shares), stepped at once.

    Each worker is a fresh interpreter started with `python -c` (not a fork: a fork of a process
    running JAX's threads can hang; not multiprocessing's spawn, which re-runs the caller's
    main script), and `make_env` reaches it through cloudpickle, so a Gymnasium `EnvSpec`
    factory carries an env class defined in the caller's script."""

    def __init__(self, make_env: Callable, seeds: Sequence[int], workers: int):
        self.seeds = list(seeds)
        n, k = len(self.seeds), max(1, min(workers, len(self.seeds)))
        bounds = [round(i * n / k) for i in range(k + 1)]
        self.shares = [range(a, b) for a, b in zip(bounds, bounds[1:], strict=False)]
        payload = cloudpickle.dumps(make_env)
        path = os.pathsep.join(p for p in sys.path if p and os.path.isdir(p))
        self.conns, self.procs = [], []
        self.final_state: list | None = None
        for share in self.shares:
            ours, theirs = mp.Pipe()
            code = f"from bcrl.envs.host import serve; serve({theirs.fileno()})"
            proc = subprocess.Popen(  # noqa: S603 - this interpreter, our own module
                [sys.executable, "-c", code],
                pass_fds=(theirs.fileno(),),
                env={**os.environ, "PYTHONPATH": path},
                stdin=subprocess.DEVNULL,
            )
            theirs.close()
            ours.send((payload, [self.seeds[i] for i in share]))
            self.conns.append(ours)
            self.procs.append(proc)

    def _call(self, name: str, per_worker: list[tuple | None]) -> list:
        busy = [i for i, args in enumerate(per_worker) if args is not None]
        for i in busy:
            self.conns[i].send((name, per_worker[i]))
        out = [None] * len(self.conns)
        for i in busy:
            ok, value = self.conns[i].recv()
            if not ok:
                raise RuntimeError(f"an env in worker process {i} failed: {value}")
            out[i] = value
        return out

    def reset(self, first: bool) -> np.ndarray:
        return np.concatenate(self._call("reset", [(first,)] * len(self.conns)))

    def step(self, which: Sequence[int], actions: Sequence) -> tuple[np.ndarray, ...]:
        per: list[list] = [[[], []] for _ in self.shares]
        place = []  # (worker, position in its reply) of each entry of `which`
        for i, a in zip(which, actions, strict=True):
            w = next(w for w, s in enumerate(self.shares) if i in s)
            place.append((w, len(per[w][0])))
            per[w][0].append(i - self.shares[w].start)
            per[w][1].append(a)
        replies = self._call("step", [tuple(p) if p[0] else None for p in per])
        return tuple(np.asarray([replies[w][f][j] for w, j in place]) for f in range(4))  # type: ignore[return-value]

    def rng_state(self) -> list:
        if self.final_state is not None:  # closed: the states its workers ended with
            return self.final_state
        return [s for part in self._call("rng_state", [()] * len(self.conns)) for s in part]

    def set_rng_state(self, states: list) -> None:
        self._call("set_rng_state", [(states[s.start : s.stop],) for s in self.shares])

    def close(self) -> None:
        """Stop the workers, keeping their RNG states (a checkpoint is written after)."""
        if self.final_state is None:
            try:
                self.final_state = self.rng_state()
            except (OSError, EOFError, RuntimeError):
                self.final_state = []  # a worker is gone: there is nothing to resume from
        for conn, p in zip(self.conns, self.procs, strict=True):
            try:
                conn.send(("close", ()))
                conn.recv()
            except (OSError, EOFError):
                pass  # the worker is gone already
            conn.close()
            try:
                p.wait(timeout=5)
            except subprocess.TimeoutExpired:
                p.kill()


class EnvpoolEnvs(_Group):
    """envpool's envs for `seeds`, stepped in one batch. envpool takes seeds only when a pool
    is made, so each round (one reset of every env) makes a pool seeded `round_seed(seed,
    round)`: a run's episodes depend on its seeds and round, never on when it was resumed;
    the RNG state is the round count."""

    def __init__(self, name: str, seeds: Sequence[int]):
        self.name, self.seeds, self.rounds = name, list(seeds), 0
        self.pool: Any = None

    def reset(self, first: bool) -> np.ndarray:
        import envpool

        if first:
            self.rounds = 0
        self.close()
        seeds = [round_seed(s, self.rounds) for s in self.seeds]
        self.pool = envpool.make_gymnasium(
            self.name, num_envs=len(seeds), env_seed=seeds, num_threads=min(len(seeds), 2)
        )
        self.rounds += 1
        obs, _ = self.pool.reset()
        return np.asarray(obs, np.float32).reshape(len(seeds), -1)

    def step(self, which: Sequence[int], actions: Sequence) -> tuple[np.ndarray, ...]:
        assert self.pool is not None, "reset before step"
        ids = np.asarray(which, np.int32)
        obs, rew, term, trunc, info = self.pool.step(np.asarray(actions), ids)
        order = np.argsort(np.argsort(ids))  # envpool answers in env-id order
        back = np.argsort(np.asarray(info["env_id"]))[order]
        return (
            np.asarray(obs, np.float32).reshape(len(ids), -1)[back],
            np.asarray(rew, np.float64)[back],
            np.asarray(term, bool)[back],
            np.asarray(trunc, bool)[back],
        )

    def rng_state(self) -> list:
        return [self.rounds] * len(self.seeds)

    def set_rng_state(self, states: list) -> None:
        self.rounds = int(states[0]) if states else 0

    def close(self) -> None:
        if self.pool is not None:
            self.pool.close()
            self.pool = None


def make_group(source, seeds: Sequence[int], workers: int = 0):
    """The group for a rollout: `source` is an env factory, or an `envpool:` name's maker."""
    if isinstance(source, EnvpoolMaker):
        return EnvpoolEnvs(source.name, seeds)
    if workers > 0 and len(seeds) > 1:
        return ProcessEnvs(source, seeds, workers)
    return LocalEnvs(source, seeds)


class EnvpoolMaker:
    """An `envpool:` env's source: `make_group` makes its batch; called, it makes one env that
    plays as a Gymnasium env does (for evaluate and the periodic evaluation)."""

    def __init__(self, name: str):
        self.name = name

    def __call__(self) -> EnvpoolEnv:
        return EnvpoolEnv(self.name)


class EnvpoolEnv:
    """One envpool env behind Gymnasium's reset/step (a pool of one, remade at each seeded
    reset)."""

    def __init__(self, name: str):
        self.group = EnvpoolEnvs(name, [0])

    def reset(self, seed: int | None = None):
        if seed is not None:
            self.group.seeds = [seed]
        return self.group.reset(first=seed is not None)[0], {}

    def step(self, action):
        obs, rew, term, trunc = self.group.step([0], [action])
        return obs[0], float(rew[0]), bool(term[0]), bool(trunc[0]), {}

    def close(self) -> None:
        self.group.close()


def envpool_spaces(env_id: str, name: str):
    """(observation space, action space, time limit, solve threshold) of an envpool task;
    a ConfigError naming the fix where envpool is missing or has no such task."""
    try:
        import envpool
    except ImportError:
        raise ConfigError(
            f"env {env_id!r} needs envpool, which is not installed: pip install 'bcrl[envpool]'"
        ) from None
    if name not in envpool.list_all_envs():
        raise ConfigError(f"unknown env {env_id!r}: envpool has no task {name!r}")
    pool = envpool.make_gymnasium(name, num_envs=1)
    try:
        config = pool.spec.config
        threshold = getattr(config, "reward_threshold", None)
        limit = int(getattr(config, "max_episode_steps", 0) or 10_000)
        return pool.observation_space, pool.action_space, limit, threshold
    finally:
        pool.close()


def is_vector_env(env) -> bool:
    import gymnasium as gym

    return isinstance(env, gym.vector.VectorEnv)


def vector_env_settings(vec) -> tuple[str, int, int]:
    """(env id, num_envs, env_workers) a Gymnasium VectorEnv stands for: N envs of a registered
    id, stepped in this process ("sync", or the env's own vector class) or in worker processes
    ("async"). bcrl makes its own envs per seed from these, so that each seed has its own; the
    VectorEnv itself is never stepped. One that is not a plain registered id is refused."""
    import gymnasium as gym

    spec = vec.spec
    if spec is None:
        raise ConfigError(
            f"this {type(vec).__name__} has no env id (it was built from env functions); pass "
            "env=your function and num_envs=N instead"
        )
    kwargs = dict(spec.kwargs)
    mode = kwargs.pop("vectorization_mode", None)
    kwargs.pop("num_envs", None)
    if kwargs.pop("wrappers", None) or kwargs.pop("vector_kwargs", None):
        raise ConfigError(
            f"this VectorEnv of {spec.id!r} has wrappers or vector options, which bcrl would not "
            "apply; register the wrapped env (bcrl.register_env) and pass its id"
        )
    registered = gym.spec(spec.id) if spec.id in gym.registry else None
    if registered is not None and kwargs.get("max_episode_steps") == registered.max_episode_steps:
        del kwargs["max_episode_steps"]  # the env's own vector class records its time limit
    if registered is None or kwargs != dict(registered.kwargs):
        raise ConfigError(
            f"this VectorEnv of {spec.id!r} was made with env options {kwargs}, which bcrl "
            "would not apply; register the env with them (bcrl.register_env) and pass its id"
        )
    mode = getattr(mode, "value", mode)
    workers = min(vec.num_envs, os.cpu_count() or 1) if mode == "async" else 0
    return spec.id, int(vec.num_envs), workers
