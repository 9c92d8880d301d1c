"""What is needed to reproduce a run: versions of bcrl and its main libraries, the git commit,
the machine."""

from __future__ import annotations

import os
import subprocess
from importlib import metadata
from pathlib import Path

from bcrl.config import TrainConfig, on_fused_kernel

_PACKAGES = ("bcrl", "jax", "jaxlib", "flax", "optax", "gymnax", "gymnasium", "numpy")


def versions() -> dict:
    out: dict[str, str | None] = {}
    for name in _PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    out["git_commit"] = git_commit()
    return out


def git_commit() -> str | None:
    try:
        here = Path(__file__).resolve().parent
        r = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True, timeout=5
        )
        if r.returncode != 0:
            return None
        # "-dirty": the package's own code differs from the commit (not data files elsewhere
        # in the tree, such as a run store being written under docs/)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no", "--", "."],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout
        return r.stdout.strip() + ("-dirty" if dirty.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


def machine() -> dict:
    """CPU model, cores and memory of this machine (Linux /proc; None where unreadable)."""
    cpu, mem_gib = None, None
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
        mem_kib = Path("/proc/meminfo").read_text().splitlines()[0].split()[1]
        mem_gib = round(int(mem_kib) / 2**20, 1)
    except (OSError, IndexError, ValueError):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "memory_gib": mem_gib}


NATIVE_BEFORE_BUILDS = (
    "fused kernel, build not recorded (-march=native, before portable builds: bits tied to the CPU)"
)


def kernel_of(record: dict) -> str:
    """What computed a stored run's updates, from its record: the JAX path, or the fused
    kernel and its build (runs from before builds were recorded had the -march=native one)."""
    build = record.get("kernel_build")
    if build:
        return f"fused kernel, {build.get('build')} build (-march={build.get('march')})"
    try:
        cfg = TrainConfig.from_dict({**record["config"], "seeds": [0]})
    except Exception:  # noqa: BLE001 - an unreadable config is reported as such elsewhere
        return "not recorded"
    if on_fused_kernel(cfg):
        return NATIVE_BEFORE_BUILDS
    return "JAX path"
