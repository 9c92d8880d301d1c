"""Live training curves for TensorBoard: one event file per seed (DIR/seed_<k>), one point per
episode, written as each block of episodes finishes (tensorboardX, no TensorFlow needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

# metric column -> TensorBoard tag
TAGS = {
    "return": "episode/return",
    "length": "episode/length",
    "policy_loss": "loss/policy",
    "value_loss": "loss/value",
    "policy_grad_norm": "grad_norm/policy",
    "value_grad_norm": "grad_norm/value",
    "updates": "train/optimizer_steps",
}


class TensorBoardSink:
    """A `bcrl.train` metrics sink: `train(cfg, log=TensorBoardSink(DIR))`; close() when done."""

    def __init__(self, directory: str | Path):
        self.directory = Path(directory)
        self.writers = {}
        self.diverged: set[int] = set()  # seeds whose run ended; later episodes are not logged

    def _writer(self, seed: int):
        if seed not in self.writers:
            from tensorboardX import SummaryWriter

            self.writers[seed] = SummaryWriter(str(self.directory / f"seed_{seed}"))
        return self.writers[seed]

    def __call__(self, seeds, first_episode: int, columns: dict) -> None:
        for j, seed in enumerate(seeds):
            if seed in self.diverged:
                continue
            w = self._writer(seed)
            diverged = columns["diverged"][j].astype(bool)
            n = int(np.argmax(diverged)) + 1 if diverged.any() else len(diverged)
            if diverged.any():
                self.diverged.add(seed)  # the diverging episode is the last one logged
            for column, tag in TAGS.items():
                for i, value in enumerate(columns[column][j][:n]):
                    if np.isfinite(value):
                        w.add_scalar(tag, float(value), first_episode + i)
            w.flush()

    def close(self) -> None:
        for w in self.writers.values():
            w.close()
