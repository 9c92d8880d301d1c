"""A saved agent's README.md: the Hugging Face Hub's YAML metadata, then what the agent is
(env, algorithm, order, rates, seeds, what each seed reached) and how to use it. Documentation
only: nothing reads it back."""

from __future__ import annotations

import json

from bcrl._version import __version__


def hub_metadata(cfg, spec, seeds, metrics=None, evaluations=None) -> list[str]:
    """The Hugging Face Hub's model-card header (YAML between --- lines, as SB3's and CleanRL's
    shared agents carry): library, tags (env, algorithm, order, granularity) and the mean
    reward with its std, "mean +/- std" as huggingface_sb3 writes it, from the last
    deterministic evaluation (pooled over the seeds' episodes) or, without one, the seeds'
    last 100 training episodes. Strings are written as JSON, which is YAML."""
    q = json.dumps
    name, value = None, None
    if evaluations is not None and len(evaluations):
        e = evaluations[(evaluations["mode"] == "deterministic") & evaluations.seed.isin(seeds)]
        last = e[e.episode == e.groupby("seed").episode.transform("max")]
        if len(last):  # pooled over equal episode counts: within- plus between-seed spread
            mean = float(last["mean"].mean())
            var = float((last["std"] ** 2 + (last["mean"] - mean) ** 2).mean())
            name, value = "mean_reward (deterministic evaluation)", (mean, var**0.5)
    if value is None and metrics is not None and len(metrics):
        m = metrics[metrics.seed.isin(seeds)].sort_values("episode")
        last100 = m.groupby("seed").tail(100)["return"]
        if len(last100):
            name = "mean_reward (last 100 training episodes)"
            value = (float(last100.mean()), float(last100.std(ddof=0)))
    tags = ["reinforcement-learning", "bcrl", spec.id, cfg.algo, f"order-{cfg.order}",
            f"granularity-{cfg.granularity}"]  # fmt: skip
    out = ["---", "library_name: bcrl", "tags:", *(f"- {q(t)}" for t in tags)]
    if value is not None:
        out += [
            "model-index:",
            f"- name: {q(f'{cfg.algo}-{spec.id}')}",
            "  results:",
            "  - task:",
            "      type: reinforcement-learning",
            "      name: reinforcement-learning",
            "    dataset:",
            f"      name: {q(spec.id)}",
            f"      type: {q(spec.id)}",
            "    metrics:",
            "    - type: mean_reward",
            f"      value: {q(f'{value[0]:.2f} +/- {value[1]:.2f}')}",
            f"      name: {q(name)}",
            "      verified: false",
        ]
    return [*out, "---", ""]


def model_card(folder, cfg, spec, seeds, metrics=None, evaluations=None, episodes=None) -> str:
    """What a saved agent is and how to use it, in Markdown: env, algorithm, order, rates,
    seeds, what each seed reached in training (mean return over its last 100 episodes, and the
    last evaluation during training where there was one), and how to load, evaluate, render
    and export it. Documentation only: nothing reads it back."""

    episodes = cfg.episodes if episodes is None else episodes
    rates = f"lr {cfg.lr:g}" + (f", value lr {cfg.value_lr:g}" if cfg.value_lr else "")
    lines = [
        *hub_metadata(cfg, spec, seeds, metrics, evaluations),
        f"# bcrl agent: {cfg.algo} on {spec.id}",
        "",
        f"Trained with bcrl {__version__}: `{cfg.algo}`, order `{cfg.order}`, granularity "
        f"`{cfg.granularity}`, {rates}, gamma {cfg.gamma:g}, hidden {list(cfg.hidden)} "
        f"({cfg.activation}), optimizer {cfg.optimizer}, {episodes} episodes per seed. The "
        "full config is `agent.json`'s (sealed: an edited copy is refused on load).",
        "",
        f"Env: `{spec.id}`, {spec.obs_dim} observations, "
        + (
            f"{spec.n_actions} discrete actions"
            if spec.n_actions
            else f"{spec.action_dim} continuous action dimension(s)"
        )
        + (
            f", solved at a 100-episode average of {spec.solve_threshold:g}"
            if spec.solve_threshold is not None
            else ""
        )
        + ".",
        "",
    ]
    if metrics is not None and len(metrics):
        has_eval = evaluations is not None and len(evaluations)
        head = "| seed | episodes | mean return, last 100 training episodes (all, if fewer) |"
        lines += [head + (" last evaluation |" if has_eval else ""), "|---|---|---|"]
        lines[-1] += "---|" if has_eval else ""
        for seed in seeds:
            m = metrics[metrics.seed == seed].sort_values("episode")
            if not len(m):
                continue
            row = f"| {seed} | {len(m)} | {m['return'].tail(100).mean():.1f} |"
            if has_eval:
                e = evaluations[evaluations.seed == seed]
                if len(e):
                    last = e[e.episode == e.episode.max()]
                    row += (
                        " "
                        + ", ".join(
                            f"{r['mode']} {r['mean']:.1f} at episode {r['episode']}"
                            for _, r in last.iterrows()
                        )
                        + " |"
                    )
                else:
                    row += " - |"
            lines.append(row)
        lines.append("")
    seed0 = seeds[0]
    lines += [
        "## Use it",
        "",
        "```python",
        "import bcrl",
        "",
        f'policy = bcrl.load("{folder}", seed={seed0})  # verified: hashes, shapes, env id',
        "action = policy.act(obs, deterministic=True)",
        "```",
        "",
        "```bash",
        f"bcrl evaluate {folder} --agent-seed {seed0} --episodes 100",
        f"bcrl render {folder} --agent-seed {seed0} --out agent.gif",
        f"bcrl export-agent {folder} --agent-seed {seed0} --format onnx --out policy.onnx",
        "```",
        "",
        f"Seeds saved: {', '.join(map(str, seeds))}; each in `seed_<k>/policy.msgpack` (Flax "
        "msgpack, no pickle). The ONNX file takes `obs` (batch x "
        f"{spec.obs_dim}, float32) and gives `output` (the network's output) and `action` "
        "(the greedy action the env takes).",
        "",
    ]
    return "\n".join(lines)
