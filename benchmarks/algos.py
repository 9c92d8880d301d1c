"""bcrl's PPO, A2C, DQN and SAC beside rejax and Stable-Baselines3 at matched settings (#46):
speed (the training loop, the whole process, one seed and ten) and the return reached at
equal env steps (ten seeds, each final policy evaluated, IQM with its 95% interval).

Each framework trains in a process of its own; rejax and SB3 in venvs of their own under
--peers (made on first use from PEERS, pinned: rejax's step API needs gymnax 0.0.9, bcrl's
1.0.1). The peers' side is `benchmarks/algos_peers.py`.

- speed (`--part speed`; run it on idle cores): per repeat, every arm in turn, each a fresh
  process: import, train seed 100 (compiles; the whole process is timed to its end), seed 101
  (the training loop alone), then ten seeds 10-19 (the loop of ten; bcrl in its default
  batches of 2 seeds on a CPU, which seed 100 compiled, and again in one batch of ten, as
  rejax vmaps them, after a one-step run that compiles it; rejax after a run of seeds 0-9
  that compiles). SB3 has no batched seeds: its ten-seed rate is its one-seed rate, not
  measured again. SAC's speed runs are shorter than its returns runs (`speed_steps`). bcrl starts
  with no compiled programs (its fused kernel's library is built once, outside the clock).
- returns (`--part returns`; timings not used, so `--jobs 2` may run two at once): seeds 0-9
  of every arm at the budget; each final policy plays `EVAL_EPISODES` episodes, sampled from
  the policy (DQN: greedy; rejax's own evaluator: 128 episodes, DQN at epsilon 0.005).

    python -m benchmarks.algos [--algos ppo,a2c,dqn,sac] [--part speed|returns|both]
        [--repeats 2] [--jobs 1] [--peers DIR] [--out benchmarks/algos.json]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

from benchmarks import write_result

PEERS = {
    "rejax": ["rejax==0.1.3", "gymnax==0.0.9", "jax==0.10.2", "jaxlib==0.10.2"],
    "sb3": ["stable-baselines3==2.9.2", "torch==2.13.0", "gymnasium==1.4.0"],
}
EVAL_EPISODES = 20
SEEDS = list(range(10))

# Per algorithm: the settings all arms share (in words), bcrl's TrainConfig fields and its arms
# (label -> the fields that differ), each peer's own arguments, and every difference left.
ALGOS: dict[str, dict] = {
    "ppo": {
        "env": "CartPole-v1",
        "steps": 100_000,
        "shared": "2x64 tanh networks, Adam 2.5e-4, 4 envs, 4 epochs, minibatches of 128 steps "
        "(1 optimizer step per 32 env steps), gamma 0.99, GAE lambda 0.95, clip 0.2, entropy "
        "0.01, no gradient clipping",
        "bcrl": {
            "env": "gymnax:CartPole-v1",
            "algo": "ppo",
            "num_envs": 4,
            "granularity": "chunk:32",
            "epochs": 4,
            "lr": 2.5e-4,
            "hidden": (64, 64),
            "activation": "tanh",
            "entropy_coef": 0.01,
            "gae_lambda": 0.95,
            "clip_eps": 0.2,
        },
        "arms": {
            "forward": {"order": "forward"},
            "backward": {"order": "backward"},
            "random": {"order": "random"},
        },  # fmt: skip
        "rejax": {
            "num_envs": 4,
            "num_steps": 128,
            "num_epochs": 4,
            "num_minibatches": 4,
            "learning_rate": 2.5e-4,
            "ent_coef": 0.01,
            "agent_kwargs": {"activation": "tanh"},
        },
        "sb3": {
            "n_envs": 4,
            "n_steps": 128,
            "n_epochs": 4,
            "batch_size": 128,
            "learning_rate": 2.5e-4,
            "ent_coef": 0.01,
            "max_grad_norm": 1e9,
            "policy_kwargs": {"activation_fn": "tanh"},
        },
        "differences": [
            "bcrl updates after each round of 4 whole episodes (up to 2,000 steps; early on "
            "about 80), the peers after 128 steps of each env (512), cutting episodes",
            "bcrl's minibatch c holds positions 32c..32c+31 of each episode in its order "
            "(forward, backward, or shuffled per episode with random); the peers shuffle the "
            "512 steps",
            "bcrl normalizes advantages over the round, SB3 per minibatch; bcrl sums each "
            "minibatch's losses, the peers average them (Adam is nearly blind to the scale)",
            "the value loss: bcrl's and rejax's own Adam per network; SB3 one Adam over both "
            "with value coefficient 0.5",
        ],
    },
    "a2c": {
        "env": "CartPole-v1",
        "steps": 100_000,
        "shared": "2x64 tanh networks, Adam 7e-4, 4 envs, 5-step returns, one optimizer "
        "step per 20 env steps, gamma 0.99, entropy 0.01, no gradient clipping",
        "bcrl": {
            "env": "gymnax:CartPole-v1",
            "algo": "a2c",
            "num_envs": 4,
            "n_steps": 5,
            "granularity": "chunk:5",
            "lr": 7e-4,
            "hidden": (64, 64),
            "activation": "tanh",
            "entropy_coef": 0.01,
        },
        "arms": {"forward": {"order": "forward"}, "backward": {"order": "backward"}},
        "sb3": {
            "n_envs": 4,
            "n_steps": 5,
            "learning_rate": 7e-4,
            "ent_coef": 0.01,
            "gae_lambda": 1.0,
            "max_grad_norm": 1e9,
            "use_rms_prop": False,
            "normalize_advantage": False,
            "policy_kwargs": {"activation_fn": "tanh"},
        },
        "differences": [
            "rejax has no A2C: SB3 is the only peer",
            "bcrl takes each episode's 5-step windows in curriculum order after the round "
            "of 4 whole episodes, every target bootstrapped from V with the current "
            "parameters; SB3 steps its 4 envs 5 steps, then updates once",
            "SB3 one Adam over both networks with value coefficient 0.5; bcrl one each",
        ],
    },
    "dqn": {
        "env": "CartPole-v1",
        "steps": 50_000,
        "shared": "2x64 ReLU Q network, Adam 1e-3, minibatches of 64, one optimizer step per "
        "4 env steps, target copied every 1,000 env steps, memory 50,000 transitions, "
        "learning from 1,000 steps, epsilon 1 to 0.05, gamma 0.99, no gradient clipping",
        "bcrl": {
            "env": "gymnax:CartPole-v1",
            "hidden": (64, 64),
            "lr": 1e-3,
            "granularity": "chunk:64",
            "replay_ratio": 16,
            "target_every": 250,
            "buffer_episodes": 100,
            "warmup_episodes": 40,
            "epsilon_episodes": 150,
        },
        "arms": {
            "uniform": {"algo": "dqn", "order": "forward"},
            "ebu forward": {"algo": "dqn-ebu", "order": "forward"},
            "ebu backward": {"algo": "dqn-ebu", "order": "backward"},
        },
        "rejax": {
            "num_envs": 4,
            "buffer_size": 50_000,
            "fill_buffer": 1_000,
            "batch_size": 64,
            "target_update_freq": 1_000,
            "polyak": 0.0,
            "learning_rate": 1e-3,
            "eps_start": 1.0,
            "eps_end": 0.05,
            "exploration_fraction": 0.2,
            "ddqn": False,
            "agent_kwargs": {"activation": "relu"},
        },
        "sb3": {
            "buffer_size": 50_000,
            "learning_starts": 1_000,
            "batch_size": 64,
            "train_freq": 4,
            "gradient_steps": 1,
            "target_update_interval": 1_000,
            "exploration_fraction": 0.2,
            "exploration_final_eps": 0.05,
            "learning_rate": 1e-3,
            "max_grad_norm": 1e9,
        },
        "differences": [
            "bcrl stores whole episodes (100 of them, at most 50,000 steps), learns after 40 "
            "episodes and decays epsilon over 150 episodes (its schedules count episodes); "
            "the peers count steps (10,000 of decay)",
            "bcrl's optimizer steps come after each episode (T/4 of them); the peers' every "
            "4 steps. rejax steps 4 envs per update (it has no train frequency)",
            "loss: bcrl and SB3 Huber, rejax squared error; a time limit: bcrl bootstraps, "
            "rejax treats it as terminal",
            "dqn-ebu (Lee et al. 2019) replays whole episodes with its backward targets: no "
            "peer has it; shown beside uniform replay at the same transitions per step",
        ],
    },
    "sac": {
        "env": "Pendulum-v1",
        "steps": 10_000,
        "speed_steps": 3_000,  # 2,000 optimizer steps: ten bcrl seeds at 10,000 take minutes
        "shared": "2x256 ReLU networks, Adam 3e-4, minibatches of 256, one optimizer step "
        "per env step, memory 10,000 transitions, learning from 1,000 steps, tau 0.005, "
        "gamma 0.99, learned temperature (target entropy -1)",
        "bcrl": {
            "env": "gymnax:Pendulum-v1",
            "algo": "sac",
            "hidden": (256, 256),
            "lr": 3e-4,
            "tau": 0.005,
            "buffer_episodes": 50,
            "warmup_episodes": 5,
        },
        "arms": {
            "uniform": {"order": "random", "granularity": "chunk:256", "replay_ratio": 256},
            "forward": {"order": "forward", "granularity": "chunk:50", "replay_ratio": 50},
            "backward": {"order": "backward", "granularity": "chunk:50", "replay_ratio": 50},
        },
        "rejax": {
            "num_envs": 1,
            "buffer_size": 10_000,
            "fill_buffer": 1_000,
            "batch_size": 256,
            "learning_rate": 3e-4,
            "polyak": 0.995,
            "target_update_freq": 1,
            "hidden_layer_sizes": (256, 256),
        },
        "sb3": {
            "buffer_size": 10_000,
            "learning_starts": 1_000,
            "batch_size": 256,
            "tau": 0.005,
            "learning_rate": 3e-4,
            "train_freq": 1,
            "gradient_steps": 1,
        },
        "differences": [
            "bcrl's 200 optimizer steps of an episode come after it ends; the peers' one per "
            "env step",
            "bcrl forward and backward sweep 50 stored episodes in minibatches of 50 (200 "
            "steps an episode: 4 per sweep); uniform draws minibatches of 256 as the peers",
        ],
    },
}


def bcrl_job(job: dict) -> dict:
    """The bcrl side: what `algos_peers` does for the peers, through `bcrl.train`."""
    import jax
    import numpy as np

    from bcrl import TrainConfig, api
    from bcrl.io.agent import Policy
    from bcrl.tools.evaluate import evaluate

    out: dict = {"import_s": time.time() - job["t0"]}
    fields = {k: tuple(v) if isinstance(v, list) else v for k, v in job["kwargs"].items()}

    def run(seeds, budget=job["steps"], **more):
        cfg = TrainConfig(
            **fields, **more, seeds=tuple(seeds), total_steps=budget, episodes=job["steps"]
        )
        t = time.perf_counter()
        res = api.train(cfg, progress=False)
        jax.block_until_ready(res.state)
        return time.perf_counter() - t, res

    def steps(res):
        return int(res.metrics["length"].sum())

    if job["mode"] in ("speed", "whole"):
        out["first_s"], res = run([100])
        out["whole_s"] = time.time() - job["t0"]
        out["steps"] = steps(res)
        if job["mode"] == "whole":
            return out
        out["loop_s"], res = run([101])
        out["steps"] = steps(res)
        # ten seeds in batches of 2: the programs seed 100 compiled (a lone seed trains
        # beside its twin), so no warm-up
        out["loop10_s"], res = run(range(10, 20))
        out["steps10"] = steps(res)
        run(range(10), budget=1, seed_batch=10)  # compiles one batch of ten: one episode
        out["loop10_one_batch_s"], res = run(range(10, 20), seed_batch=10)
        out["steps10_one_batch"] = steps(res)
        out["kernel"] = res.kernel
        return out
    out["loop_s"], res = run(job["seeds"])
    out["returns"], out["steps"] = [], []
    for i, seed in enumerate(job["seeds"]):
        params = jax.tree.map(lambda x, i=i: np.asarray(x[i]), res.acting_params)
        policy = Policy(res.config, res.spec, seed, params)
        ev = evaluate(policy, res.spec.id, job["eval_episodes"], False, 10_000 + seed)
        out["returns"].append(float(np.mean(ev.returns)))
        out["steps"].append(int(res.metrics.loc[res.metrics["seed"] == seed, "length"].sum()))
    out["kernel"] = res.kernel
    return out


def jobs(algo: str, mode: str) -> list[dict]:
    """Every arm of `algo`: bcrl's orders, then rejax and SB3 where they have it."""
    a = ALGOS[algo]
    out = [
        {"framework": "bcrl", "arm": f"bcrl {label}", "env": a["bcrl"]["env"],
         "kwargs": {**a["bcrl"], **fields}}
        for label, fields in a["arms"].items()
    ]  # fmt: skip
    for peer in ("rejax", "sb3"):
        if peer in a:
            out.append({"framework": peer, "arm": peer, "env": a["env"], "kwargs": a[peer]})
    for j in out:
        steps = a.get("speed_steps", a["steps"]) if mode != "returns" else a["steps"]
        j.update(algo=algo, mode=mode, steps=steps, seeds=SEEDS, threads=1,
                 eval_episodes=EVAL_EPISODES, deterministic=algo == "dqn")  # fmt: skip
    return out


def peer_python(peers: Path, name: str) -> str:
    """The peer's venv under `peers`, made with its pinned packages on first use."""
    venv = peers / name
    python = venv / "bin" / "python"
    if not python.exists():
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        subprocess.run([str(python), "-m", "pip", "install", "-q", *PEERS[name]], check=True)
    return str(python)


def run_job(job: dict, peers: Path, fused_lib: Path | None) -> dict:
    """One arm in a fresh process; bcrl with an empty cache of compiled programs."""
    job = {**job, "t0": time.time()}
    env = dict(os.environ)
    with tempfile.TemporaryDirectory() as cache:
        if job["framework"] == "bcrl":
            if fused_lib is not None:
                shutil.copytree(fused_lib, Path(cache) / "fused")
            env["BCRL_CACHE_DIR"] = cache
            cmd = [sys.executable, "-m", "benchmarks.algos", "--worker", json.dumps(job)]
        else:
            script = str(Path(__file__).with_name("algos_peers.py"))
            cmd = [peer_python(peers, job["framework"]), script, json.dumps(job)]
        done = subprocess.run(cmd, capture_output=True, text=True, env=env)
    if done.returncode != 0:
        raise RuntimeError(f"{job['arm']} ({job['algo']}) failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


def summary(values: list[float]) -> dict:
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


LONG = {"ppo": 1_000_000}  # the whole process also at this budget: bcrl forward and rejax


def long_jobs(algo: str) -> list[dict]:
    out = [j for j in jobs(algo, "whole") if j["arm"] in ("bcrl forward", "rejax")]
    for j in out:
        j["steps"] = LONG[algo]
    return out


def speed(algos: list[str], repeats: int, peers: Path, fused_lib: Path | None) -> dict:
    """Every arm's timings, repeats alternating over the arms; medians with min and max."""
    raw: dict = {}
    for _ in range(repeats):
        for algo in algos:
            todo = [(algo, j) for j in jobs(algo, "speed")]
            if algo in LONG:
                todo += [(f"{algo} {LONG[algo]:,} steps", j) for j in long_jobs(algo)]
            for key, job in todo:
                r = run_job(job, peers, fused_lib)
                raw.setdefault(key, {}).setdefault(job["arm"], []).append(r)
    out: dict = {}
    for key, arms in raw.items():
        out[key] = {}
        for arm, runs in arms.items():
            row = {"whole_s": summary([r["whole_s"] for r in runs]), "steps": runs[0]["steps"]}
            if "loop_s" in runs[0]:
                row["loop"] = summary([r["steps"] / r["loop_s"] for r in runs])
                row["compile_s"] = summary(
                    [r.get("first_s", r["loop_s"]) - r["loop_s"] for r in runs]
                )
            if "loop10_s" in runs[0]:
                row["loop10"] = summary([r["steps10"] / r["loop10_s"] for r in runs])
            if "loop10_one_batch_s" in runs[0]:
                rates = [r["steps10_one_batch"] / r["loop10_one_batch_s"] for r in runs]
                row["loop10_one_batch"] = summary(rates)
            if "kernel" in runs[0]:
                row["kernel"] = runs[0]["kernel"]
            out[key][arm] = row
    return out


def returns(algos: list[str], peers: Path, fused_lib: Path | None, n_jobs: int) -> dict:
    import numpy as np

    from bcrl.stats import iqm_ci

    todo = [job for algo in algos for job in jobs(algo, "returns")]
    with ThreadPoolExecutor(n_jobs) as pool:
        done = list(pool.map(lambda j: run_job(j, peers, fused_lib), todo))
    out: dict = {}
    for job, r in zip(todo, done, strict=True):
        mid, lo, hi = iqm_ci(np.asarray(r["returns"]))
        out.setdefault(job["algo"], {})[job["arm"]] = {
            "returns": r["returns"],
            "steps": r["steps"],
            "iqm": mid,
            "ci": [lo, hi],
        }
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--algos", default="ppo,a2c,dqn,sac")
    p.add_argument("--part", choices=("speed", "returns", "both"), default="both")
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--jobs", type=int, default=1)
    p.add_argument("--peers", default=str(Path(tempfile.gettempdir()) / "bcrl-peers"))
    p.add_argument("--out", default="benchmarks/algos.json")
    args = p.parse_args(argv)
    if args.worker:
        print(json.dumps(bcrl_job(json.loads(args.worker))))
        return 0
    algos = args.algos.split(",")
    unknown = sorted(set(algos) - set(ALGOS))
    if unknown:
        p.error(f"unknown --algos {','.join(unknown)}; allowed: {','.join(ALGOS)}")
    peers = Path(args.peers)
    out = json.loads(Path(args.out).read_text()) if Path(args.out).exists() else {}
    fused_lib = _built_kernel()
    out["settings"] = {a: {k: v for k, v in ALGOS[a].items()} for a in ALGOS}
    out["cpu"] = _cpu()
    if args.part in ("speed", "both"):
        load = os.getloadavg()[0]
        out.setdefault("speed", {}).update(speed(algos, args.repeats, peers, fused_lib))
        out["speed_load"] = [load, os.getloadavg()[0]]
        out["repeats"] = args.repeats
    if args.part in ("returns", "both"):
        out.setdefault("returns", {}).update(returns(algos, peers, fused_lib, args.jobs))
    write_result(out, args.out)
    return 0


MATCHED = {"ppo": "bcrl forward", "a2c": "bcrl forward", "dqn": "bcrl uniform",
           "sac": "bcrl uniform"}  # fmt: skip  # bcrl's arm the speed gates read


def _cell(x: dict | None, fmt: str = ",.0f") -> str:
    if x is None:
        return "-"
    return f"{x['median']:{fmt}} ({x['min']:{fmt}}-{x['max']:{fmt}})"


def markdown_table(out: dict) -> list[str]:
    """The results as docs/benchmarks.md shows them (a test compares the two)."""
    rows: list[str] = []
    speed, rets = out.get("speed", {}), out.get("returns", {})
    for algo, a in ALGOS.items():
        if algo not in speed and algo not in rets:
            continue
        rows += [
            f"**{algo.upper()}**, {a['env']}, {a['steps']:,} env steps"
            + (f" (speed: {a['speed_steps']:,})" if "speed_steps" in a else "")
            + f": {a['shared']}.",
            "",
            "| arm | loop, env steps/s, 1 seed | loop, 10 seeds | 10 seeds in one batch | "
            "whole process, s | compiling, s | return at the budget, IQM [95% CI] |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        arms = dict.fromkeys([*speed.get(algo, {}), *rets.get(algo, {})])
        for arm in arms:
            sp, rt = speed.get(algo, {}).get(arm, {}), rets.get(algo, {}).get(arm)
            ten = sp.get("loop10") or (sp.get("loop") if arm == "sb3" else None)
            ret = "-" if rt is None else f"{rt['iqm']:.1f} [{rt['ci'][0]:.1f}, {rt['ci'][1]:.1f}]"
            rows.append(
                f"| {arm} | {_cell(sp.get('loop'))} | {_cell(ten)}"
                f"{' (one after another)' if arm == 'sb3' and ten else ''} | "
                f"{_cell(sp.get('loop10_one_batch'))} | "
                f"{_cell(sp.get('whole_s'), '.1f')} | {_cell(sp.get('compile_s'), '.1f')} | {ret} |"
            )
        rows.append("")
        rows += [f"- {d}" for d in a["differences"]]
        rows.append("")
    return rows[:-1]


def _met(ok: bool) -> str:
    return "met" if ok else "**not met**"


def gates(out: dict) -> list[str]:
    """Every gate of #46 with its numbers, met or not."""
    speed, rets, lines = out.get("speed", {}), out.get("returns", {}), []
    for algo in ALGOS:
        sp = speed.get(algo)
        if not sp:
            continue
        b = sp[MATCHED[algo]]
        name = f"{algo.upper()} ({MATCHED[algo]})"
        if "rejax" in sp:
            r = sp["rejax"]
            x = b["loop"]["median"] / r["loop"]["median"]
            lines.append(f"{name}: training loop {x:.2f}x rejax's (gate 0.5x): {_met(x >= 0.5)}")
            x = b["loop10"]["median"] / r["loop10"]["median"]
            one = b.get("loop10_one_batch")
            also = f", in one batch {one['median'] / r['loop10']['median']:.2f}x" if one else ""
            lines.append(f"{name}: 10 seeds {x:.2f}x rejax's vmapped rate{also} (gate 0.5x): "
                         f"{_met(x >= 0.5)}")  # fmt: skip
            bw, rw = b["whole_s"]["median"], r["whole_s"]["median"]
            lines.append(f"{name}: whole process {bw:.1f} s, rejax {rw:.1f} s "
                         f"(gate: at most rejax's): {_met(bw <= rw)}")  # fmt: skip
        long = speed.get(f"{algo} {LONG.get(algo, 0):,} steps")
        if long:
            bw, rw = long["bcrl forward"]["whole_s"]["median"], long["rejax"]["whole_s"]["median"]
            lines.append(f"{name}: whole process at {LONG[algo]:,} steps {bw:.1f} s, rejax "
                         f"{rw:.1f} s (gate: at most rejax's): {_met(bw <= rw)}")  # fmt: skip
        if "sb3" in sp:
            x = b["loop"]["median"] / sp["sb3"]["loop"]["median"]
            lines.append(f"{name}: training loop {x:.1f}x SB3's (gate 10x): {_met(x >= 10)}")
        if "bcrl forward" in sp and "bcrl backward" in sp:
            x = sp["bcrl forward"]["loop"]["median"] / sp["bcrl backward"]["loop"]["median"]
            lines.append(f"{algo.upper()}: backward costs {x:.2f}x forward (gate 1.2x): "
                         f"{_met(x <= 1.2)}")  # fmt: skip
    for algo in ALGOS:
        rt = rets.get(algo, {})
        for arm, mine in rt.items():
            for peer in ("rejax", "sb3"):
                if not arm.startswith("bcrl") or peer not in rt:
                    continue
                (lo, hi), (plo, phi) = mine["ci"], rt[peer]["ci"]
                say = "ahead" if lo > phi else "behind" if hi < plo else "within noise"
                lines.append(
                    f"{algo.upper()} {arm} vs {peer}: return {mine['iqm']:.1f} [{lo:.1f}, "
                    f"{hi:.1f}] against {rt[peer]['iqm']:.1f} [{plo:.1f}, {phi:.1f}], {say}: "
                    f"{_met(say != 'behind')}"
                )
    return lines


PEER_NAMES = {"rejax": "rejax 0.1.3", "sb3": "Stable-Baselines3 2.9.2"}


def guide_section(out: dict) -> list[str]:
    """docs/guide/algorithms.md's per-algorithm account: the peers, the settings, every
    difference, and the returns at the budget (a test compares the two)."""
    rows: list[str] = []
    for algo, a in ALGOS.items():
        rt = out.get("returns", {}).get(algo)
        if not rt:
            continue
        peers = " and ".join(PEER_NAMES[p] for p in PEER_NAMES if p in a)
        scores = "; ".join(
            f"{arm} {r['iqm']:.1f} [{r['ci'][0]:.1f}, {r['ci'][1]:.1f}]" for arm, r in rt.items()
        )
        rows += [
            f"- **`{algo}`**, checked against {peers} on {a['env']} at {a['steps']:,} env "
            f"steps: {a['shared']}. Return at the budget (IQM of 10 seeds [95% CI]): "
            f"{scores}. How bcrl's version differs:",
            *(f"  - {d}" for d in a["differences"]),
        ]
    return rows


def _built_kernel() -> Path | None:
    """The fused kernel's library folder, built once here so no timed process builds it."""
    from bcrl import cache
    from bcrl.algos import fused

    try:
        fused.ensure_built()
    except Exception:  # no compiler: bcrl's arms run on the JAX path and say so
        return None
    return cache.root() / "fused"


def _cpu() -> str | None:
    from bcrl.io.provenance import machine

    return machine()["cpu"]


if __name__ == "__main__":
    raise SystemExit(main())
