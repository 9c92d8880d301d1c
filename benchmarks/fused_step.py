"""#16's fused per-step kernel behind its decision gate: one episode of per-step REINFORCE with
baseline (2 ReLU hidden layers, categorical policy, Adam) as one XLA FFI call into C++
(`benchmarks/fused/episode.cc`: forward, hand-written backward and both Adam steps per step,
fused) against bcrl's JAX path (`Reinforce.update`, jitted), on a fixed 500-step episode,
1 seed, side by side in one process. It checks first that both paths end the sweep at the
same parameters (float32 tolerance), in both orders, then times them.

    python -m benchmarks.fused_step [--out benchmarks/fused_step.json]

The kernel is compiled here with the system's g++ against the headers jaxlib ships
(`jax.ffi.include_dir()`); nothing is downloaded. The gate (#16): keep it in bcrl only if it is
at least 2x the JAX path at 1 seed.
"""

from __future__ import annotations

import ctypes
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from bcrl import TrainConfig, envs
from bcrl.algos import make_algorithm
from bcrl.core import order as curriculum
from bcrl.core.returns import discount_weights
from bcrl.core.trajectory import Trajectory

T = 500
SOURCE = Path(__file__).parent / "fused" / "episode.cc"
TARGET = "bcrl_reinforce_episode"


def build() -> Path:
    out = Path(tempfile.mkdtemp()) / "bcrl_fused.so"
    cmd = [
        "g++", "-O3", "-march=native", "-fno-math-errno", "-std=c++17", "-shared", "-fPIC",
        f"-I{jax.ffi.include_dir()}", str(SOURCE), "-o", str(out),
    ]  # fmt: skip
    subprocess.run(cmd, check=True)
    lib = ctypes.cdll.LoadLibrary(str(out))
    jax.ffi.register_ffi_target(TARGET, jax.ffi.pycapsule(lib.BcrlReinforceEpisode), "cpu")
    return out


def _flat(tree):
    leaves = jax.tree.leaves(tree)
    return jnp.concatenate([x.ravel() for x in leaves])


def _unflat(flat, like):
    leaves, treedef = jax.tree.flatten(like)
    sizes = np.cumsum([x.size for x in leaves])[:-1]
    parts = jnp.split(flat, sizes)
    return jax.tree.unflatten(
        treedef, [p.reshape(x.shape) for p, x in zip(parts, leaves, strict=True)]
    )


def fused_update(algo, state, traj: Trajectory, episode, key):
    """The same sweep as `algo.update` for granularity step, as one FFI call."""
    cfg = algo.cfg
    g = algo.returns(traj)
    w = discount_weights(algo.max_len, cfg.gamma, cfg.discount_policy_gradient)
    idx = curriculum.ordered_steps(algo.order, traj.length, algo.max_len, episode, key)
    (adam_pi, *_), (adam_v, *_) = state.opt_state["policy"], state.opt_state["value"]
    pol, val = state.params["policy"], state.params["value"]
    args = (
        traj.obs, traj.actions, g, w, idx, traj.length.reshape(1),
        _flat(pol), _flat(adam_pi.mu), _flat(adam_pi.nu),
        _flat(val), _flat(adam_v.mu), _flat(adam_v.nu),
        jnp.stack([adam_pi.count, adam_v.count]),
    )  # fmt: skip
    shapes = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in args[6:]]
    shapes.append(jax.ShapeDtypeStruct((4,), jnp.float32))
    call = jax.ffi.ffi_call(TARGET, shapes, input_output_aliases={i: i - 6 for i in range(6, 13)})
    h1, h2 = cfg.hidden
    outs = call(
        *args,
        h1=np.int64(h1),
        h2=np.int64(h2),
        n_actions=np.int64(algo.n_actions),
        lr_pi=np.float32(cfg.lr),
        lr_v=np.float32(cfg.value_rate),
        b1=np.float32(0.9),
        b2=np.float32(0.999),
        eps=np.float32(1e-8),
    )
    p, pm, pv, q, qm, qv, counts, stats = outs
    params = {"policy": _unflat(p, pol), "value": _unflat(q, val)}
    opt_state = {
        "policy": (
            adam_pi._replace(count=counts[0], mu=_unflat(pm, pol), nu=_unflat(pv, pol)),
            *state.opt_state["policy"][1:],
        ),
        "value": (
            adam_v._replace(count=counts[1], mu=_unflat(qm, val), nu=_unflat(qv, val)),
            *state.opt_state["value"][1:],
        ),
    }
    return state._replace(params=params, opt_state=opt_state), stats


def episode() -> Trajectory:
    rng = np.random.default_rng(0)
    return Trajectory(
        obs=jnp.asarray(rng.normal(size=(T, 4)), jnp.float32),
        actions=jnp.asarray(rng.integers(0, 2, T), jnp.int32),
        rewards=jnp.ones(T, jnp.float32),
        length=jnp.int32(T),
        terminated=jnp.bool_(True),
        last_obs=jnp.zeros(4, jnp.float32),
    )


def main(argv=None) -> int:
    out_path = (argv or sys.argv[1:] + ["--out", "benchmarks/fused_step.json"])[1]
    build()
    spec = envs.resolve("gymnax:CartPole-v1")
    traj = episode()
    key = jax.random.PRNGKey(1)
    agreement = {}
    contenders = {}
    for order in ("backward", "forward"):
        cfg = TrainConfig(env="gymnax:CartPole-v1", algo="reinforce-baseline", order=order)
        algo = make_algorithm(cfg, spec)
        state = algo.init(jax.random.PRNGKey(0))
        jax_path = jax.jit(algo.update)
        fused = jax.jit(lambda s, t, e, k, a=algo: fused_update(a, s, t, e, k))
        ref, _ = jax_path(state, traj, jnp.int32(0), key)
        got, _ = fused(state, traj, jnp.int32(0), key)
        diffs = [
            float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
            for x, y in zip(jax.tree.leaves(ref.params), jax.tree.leaves(got.params), strict=True)
        ]
        scale = max(float(np.max(np.abs(np.asarray(x)))) for x in jax.tree.leaves(ref.params))
        moved = max(
            float(np.max(np.abs(np.asarray(x) - np.asarray(y))))
            for x, y in zip(jax.tree.leaves(ref.params), jax.tree.leaves(state.params), strict=True)
        )
        agreement[order] = {
            "max_abs_param_diff": max(diffs),
            "largest_param": scale,
            "largest_move_in_the_sweep": moved,
        }
        if order == "backward":
            contenders = {"jax path": (jax_path, state), "fused ffi": (fused, state)}
    rates: dict[str, list[float]] = {n: [] for n in contenders}
    for _ in range(7):
        for name, (f, state) in contenders.items():
            t = time.perf_counter()
            for _ in range(10):
                new, _ = f(state, traj, jnp.int32(0), key)
            jax.block_until_ready(new)
            rates[name].append(10 * T / (time.perf_counter() - t))
    out = {
        "load": os.getloadavg()[0],
        "network": "2x128 ReLU, CartPole (4 inputs, 2 actions), REINFORCE with baseline, Adam",
        "updates_per_s": {
            n: {"median": statistics.median(r), "min": min(r), "max": max(r)}
            for n, r in rates.items()
        },
        "agreement_after_one_500_step_sweep": agreement,
    }
    out["ratio_fused_over_jax"] = (
        out["updates_per_s"]["fused ffi"]["median"] / out["updates_per_s"]["jax path"]["median"]
    )
    with open(out_path, "w") as f:
        json.dump(out, f, indent=2)
        f.write("\n")
    print(json.dumps(out, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
