"""`--kernel fused` end to end: a whole `bcrl.train` run (gymnax CartPole-v1, REINFORCE with
baseline, backward, per step, 300 episodes, 1 seed) with each kernel, twice each (the second
run finds the compiled programs in the cache), env steps per second of training including
rollouts and bookkeeping. The two kernels' runs part after the first episodes (they agree to
rounding, not bit for bit), so each rate is over its own episodes.

    python -m benchmarks.fused_e2e [--out benchmarks/fused_e2e.json]
"""

import os
import sys
import time

import bcrl
from bcrl import TrainConfig
from benchmarks import write_result


def main(argv=None) -> int:
    out_path = (argv or sys.argv[1:] + ["--out", "benchmarks/fused_e2e.json"])[1]
    runs: dict[str, list[dict]] = {}
    for rep in range(2):
        for kernel in ("jax", "fused"):
            cfg = TrainConfig(env="gymnax:CartPole-v1", episodes=300, seeds=(0,), kernel=kernel)
            t = time.perf_counter()
            result = bcrl.train(cfg)
            seconds = time.perf_counter() - t
            steps = int(result.metrics["length"].sum())
            runs.setdefault(kernel, []).append(
                {
                    "run": rep + 1,
                    "seconds": seconds,
                    "env_steps": steps,
                    "steps_per_s": steps / seconds,
                }
            )
    out = {
        "load": os.getloadavg()[0],
        "runs": runs,
        "warm_ratio_fused_over_jax": runs["fused"][1]["steps_per_s"]
        / runs["jax"][1]["steps_per_s"],
    }
    write_result(out, out_path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
