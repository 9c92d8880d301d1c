"""Record a saved agent playing: the env's `rgb_array` frames written as a GIF or MP4 (imageio).

Headless: Gymnasium renders `rgb_array` off-screen (pygame without a display). One frame per step
taken, showing the state in which the agent chose its action, with the episode, step and return
so far written in its corner. (The caption also keeps every frame distinct: GIF writers merge
identical consecutive frames.)
"""

from __future__ import annotations

import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bcrl import envs
from bcrl.envs.rollout import play
from bcrl.errors import ConfigError
from bcrl.io.agent import Policy
from bcrl.tools.evaluate import check_compatible, playing_spec

FORMATS = (".gif", ".mp4")


@dataclass
class Recording:
    path: Path
    returns: list[float]
    steps: list[int]  # steps per episode; the file holds sum(steps) frames


def render(
    policy: Policy,
    env_id: str,
    out: str | Path,
    episodes: int = 1,
    deterministic: bool = False,
    seed: int = 0,
    fps: int = 30,
) -> Recording:
    out = Path(out)
    if out.suffix.lower() not in FORMATS:
        raise ConfigError(f"`out` {out}: unknown video format; allowed: agent.gif, agent.mp4")
    if episodes < 1:
        raise ConfigError(f"`episodes` must be a positive integer, got {episodes}")
    spec = playing_spec(env_id)
    check_compatible(spec, policy, env_id)
    if spec.backend == "gymnax":
        where = "navix" if env_id.startswith("navix:") else "gymnax"
        raise ConfigError(
            f"env {env_id!r} exists only in {where}, which draws no frames here; "
            "`bcrl evaluate` plays it"
        )
    import imageio.v2 as imageio

    # pygame off-screen: no sound card, no display (and none of their warnings)
    os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
    os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
    env = envs.make_gymnasium(spec, render_mode="rgb_array")
    frames: list[np.ndarray] = []

    def frame(ep, n, total):
        frames.append(_caption(env.render(), f"episode {ep}  step {n}  return {total:.0f}"))

    try:
        returns, steps = play(policy, env, episodes, deterministic, seed, frame)
    finally:
        env.close()
    out.parent.mkdir(parents=True, exist_ok=True)
    if out.suffix.lower() == ".gif":
        imageio.mimsave(out, frames, duration=1000 / fps, loop=0)  # type: ignore[arg-type]
    else:
        with warnings.catch_warnings():  # ffmpeg runs as a subprocess; JAX warns on fork
            warnings.simplefilter("ignore", RuntimeWarning)
            imageio.mimsave(out, frames, fps=fps, macro_block_size=1)  # type: ignore[arg-type]
    return Recording(out, returns, steps)


def _caption(frame: np.ndarray, text: str) -> np.ndarray:
    from PIL import Image, ImageDraw

    img = Image.fromarray(frame)
    ImageDraw.Draw(img).text((6, 4), text, fill=(0, 0, 0) if frame.mean() > 127 else (255,) * 3)
    return np.asarray(img)
