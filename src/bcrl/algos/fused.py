"""`--kernel fused`: a whole episode of per-step REINFORCE (with baseline) as one call into C++
(`fused_episode.cc`, an XLA FFI custom call inside the compiled program), for the common case:
categorical policy, 2 ReLU hidden layers, Adam, one optimizer step per step (granularity step),
live baseline, gradients at the current parameters. Same math as `Reinforce.update`; results
agree with it to float32 rounding (about 1e-6 after a 500-step sweep; not bit for bit, so
fused runs get their own store keys). The JAX path stays the reference and the default.

The kernel is compiled on first use with the system's C++ compiler ($CXX, else g++) against
the headers jaxlib ships (`jax.ffi.include_dir()`), into bcrl's cache folder (beside the
compilation cache; safe to delete); nothing is downloaded.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from bcrl.errors import ConfigError

SOURCE = Path(__file__).with_name("fused_episode.cc")
TARGET = "bcrl_reinforce_episode"
# -fno-math-errno lets sqrt vectorize (results unchanged); no -ffast-math (it would reorder sums)
FLAGS = ("-O3", "-march=native", "-fno-math-errno", "-std=c++17", "-shared", "-fPIC")


def unsupported(cfg, algo) -> str | None:
    """Why `cfg` cannot run on the fused kernel, or None."""
    checks = [
        (cfg.algo in ("reinforce", "reinforce-baseline"), f"algo {cfg.algo!r}"),
        (algo.dist.discrete, "continuous actions"),
        (len(cfg.hidden) == 2, f"hidden {list(cfg.hidden)} (it needs two hidden layers)"),
        (cfg.activation == "relu", f"activation {cfg.activation!r}"),
        (cfg.optimizer == "adam", f"optimizer {cfg.optimizer!r}"),
        (cfg.granularity == "step", f"granularity {cfg.granularity!r}"),
        (cfg.baseline == "live", f"baseline {cfg.baseline!r}"),
        (cfg.gradient_at == "current", f"gradient-at {cfg.gradient_at!r}"),
        (not cfg.diagnostics, "diagnostics"),
        (cfg.max_grad_norm is None, "max-grad-norm"),
    ]
    for ok, what in checks:
        if not ok:
            return what
    return None


def _library_path() -> Path:
    from bcrl import cache

    made_from = SOURCE.read_bytes() + jax.__version__.encode() + " ".join(FLAGS).encode()
    digest = hashlib.sha256(made_from).hexdigest()[:16]
    return cache.root() / "fused" / f"episode-{digest}.so"


@lru_cache(maxsize=1)
def ensure_built() -> Path:
    """Compile (once per source, flags and JAX version) and register the kernel; a ConfigError if no
    compiler is found or it fails."""
    lib = _library_path()
    if not lib.is_file():
        cxx = os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")
        if cxx is None:
            raise ConfigError("--kernel fused needs a C++ compiler (g++ or $CXX); none found")
        try:
            lib.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(
                f"--kernel fused cannot write its library to {lib.parent} ({e.strerror}); "
                "set BCRL_CACHE_DIR to a writable folder"
            ) from None
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        cmd = [cxx, *FLAGS, f"-I{jax.ffi.include_dir()}", str(SOURCE), "-o", str(tmp)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise ConfigError(f"--kernel fused: compiling {SOURCE.name} failed: {last}")
        os.replace(tmp, lib)  # atomic: a concurrent build never loads half a file
    handle = ctypes.cdll.LoadLibrary(str(lib))
    jax.ffi.register_ffi_target(TARGET, jax.ffi.pycapsule(handle.BcrlReinforceEpisode), "cpu")
    return lib


def _flat(tree) -> jax.Array:
    leaves = jax.tree.leaves(tree)
    if not leaves:
        return jnp.zeros(0, jnp.float32)
    return jnp.concatenate([x.ravel() for x in leaves])


def _unflat(flat, like):
    leaves, treedef = jax.tree.flatten(like)
    sizes = np.cumsum([x.size for x in leaves])[:-1]
    parts = jnp.split(flat, sizes)
    return jax.tree.unflatten(
        treedef, [p.reshape(x.shape) for p, x in zip(parts, leaves, strict=True)]
    )


def sweep(algo, params, opt_state, obs, actions, returns, weights, order, length):
    """The episode's per-step updates in `order` (time indices, the first `length` real):
    returns (params, opt_state, (policy loss, value loss, policy grad norm, value grad norm)
    summed over the steps). opt_state entries are optax.adam's (ScaleByAdamState, EmptyState)."""
    cfg = algo.cfg
    with_value = "value" in params
    adam_pi = opt_state["policy"][0]
    pol = params["policy"]
    if with_value:
        adam_v, val = opt_state["value"][0], params["value"]
        value_args = (_flat(val), _flat(adam_v.mu), _flat(adam_v.nu))
        value_count = adam_v.count
    else:
        value_args = (jnp.zeros(0, jnp.float32),) * 3
        value_count = jnp.int32(0)
    args = (
        obs, actions, returns, weights, order, jnp.reshape(length, (1,)),
        _flat(pol), _flat(adam_pi.mu), _flat(adam_pi.nu), *value_args,
        jnp.stack([adam_pi.count, value_count]).astype(jnp.int32),
    )  # fmt: skip
    shapes = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in args[6:]]
    shapes.append(jax.ShapeDtypeStruct((4,), jnp.float32))
    call = jax.ffi.ffi_call(
        TARGET,
        shapes,
        input_output_aliases={i: i - 6 for i in range(6, 13)},
        vmap_method="sequential",  # seeds of a batch one after another
    )
    h1, h2 = cfg.hidden
    p, pm, pv, q, qm, qv, counts, stats = call(
        *args,
        h1=np.int64(h1),
        h2=np.int64(h2),
        n_actions=np.int64(algo.n_actions),
        with_value=np.int64(with_value),
        lr_pi=np.float32(cfg.lr),
        lr_v=np.float32(cfg.value_rate),
        b1=np.float32(0.9),
        b2=np.float32(0.999),
        eps=np.float32(1e-8),
    )
    new_params = {"policy": _unflat(p, pol)}
    new_opt = {
        "policy": (
            adam_pi._replace(count=counts[0], mu=_unflat(pm, pol), nu=_unflat(pv, pol)),
            *opt_state["policy"][1:],
        )
    }
    if with_value:
        new_params["value"] = _unflat(q, val)
        new_opt["value"] = (
            adam_v._replace(count=counts[1], mu=_unflat(qm, val), nu=_unflat(qv, val)),
            *opt_state["value"][1:],
        )
    return new_params, new_opt, stats
