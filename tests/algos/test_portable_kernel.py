"""The fused kernel computes the same bits whatever the CPU's instruction set: builds for
several -march levels, each in its own process (one build per process), train REINFORCE with a
baseline (backward) and A2C (forward) for a few hundred episodes, and a Gaussian policy in
chunks, and must agree bit for bit (the orders share the kernel's arithmetic: one each). A build
with floating-point contraction left on (FMA where the CPU has it, as the kernel was built
before) must not: that shows the comparison can fail."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from bcrl.algos import fused

pytestmark = pytest.mark.skipif(fused.compiler() is None, reason="no C++ compiler")

# Each config exercises a part of the arithmetic: the default 2x128 ReLU net (vector loops with
# no tail), odd widths with tanh, the entropy bonus and n-step bootstraps (A2C), the Gaussian
# policy's exp of log-std, chunks and clipping.
RUNS = {
    "reinforce-baseline-backward": dict(order="backward", episodes=300, lr=1e-4),
    "a2c-forward": dict(
        algo="a2c", order="forward", n_steps=5, entropy_coef=0.01, hidden=(64, 37),
        activation="tanh", episodes=300, lr=3e-4,
    ),
    "gaussian-chunks": dict(
        env="gymnax:Pendulum-v1", order="backward", granularity="chunk:4", max_grad_norm=0.5,
        hidden=(32, 32), episodes=20, lr=1e-3,
    ),
}  # fmt: skip

SCRIPT = """
import hashlib, json, sys
import numpy as np, jax
from bcrl.algos import fused
flags, runs = json.loads(sys.argv[1]), json.loads(sys.argv[2])
fused.FLAGS, fused.PORTABLE_MARCH = tuple(flags["flags"]), {}
fused.march = lambda which=None: flags["march"]
import bcrl
out = {}
for name, kw in runs.items():
    kw.setdefault("env", "gymnax:CartPole-v1")
    kw["hidden"] = tuple(kw.get("hidden", (128, 128)))
    r = bcrl.train(bcrl.TrainConfig(seeds=(0, 1), kernel="fused", **kw))
    h = hashlib.sha256()
    for leaf in jax.tree.leaves(r.state.params):
        h.update(np.asarray(leaf).tobytes())
    m = r.metrics.drop(columns="wall_time_s")
    h.update(m.to_numpy(np.float64).tobytes())
    out[name] = {"digest": h.hexdigest(), "returns": m["return"].tolist()}
print(json.dumps(out))
"""


def _train_with(flags, march, tmp_path):
    env = {**os.environ, "BCRL_CACHE_DIR": str(tmp_path / "cache")}
    done = subprocess.run(
        [sys.executable, "-c", SCRIPT, json.dumps({"flags": flags, "march": march}),
         json.dumps(RUNS)],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def _supports(march: str) -> bool:
    cxx = fused.compiler()
    done = subprocess.run(
        [cxx, f"-march={march}", "-dM", "-E", "-x", "c++", os.devnull],
        capture_output=True,
        text=True,
    )
    return done.returncode == 0


@pytest.mark.skipif(os.uname().machine != "x86_64", reason="instruction-set levels of x86-64")
def test_builds_for_other_instruction_sets_compute_the_same_bits(tmp_path):
    # v4 (AVX-512) and v3 (AVX2) run only on a CPU that has them: each level the CPU has
    flags = fused._cpu_flags()
    has = {
        "x86-64": True,
        "x86-64-v2": True,
        "x86-64-v3": fused.X86_64_V3 <= flags,
        "x86-64-v4": fused.X86_64_V3 | {"avx512f", "avx512bw", "avx512cd", "avx512dq", "avx512vl"}
        <= flags,
        "native": True,
    }
    levels = [m for m, ok in has.items() if ok and _supports(m)]
    assert len(levels) >= 3
    results = {m: _train_with(list(fused.FLAGS), m, tmp_path) for m in levels}
    base = results["x86-64-v2"]
    for m, got in results.items():
        for name in RUNS:
            assert got[name]["digest"] == base[name]["digest"], (m, name)
    # the runs learned (seed 0's first 300 rows): a run that stood still would agree trivially
    returns = base["reinforce-baseline-backward"]["returns"][:300]
    assert sum(returns[-50:]) > 2 * sum(returns[:50])
    # contraction on (GCC's default): on a CPU with FMA the bits move, so the check can fail
    if "fma" in open("/proc/cpuinfo").read():
        contracted = [f for f in fused.FLAGS if f != "-ffp-contract=off"]
        fma = _train_with(contracted, "native", tmp_path)
        assert any(fma[n]["digest"] != base[n]["digest"] for n in RUNS)


def test_the_default_build_is_portable_and_runs_record_theirs(monkeypatch):
    monkeypatch.delenv("BCRL_KERNEL_BUILD", raising=False)
    assert fused.build() == "portable"
    assert "-ffp-contract=off" in fused.flags()
    assert "-march=native" not in fused.flags()
    if os.uname().machine == "x86_64":  # v3 where the CPU has AVX2 and the rest of v3
        want = "x86-64-v3" if fused.X86_64_V3 <= fused._cpu_flags() else "x86-64-v2"
        assert f"-march={want}" in fused.flags()
        monkeypatch.setattr(fused, "_cpu_flags", lambda: {"avx", "sse4_2"})
        assert "-march=x86-64-v2" in fused.flags()
        monkeypatch.undo()
    rec = fused.build_record()
    assert rec["build"] == "portable" and rec["flags"] == " ".join(fused.flags())
    assert rec["library"] == fused._library_path().stem.removeprefix("episode-")
    monkeypatch.setenv("BCRL_KERNEL_BUILD", "native")
    assert "-march=native" in fused.flags() and fused.build_record()["build"] == "native"
    assert fused._library_path() != fused._library_path("portable")
    monkeypatch.setenv("BCRL_KERNEL_BUILD", "avx512")
    with pytest.raises(Exception, match="BCRL_KERNEL_BUILD must be one of portable, native"):
        fused.build()


def test_the_kernel_uses_no_libm_function_that_may_differ_by_cpu():
    """expf, logf, tanhf and powf dispatch on CPU features in glibc: the kernel calls its own."""
    source = fused.SOURCE.read_text()
    for name in ("std::exp(", "std::log(", "std::tanh(", "std::pow(", "std::expf", "std::logf"):
        assert name not in source, name
    cxx = fused.compiler()
    if shutil.which("nm") and cxx:
        lib = fused.ensure_built()
        undefined = subprocess.run(["nm", "-D", "--undefined-only", str(lib)],
                                   capture_output=True, text=True).stdout  # fmt: skip
        for name in ("expf", "logf", "tanhf", "powf", "exp@", "log@", "tanh@", "pow@"):
            assert f" {name}" not in undefined, name
