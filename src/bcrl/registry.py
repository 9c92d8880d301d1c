"""The algorithms, declared once: each name's class, what it learns and what covers it.
JAX-free (config, the CLI's help and the docs read it without importing an algorithm);
`bcrl.algos.algorithm_class` imports the class a name points at."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class AlgoInfo:
    name: str  # --algo NAME
    cls: str  # "module:Class" that implements it
    summary: str  # one line for the docs' table
    value_net: bool = False  # learns V(s) beside the policy
    critic: bool = False  # learns a value of some kind (V, or SAC's Q networks) with value_lr
    replay: bool = False  # learns from a replay memory of whole episodes
    value_based: bool = False  # its network gives action values; acting is greedy
    epsilon: bool = False  # explores epsilon-greedily, with target networks (the DQNs)
    returns: bool = False  # trains on Monte Carlo returns (REINFORCE's options apply)
    fused: bool = False  # the fused kernel computes its per-step updates
    control: str | None = None  # the order-free algorithm its order is compared with


ALGORITHMS: dict[str, AlgoInfo] = {
    a.name: a
    for a in (
        AlgoInfo("reinforce", "bcrl.algos.reinforce:Reinforce",
                 "REINFORCE (the paper's Algorithms 1-2)", returns=True, fused=True),
        AlgoInfo("reinforce-baseline", "bcrl.algos.reinforce:Reinforce",
                 "REINFORCE with a learned baseline (Algorithms 3-4)", value_net=True,
                 critic=True, returns=True, fused=True),
        AlgoInfo("a2c", "bcrl.algos.a2c:A2C", "advantage actor-critic, n-step targets",
                 value_net=True, critic=True, fused=True),
        AlgoInfo("ppo", "bcrl.algos.ppo:PPO", "PPO's clipped surrogate, GAE, epochs",
                 value_net=True, critic=True),
        AlgoInfo("dqn", "bcrl.algos.dqn:DQN", "DQN with uniform replay", replay=True,
                 value_based=True, epsilon=True),
        AlgoInfo("dqn-ebu", "bcrl.algos.dqn:DQN",
                 "DQN with the episodic backward update (Lee et al. 2019)", replay=True,
                 value_based=True, epsilon=True, control="dqn"),
        AlgoInfo("sac", "bcrl.algos.sac:SAC",
                 "soft actor-critic (continuous actions); order random: uniform replay",
                 critic=True, replay=True),
    )
}  # fmt: skip


def names(**having: bool) -> tuple[str, ...]:
    """The algorithm names, in declaration order, with the given flags (names(fused=True))."""
    return tuple(
        a.name for a in ALGORITHMS.values() if all(getattr(a, k) == v for k, v in having.items())
    )


def syntax() -> str:
    """'reinforce | reinforce-baseline | ...': what --algo takes."""
    return " | ".join(ALGORITHMS)


def docs_table() -> list[str]:
    """The algorithms table of docs/guide/algorithms.md (a test keeps the two equal)."""
    flags = (("value_net", "value network"), ("replay", "replay"), ("fused", "fused kernel"))
    rows = ["| --algo | what it is | " + " | ".join(f for _, f in flags) + " |",
            "|---|---|" + "---|" * len(flags)]  # fmt: skip
    for a in ALGORITHMS.values():
        cells = " | ".join("yes" if getattr(a, k) else "" for k, _ in flags)
        rows.append(f"| `{a.name}` | {a.summary} | {cells} |")
    return rows
