"""What evaluation during training costs (#11 item 1): the same config trained with and
without `eval_every`, side by side in one process, as a ratio of wall times (compilation
excluded: each config is trained once to warm up, then timed).

    python -m benchmarks.eval_cost [--out benchmarks/eval_cost.json]

Cases: gymnax CartPole (evaluation compiled, all episodes of all seeds in one call) and
Gymnasium CartPole (evaluation on the host); each evaluates every 20 episodes, 10 episodes
per mode (so 2 x 10 evaluation episodes per 20 training episodes).
"""

from __future__ import annotations

import argparse
import json
import os
import time

CASES = {
    "gymnax:CartPole-v1": dict(episodes=200, episodes_per_call=20),
    "CartPole-v1": dict(episodes=60),
}


def _timed(cfg) -> float:
    from bcrl.training import train

    train(cfg)  # compile
    t = time.perf_counter()
    train(cfg)
    return time.perf_counter() - t


def main(argv=None) -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--out", default="benchmarks/eval_cost.json")
    args = p.parse_args(argv)
    from bcrl import TrainConfig

    out = {"load_before": os.getloadavg()[0], "cases": {}}
    for env, kw in CASES.items():
        base = TrainConfig(
            env=env, algo="reinforce-baseline", seeds=(0, 1), lr=1e-3, kernel="jax", **kw
        )
        plain = _timed(base)
        evaluated = _timed(base.replace(eval_every=20, eval_episodes=10))
        out["cases"][env] = {
            "episodes": base.episodes,
            "plain_s": round(plain, 3),
            "with_eval_s": round(evaluated, 3),
            "ratio": round(evaluated / plain, 3),
        }
        print(env, out["cases"][env], flush=True)
    out["load_after"] = os.getloadavg()[0]
    with open(args.out, "w") as f:
        json.dump(out, f, indent=2)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
