"""How much of a PPO or A2C round's work is real steps (#46 item 3: "padding to the longest
episode"), at the peer benchmark's settings (`benchmarks.algos.ALGOS`).

bcrl plays a round of N whole episodes side by side and trains on them together: the rollout
steps every env until the round's longest episode ends, and each optimizer step takes K steps
of each of the N episodes (positions cK .. cK+K-1 in its order) until the longest is spent.
Seeds trained in one batch run to the longest of the batch. The peers step fixed-length
rollouts with auto-reset and shuffle the steps into full minibatches: all their slots are
real. This reads each seed's episode lengths from a run at the benchmark's budget and counts,
per lane (the twin of a lone seed is a second lane), the real steps against the slots computed:

    rollout: sum of the round's lengths / (N x the batch's longest episode of the round)
    update:  sum of the round's lengths / (N x K x the batch's most chunks of the round)

(a seed that has spent its budget plays rounds of no steps while its batch trains on).

Seeds 10-19 as the speed benchmark's ten seeds, in batches of 2 (the default on a CPU) and in
one batch of ten; seed 100 alone (with its twin, identical, so its own rounds). Writes
benchmarks/padding.json.

    python -m benchmarks.padding
"""

from __future__ import annotations

import math

import numpy as np

from benchmarks import write_result
from benchmarks.algos import ALGOS

SETTINGS = ("ppo", "a2c")
BATCHES = {
    "1 seed": [[100]],
    "10 seeds, batches of 2": [[s, s + 1] for s in range(10, 20, 2)],
    "10 seeds, one batch": [list(range(10, 20))],
}


def lengths_by_round(metrics, n_envs: int) -> dict[int, np.ndarray]:
    """Seed -> (rounds, n_envs) episode lengths, the last (partial) round dropped."""
    out = {}
    for seed, rows in metrics.groupby("seed"):
        lengths = rows.sort_values("episode")["length"].to_numpy()
        rounds = len(lengths) // n_envs
        out[int(seed)] = lengths[: rounds * n_envs].reshape(rounds, n_envs)
    return out


def real_fractions(by_seed: dict, batches: list[list[int]], k: int) -> dict:
    """Real steps over computed slots, rollout and update, summed over the batches' rounds."""
    real = rollout = update = 0
    for batch in batches:
        rounds = max(len(by_seed[s]) for s in batch)
        # a seed past its budget plays rounds of no steps while its batch trains on
        lens = np.stack([np.pad(by_seed[s], ((0, rounds - len(by_seed[s])), (0, 0)))
                         for s in batch])  # (lanes, rounds, n_envs)  # fmt: skip
        lanes, _, n_envs = lens.shape
        longest = lens.max(axis=(0, 2))  # the batch's longest episode of each round
        chunks = np.array([math.ceil(x / k) for x in longest])
        real += int(lens.sum())
        rollout += int(lanes * n_envs * longest.sum())
        update += int(lanes * n_envs * k * chunks.sum())
    return {"real_steps": real, "rollout": real / rollout, "update": real / update}


def share(f: dict) -> str:
    """'77% / 74%': the real shares of the rollout's and the update's slots, as quoted."""
    return f"{f['rollout']:.0%} / {f['update']:.0%}"


def measure(algo: str) -> dict:
    from bcrl import TrainConfig, api

    a = ALGOS[algo]
    fields = {**a["bcrl"], **a["arms"]["forward"]}
    k = int(fields["granularity"].split(":")[1])
    n_envs = fields["num_envs"]
    out = {"steps": a["steps"], "k": k, "num_envs": n_envs}
    by_seed = {}
    for seeds in ([100], range(10, 20)):  # the bits of a seed do not depend on its batch
        cfg = TrainConfig(**fields, seeds=tuple(seeds), total_steps=a["steps"], episodes=a["steps"])
        by_seed.update(lengths_by_round(api.train(cfg, progress=False).metrics, n_envs))
    for label, batches in BATCHES.items():
        out[label] = real_fractions(by_seed, batches, k)
    return out


def main() -> int:
    out = {algo: measure(algo) for algo in SETTINGS}
    for algo, r in out.items():
        for label in BATCHES:
            print(f"{algo} {label}: real steps of the rollout / update slots {share(r[label])}")
    write_result(out, "benchmarks/padding.json")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
