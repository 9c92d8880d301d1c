"""Callbacks of `bcrl.train(cfg, callbacks=[...])`, as Stable-Baselines3 users know them: a
method that returns False stops training.

Seeds train in vmapped batches (`seed_batch`), and a batch trains a block of episodes between
two Python calls, so a callback hears each episode of each seed after the block that holds it,
and a stop ends the batch's training at that block's end: the metrics keep every episode
trained. A later batch of seeds starts afresh and stops on its own. A callback that raises
stops training too: the batch's checkpoint (where `checkpoint=` is given) is written first,
and `CallbackError` names the callback, the episode and the error."""

from __future__ import annotations

import numpy as np

from bcrl.io.loggers import episode_points


class CallbackError(RuntimeError):
    """A callback raised; training stopped (`__cause__` holds the callback's own error)."""


class Callback:
    """Override what you need. `on_episode` hears every episode of every seed: its metrics
    (return, length, losses, grad norms: the columns of `TrainResult.metrics`) and the seed's
    env steps at its end (None where not known); `on_eval` hears each evaluation row (mode,
    mean, std, min, max, length) of runs with `eval_every`. Return False to stop."""

    def on_episode(self, seed: int, episode: int, env_steps: int | None, metrics: dict) -> bool:
        return True

    def on_eval(self, seed: int, episode: int, env_steps: int | None, row: dict) -> bool:
        return True


class StopAtReward(Callback):
    """Stop once every seed of the batch reached `threshold`: the mean return of its last
    `window` training episodes (SB3's `StopTrainingOnRewardThreshold` reads an evaluation
    instead: `on="eval"` does, the mean of `mode` evaluations at or above the threshold)."""

    def __init__(
        self, threshold: float, window: int = 100, on: str = "train", mode: str = "deterministic"
    ):
        if on not in ("train", "eval"):
            raise ValueError(f"on must be 'train' or 'eval', got {on!r}")
        if not isinstance(window, int) or window < 1:
            raise ValueError(f"window must be a positive integer, got {window!r}")
        self.threshold, self.window, self.on, self.mode = float(threshold), window, on, mode
        self.returns: dict[int, list[float]] = {}
        self.reached: dict[int, bool] = {}

    def on_episode(self, seed, episode, env_steps, metrics):
        if self.on == "train":
            r = self.returns.setdefault(seed, [])
            r.append(metrics["return"])
            del r[: -self.window]
            self.reached[seed] = len(r) == self.window and bool(np.mean(r) >= self.threshold)
        return self._go_on()

    def on_eval(self, seed, episode, env_steps, row):
        if self.on == "eval" and row["mode"] == self.mode:
            self.reached[seed] = bool(row["mean"] >= self.threshold)
        return self._go_on()

    def start_batch(self, seeds) -> None:
        """A new batch of seeds: only its own seeds decide its stop."""
        self.reached = {s: False for s in seeds}

    def _go_on(self) -> bool:
        return not (self.reached and all(self.reached.values()))


class Callbacks:
    """The callbacks of one batch of seeds, told each block: `episodes` and `evaluations`
    return True when one of them asked to stop."""

    def __init__(self, callbacks, seeds):
        self.callbacks, self.diverged = list(callbacks), set()
        for cb in self.callbacks:
            if not isinstance(cb, Callback):
                raise TypeError(f"callbacks take bcrl.callbacks.Callback objects, got {cb!r}")
            if hasattr(cb, "start_batch"):
                cb.start_batch(tuple(seeds))

    def episodes(self, seeds, first_episode: int, columns: dict) -> bool:
        stop = False
        for seed, points in episode_points(seeds, first_episode, columns, self.diverged):
            for episode, step, values in points:
                for cb in self.callbacks:
                    stop |= self._call(cb, "on_episode", seed, episode, step, values) is False
        return stop

    def evaluations(self, rows: list[dict]) -> bool:
        stop = False
        for r in rows:
            step = r.get("env_steps")
            for cb in self.callbacks:
                stop |= self._call(cb, "on_eval", r["seed"], r["episode"], step, r) is False
        return stop

    @staticmethod
    def _call(cb, method, seed, episode, step, values):
        try:
            return getattr(cb, method)(seed, episode, None if step is None else int(step), values)
        except Exception as e:
            raise CallbackError(
                f"{type(cb).__name__}.{method} raised {type(e).__name__}: {e} (seed {seed}, "
                f"episode {episode}); training stopped"
            ) from e
