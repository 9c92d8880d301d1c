"""`--kernel fused`: a whole episode of per-step REINFORCE (with baseline) or A2C as one call
into C++ (`fused_episode.cc`, an XLA FFI custom call inside the compiled program), for the
common case: a categorical or diagonal Gaussian policy, 1-3 ReLU or tanh hidden layers, Adam or
SGD (clipped or not), one optimizer step per step or per chunk of K steps, the live or the
frozen baseline, gradients at the current parameters or at the episode's start; A2C's n-step
targets (bootstrapped from the value net as it is at each step) and entropy bonus, one env per
seed. Same math as `Reinforce.update` and `A2C.update`; a vmapped seed batch is one call, its
seeds split over threads
(`threads`); results agree with it to float32 rounding (about 1e-6 after a 500-step
sweep; not bit for bit, so fused runs get their own store keys). The JAX path stays the
reference; `--kernel auto`, the default, takes the kernel wherever it applies (`choose`).

The kernel is compiled on first use with the system's C++ compiler ($CXX, else g++) against
the headers jaxlib ships (`jax.ffi.include_dir()`), into bcrl's cache folder (beside the
compilation cache; safe to delete); nothing is downloaded. It is built portable by default:
floating-point contraction off (no FMA), no reduction whose order follows the vector width,
and its own exp/log/tanh/pow from IEEE-754's basic operations (libm's pick their code by
CPU), for x86-64-v3 where the CPU has AVX2 and x86-64-v2 elsewhere, so any x86-64 CPU
computes the same bits. BCRL_KERNEL_BUILD=native builds for this CPU's whole instruction set
(-march=native, the same arithmetic); every run records which build trained it
(`build_record`).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import optax

from bcrl import cache
from bcrl.algos.common import StepStats, TrainState, episode_info, guard_divergence
from bcrl.config import fused_gap
from bcrl.core import order as curriculum
from bcrl.errors import ConfigError

SOURCE = Path(__file__).with_name("fused_episode.cc")
TARGET = "bcrl_reinforce_episode"
# -ffp-contract=off: no a*b+c fused into one FMA (rounded once instead of twice), which CPUs
# without FMA cannot do; -fno-math-errno lets sqrt vectorize (exact either way); no -ffast-math
# (it would reorder sums)
FLAGS = ("-O3", "-ffp-contract=off", "-fno-math-errno", "-std=c++17", "-shared", "-fPIC")
BUILDS = ("portable", "native")
# The portable build's instruction set per machine architecture: x86-64-v3 (AVX2, 256-bit
# vectors) where the CPU has it, else x86-64-v2 (SSE4.2, every x86-64 CPU since about 2009);
# the arithmetic is the same at every level (no contraction, no reassociation, our own
# exp/log), so the bits are too: tested for x86-64, v2, v3, v4 and native. Elsewhere the
# compiler's default.
PORTABLE_MARCH = {"x86_64": "x86-64-v2", "aarch64": "armv8-a"}
X86_64_V3 = {"avx", "avx2", "bmi1", "bmi2", "f16c", "fma", "abm", "movbe", "xsave"}


def _cpu_flags() -> set[str]:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("flags"):
                return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def build() -> str:
    """The kernel build this process uses: $BCRL_KERNEL_BUILD (portable | native), else
    portable."""
    text = os.environ.get("BCRL_KERNEL_BUILD", "portable")
    if text not in BUILDS:
        raise ConfigError(f"BCRL_KERNEL_BUILD must be one of {', '.join(BUILDS)}, got {text!r}")
    return text


def march(which: str | None = None) -> str | None:
    """-march of a build: 'native', or the portable target of this architecture (None where
    there is none: the compiler's default)."""
    which = which or build()
    if which == "native":
        return "native"
    machine = platform.machine()
    if machine == "x86_64" and X86_64_V3 <= _cpu_flags():
        return "x86-64-v3"
    return PORTABLE_MARCH.get(machine)


def flags(which: str | None = None) -> tuple[str, ...]:
    target = march(which)
    return (*FLAGS, *((f"-march={target}",) if target else ()))


def compiler() -> str | None:
    return os.environ.get("CXX") or shutil.which("g++") or shutil.which("c++")


@lru_cache(maxsize=4)
def _compiler_version(cxx: str) -> str | None:
    try:
        done = subprocess.run([cxx, "--version"], capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.SubprocessError):
        return None
    lines = done.stdout.strip().splitlines()
    return lines[0] if lines else None


def build_record(which: str | None = None) -> dict:
    """What a run trained on the kernel records of its build: the build, its -march, the
    flags, the compiler, and the library's digest (source, flags and JAX version)."""
    which = which or build()
    cxx = compiler()
    return {
        "build": which,
        "march": march(which),
        "flags": " ".join(flags(which)),
        "compiler": _compiler_version(cxx) if cxx else None,
        "library": _library_path(which).stem.removeprefix("episode-"),
    }


def choose(cfg, algo) -> tuple[str, str | None]:
    """The kernel `cfg` trains with, and why not the fused one where `auto` fell back: `jax`
    and `fused` as asked (fused refuses what it does not cover), `auto` the fused kernel where
    it applies and builds, else the JAX path."""
    if cfg.kernel == "jax":
        return "jax", None
    reason = fused_gap(cfg)
    if cfg.kernel == "fused":
        if reason is not None:
            raise ConfigError(f"`kernel` fused does not support {reason}; use `kernel` jax")
        ensure_built()
        return "fused", None
    if reason is not None:
        return "jax", f"the fused kernel does not cover {reason}"
    try:
        ensure_built()
    except ConfigError as e:  # no compiler, or it failed: the JAX path
        return "jax", "the fused kernel " + str(e).removeprefix("`kernel` fused ")
    return "fused", None


def _library_path(which: str | None = None) -> Path:
    made_from = SOURCE.read_bytes() + jax.__version__.encode() + " ".join(flags(which)).encode()
    digest = hashlib.sha256(made_from).hexdigest()[:16]
    return cache.root() / "fused" / f"episode-{digest}.so"


def ensure_built() -> Path:
    """Compile (once per source, flags and JAX version) and register this process's build of the
    kernel; a ConfigError if no compiler is found or it fails."""
    return _ensure_built(build())


@lru_cache(maxsize=1)  # one build per process: the FFI target has one name
def _ensure_built(which: str) -> Path:
    lib = _library_path(which)
    if not lib.is_file():
        cxx = compiler()
        if cxx is None:
            raise ConfigError("`kernel` fused needs a C++ compiler (g++ or $CXX); none found")
        try:
            lib.parent.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise ConfigError(
                f"`kernel` fused cannot write its library to {lib.parent} ({e.strerror}); "
                "set BCRL_CACHE_DIR to a writable folder"
            ) from None
        tmp = lib.with_suffix(f".{os.getpid()}.tmp")
        cmd = [cxx, *flags(which), f"-I{jax.ffi.include_dir()}", str(SOURCE), "-o", str(tmp)]
        done = subprocess.run(cmd, capture_output=True, text=True)
        if done.returncode != 0:
            last = (done.stderr.strip().splitlines() or ["no message"])[-1]
            raise ConfigError(f"`kernel` fused: compiling {SOURCE.name} failed: {last}")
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


def _adam(state):
    """The ScaleByAdamState inside an optax state (adam, or clipping chained before it); None
    for SGD, whose state holds nothing."""
    if isinstance(state, optax.ScaleByAdamState):
        return state
    if type(state) is tuple:
        for part in state:
            if (found := _adam(part)) is not None:
                return found
    return None


def _with_adam(state, new):
    """`state` with its ScaleByAdamState replaced by `new`."""
    if isinstance(state, optax.ScaleByAdamState):
        return new
    if type(state) is tuple:
        return tuple(_with_adam(part, new) for part in state)
    return state


def threads() -> int:
    """Threads the kernel splits a batch's seeds over: $BCRL_FUSED_THREADS, else the cores
    this process may run on. Results do not depend on it (each seed is computed alone)."""
    text = os.environ.get("BCRL_FUSED_THREADS")
    if text is not None:
        if not (text.isascii() and text.isdigit() and int(text) >= 1):
            raise ConfigError(f"BCRL_FUSED_THREADS must be a positive integer, got {text!r}")
        return int(text)
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def update(algo, state, traj, episode, key, returns, weights, frozen_v=None, boot=None):
    """`algo.update` (REINFORCE, A2C) on the kernel: the sweep over the episode in curriculum
    order, the divergence guard and the episode's statistics, as `train_on_episode` gives
    them on the JAX path."""
    order = curriculum.ordered_steps(algo.order, traj.length, algo.max_len, episode, key)
    args = (traj.obs, traj.actions, returns, weights, order, traj.length)
    params, opt_state, sums = sweep(
        algo, state.params, state.opt_state, *args, frozen_v=frozen_v, boot=boot
    )
    stats = StepStats(*sums)
    new = guard_divergence(state, TrainState(params, opt_state, state.diverged), stats)
    k = algo.granularity.steps_per_update or 1
    n_updates = (jnp.asarray(traj.length, jnp.int32) + k - 1) // k  # the schedule's chunks
    return new, episode_info(stats, n_updates, new.diverged)


def sweep(
    algo, params, opt_state, obs, actions, returns, weights, order, length, frozen_v=None, boot=None
):
    """The episode's per-step updates in `order` (time indices, the first `length` real):
    returns (params, opt_state, (policy loss, value loss, policy grad norm, value grad norm)
    summed over the steps). `frozen_v`: V(s_t) of the episode's start (--baseline frozen).
    `boot`: A2C's (states bootstrapped from, coef_t); the target is then
    returns_t + coef_t V(s_boot_t), V as the value net is at the step."""
    cfg = algo.cfg
    with_value = "value" in params
    empty = jnp.zeros(0, jnp.float32)
    adam_pi = _adam(opt_state["policy"])
    pol = params["policy"]
    policy_args = (
        _flat(pol),
        *((_flat(adam_pi.mu), _flat(adam_pi.nu)) if adam_pi else (empty,) * 2),
    )
    adam_v = _adam(opt_state["value"]) if with_value else None
    if with_value:
        val = params["value"]
        value_args = (
            _flat(val),
            *((_flat(adam_v.mu), _flat(adam_v.nu)) if adam_v else (empty,) * 2),
        )
    else:
        value_args = (empty,) * 3
    steps_taken = [a.count if a is not None else jnp.int32(0) for a in (adam_pi, adam_v)]
    frozen = frozen_v is not None
    zeros = jnp.zeros(returns.shape, jnp.float32)
    boot_obs, boot_coef = boot if boot is not None else (obs, zeros)  # unread without boot
    # actions as float32 for both heads: categorical indices are small integers, exact in it
    args = (
        obs, actions.astype(jnp.float32), returns, weights, order, jnp.reshape(length, (1,)),
        frozen_v if frozen else zeros, boot_obs.astype(jnp.float32), boot_coef,
        *policy_args, *value_args, jnp.stack(steps_taken).astype(jnp.int32),
    )  # fmt: skip
    first = 9  # the first parameter buffer: it and those after it are updated in place
    shapes = [jax.ShapeDtypeStruct(a.shape, a.dtype) for a in args[first:]]
    shapes.append(jax.ShapeDtypeStruct((4,), jnp.float32))
    call = jax.ffi.ffi_call(
        TARGET,
        shapes,
        input_output_aliases={i: i - first for i in range(first, first + 7)},
        vmap_method="broadcast_all",  # a batch's seeds in one call, over `threads` threads
    )
    h1, h2, h3 = (*cfg.hidden, 0, 0)[:3]
    p, pm, pv, q, qm, qv, counts, stats = call(
        *args,
        h1=np.int64(h1),
        h2=np.int64(h2),
        h3=np.int64(h3),
        n_actions=np.int64(algo.n_actions if algo.dist.discrete else algo.dist.dim),
        gaussian=np.int64(not algo.dist.discrete),
        with_value=np.int64(with_value),
        activation=np.int64(("relu", "tanh").index(cfg.activation)),
        adam=np.int64(cfg.optimizer == "adam"),
        frozen=np.int64(frozen),
        at_start=np.int64(cfg.gradient_at == "episode-start"),
        chunk=np.int64(algo.granularity.steps_per_update or 1),
        bootstrap=np.int64(boot is not None),
        lr_pi=np.float32(cfg.lr),
        lr_v=np.float32(cfg.value_rate),
        b1=np.float32(0.9),
        b2=np.float32(0.999),
        eps=np.float32(1e-8),
        max_norm=np.float32(cfg.max_grad_norm or 0.0),
        entropy=np.float32(cfg.entropy_coef if cfg.algo == "a2c" else 0.0),
        threads=np.int64(threads()),
    )
    new_params = {"policy": _unflat(p, pol)}
    new_opt = dict(opt_state)
    if adam_pi is not None:
        adam = adam_pi._replace(count=counts[0], mu=_unflat(pm, pol), nu=_unflat(pv, pol))
        new_opt["policy"] = _with_adam(opt_state["policy"], adam)
    if with_value:
        new_params["value"] = _unflat(q, val)
        if adam_v is not None:
            adam = adam_v._replace(count=counts[1], mu=_unflat(qm, val), nu=_unflat(qv, val))
            new_opt["value"] = _with_adam(opt_state["value"], adam)
    return new_params, new_opt, stats
