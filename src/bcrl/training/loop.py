"""The one loop over a batch's episodes, for either backend, and what it does after each block
(`_Hooks`: checkpoints, metric sinks, snapshots, evaluation, callbacks, the step budget), then
the batch's blocks as a metrics table. The loop and its hooks share the batch's private state
(`BatchProgress`), which is why they sit together."""

from __future__ import annotations

import time

import jax
import numpy as np
import pandas as pd

from bcrl.callbacks import CallbackError
from bcrl.io.checkpoint import BatchProgress
from bcrl.metrics import Block


class _Hooks:
    """What a batch does besides training: checkpoints, metric logging, snapshots,
    evaluation."""

    def __init__(
        self, seeds, columns, checkpoint, log, snapshots, evaluator=None, acting="policy",
        total_steps: int | None = None, num_envs: int = 1, callbacks=None,
    ):  # fmt: skip
        self.seeds, self.checkpoint, self.log, self.snapshots = seeds, checkpoint, log, snapshots
        self.callbacks = callbacks  # bcrl.callbacks.Callbacks of this batch, or None
        self.acting = acting  # the network the evaluator plays
        self.columns = columns  # names of the metric arrays of `after`
        self.evaluator = evaluator
        self.intervals = [h.every for h in (checkpoint, snapshots, evaluator) if h]
        self.total_steps, self.num_envs = total_steps, num_envs  # the step budget, if any
        self._before: np.ndarray | None = None  # env steps of the blocks counted so far
        self._counted = 0

    def env_steps(self, out, blocks) -> tuple[np.ndarray, np.ndarray]:
        """Each seed's env steps at the end of each episode of `out` (the last of `blocks`),
        NaN past the round that spends its step budget (the rows the metrics drop), and its
        env steps trained after them."""
        n = len(self.seeds)
        if self._before is None:
            self._before, self._counted = np.zeros(n, np.int64), 0
        for block in blocks[self._counted : len(blocks) - 1]:  # each block counted once
            self._before = self._before + np.asarray(block["length"][:n], np.int64).sum(1)
        self._counted = len(blocks) - 1
        before = self._before
        lengths = np.asarray(out["length"][:n], np.int64)
        steps = before[:, None] + np.cumsum(lengths, 1)
        kept = np.ones(steps.shape, bool)
        if self.total_steps is not None:
            start = steps - lengths  # before each episode; a round starts with its first
            k = self.num_envs if lengths.shape[1] % self.num_envs == 0 else 1  # blocks: rounds
            rounds = start.reshape(n, -1, k)[:, :, :1]
            kept = np.broadcast_to(rounds < self.total_steps, rounds.shape[:2] + (k,))
            kept = kept.reshape(n, -1)
        trained = before + np.where(kept, lengths, 0).sum(1)
        return np.where(kept, steps, np.nan), trained

    def eval_rows(self):
        return self.evaluator.rows if self.evaluator else None

    def next_stop(self, done: int, limit: int) -> int:
        """Episodes to run before the next hook is due (at most `limit`)."""
        return min([limit] + [(done // k + 1) * k - done for k in self.intervals])

    def after(self, first, done, out, state, blocks, wall_s, extra=None) -> bool:
        """After episodes first .. done-1 (their metrics `out`, each (batch seeds, n)); True
        where a callback asked to stop."""
        n, stop, at = len(self.seeds), False, {}
        if self.log or self.callbacks:
            steps, trained = self.env_steps(out, blocks)
            block = {**{c: x[:n] for c, x in out.items()}, "env_steps": steps}
            at = dict(zip(self.seeds, trained.tolist(), strict=True))  # env steps trained
        if self.log:  # an evaluation is logged only where there is a log
            self.log(self.seeds, first, block)
        try:
            if self.callbacks:
                stop = self.callbacks.episodes(self.seeds, first, block)
            if self.evaluator and self.evaluator.due(done):  # before the checkpoint keeps it
                new = self.evaluator(self.seeds, done, state.params[self.acting])
                rows = [{**r, "env_steps": at[r["seed"]]} for r in new] if at else new
                if self.log and hasattr(self.log, "evaluation"):
                    self.log.evaluation(rows)
                if self.callbacks:
                    stop |= self.callbacks.evaluations(rows)
        except CallbackError:
            if self.checkpoint:  # what was trained is kept: --resume goes on from it
                self._save(done, state, blocks, wall_s, extra)
            raise
        if self.checkpoint and self.checkpoint.due(done):
            self._save(done, state, blocks, wall_s, extra)
        if self.snapshots and done % self.snapshots.every == 0:
            self.snapshots.fn(self.seeds, done, jax.tree.map(lambda x: x[:n], state))
        return stop

    def _save(self, done, state, blocks, wall_s, extra) -> None:
        extra = extra() if callable(extra) else extra
        self.checkpoint.save(
            self.seeds,
            BatchProgress(done, state, blocks, wall_s, extra, False, self.eval_rows()),
            self.columns,
        )


def _episode_loop(cfg, episodes, start, n_real, progress, t0, hooks):
    """The one loop over a batch's episodes, for either backend: `episodes.run` trains the
    next n episodes (a compiled block for gymnax; for Gymnasium one host-rolled episode, or a
    block of them in two lanes on the fused kernel) and returns their `metrics.Block`."""
    done, state, blocks = start.episodes_done, start.state, list(start.blocks)
    t0 -= start.wall_s
    returns_so_far = [b["return"] for b in blocks]
    steps = sum((b["length"][:n_real].sum(1) for b in blocks), np.zeros(n_real))
    try:
        while done < cfg.episodes and not (cfg.total_steps and np.all(steps >= cfg.total_steps)):
            n = hooks.next_stop(done, min(episodes.max_block, cfg.episodes - done))
            n = -(-n // cfg.num_envs) * cfg.num_envs  # whole rounds (hooks fall on rounds' ends)
            state, out = episodes.run(state, done, n, steps)
            n = len(out)  # fewer where the step budget ran out or every seed diverged
            wall = time.perf_counter() - t0
            out = out.at(done, wall)
            blocks.append(out)
            done += n
            stop = hooks.after(done - n, done, out, state, blocks, wall, episodes.extra)
            played = (out["length"][:n_real] > 0).any(0)  # a stopped block's rest: not played
            returns_so_far.append(out["return"][:, played])
            steps = steps + out["length"][:n_real].sum(1)
            if progress:  # episodes done, or under a step budget the slowest seed's steps
                ma = _mean_moving_average(np.concatenate(returns_so_far, 1))
                if cfg.total_steps:
                    progress(min(int(steps.min()), cfg.total_steps), cfg.total_steps, ma)
                else:
                    progress(done, cfg.episodes, ma)
            if stop or np.all(out["diverged"][:n_real, -1]):
                break  # a callback asked to stop, or every seed diverged
    finally:
        episodes.close()
    return state, blocks


def _mean_moving_average(returns: np.ndarray) -> float:
    """Mean over seeds of the trailing moving average (shorter window before 100 episodes)."""
    w = min(100, returns.shape[1])
    return float(returns[:, -w:].mean())


def _to_frame(
    seeds, blocks, columns, total_steps=None, num_envs: int = 1
) -> tuple[pd.DataFrame, dict[int, str]]:
    first = np.concatenate([b.episodes for b in blocks])
    cols = Block.concat(blocks)
    wall = cols.wall
    frames, status = [], {}
    for j, seed in enumerate(seeds):
        diverged = cols["diverged"][j].astype(bool)
        steps = np.cumsum(cols["length"][j].astype(np.int64))
        if total_steps is not None and steps[-1] >= total_steps:
            # the step budget: the episode (or round of num_envs) that reaches it is the last;
            # the seed's state stopped there while its batch trained on
            last = int(np.argmax(steps >= total_steps))
            diverged = diverged[: (last // num_envs + 1) * num_envs]
        end = int(np.argmax(diverged)) + 1 if diverged.any() else len(diverged)
        status[seed] = "diverged" if diverged.any() else "done"
        length = cols["length"][j][:end].astype(np.int64)
        frames.append(
            pd.DataFrame(
                {
                    "seed": seed,
                    "episode": first[:end],
                    "return": cols["return"][j][:end].astype(np.float64),
                    "length": length,
                    "env_steps": np.cumsum(length),
                    "wall_time_s": wall[:end],
                    **{c: cols[c][j][:end] for c in columns[2:-1]},
                }
            ).astype({"updates": np.int64})
        )
    return pd.concat(frames, ignore_index=True), status
