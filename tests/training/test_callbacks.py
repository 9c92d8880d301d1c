"""`bcrl.train(cfg, loggers=..., callbacks=...)` (#47 item 4): callbacks hear every episode
and evaluation with its env steps, a False stops the batch at its block's end with every
episode trained kept, a raising callback stops training with the checkpoint written and the
error named, and the loggers are the CLI's sinks."""

import numpy as np
import pandas as pd
import pytest

import bcrl
from bcrl import TrainConfig
from bcrl.callbacks import Callback, CallbackError, StopAtReward
from bcrl.io.checkpoint import Checkpointer
from bcrl.io.loggers import CsvSink

CFG = TrainConfig(
    env="gymnax:CartPole-v1",
    algo="reinforce-baseline",
    order="backward",
    lr=1e-3,
    episodes=40,
    episodes_per_call=10,
    seeds=(0, 1, 2),
    seed_batch=2,
)


class Recorder(Callback):
    def __init__(self):
        self.episodes, self.evals = [], []

    def on_episode(self, seed, episode, env_steps, metrics):
        self.episodes.append((seed, episode, env_steps, metrics["return"], metrics["length"]))

    def on_eval(self, seed, episode, env_steps, row):
        self.evals.append((seed, episode, env_steps, row["mode"], row["mean"]))


def test_callbacks_hear_every_episode_with_its_env_steps_and_every_evaluation():
    rec = Recorder()
    cfg = CFG.replace(eval_every=20, eval_episodes=2)
    res = bcrl.train(cfg, progress=False, callbacks=[rec])
    heard = pd.DataFrame(rec.episodes, columns=["seed", "episode", "env_steps", "return", "len"])
    m = res.metrics.sort_values(["seed", "episode"]).reset_index(drop=True)
    heard = heard.sort_values(["seed", "episode"]).reset_index(drop=True)
    assert len(heard) == len(m) == 3 * 40
    assert (heard["episode"] == m["episode"]).all() and (heard["seed"] == m["seed"]).all()
    assert np.array_equal(heard["return"], m["return"])
    assert np.array_equal(heard["env_steps"], m["env_steps"])
    evals = res.evaluations
    assert len(rec.evals) == len(evals)  # per seed, each mode, at episodes 20 and 40
    assert {(s, e) for s, e, *_ in rec.evals} == {(s, e) for s in (0, 1, 2) for e in (20, 40)}
    for seed, episode, steps, _, _ in rec.evals:  # the env steps trained when it ran
        row = m[(m["seed"] == seed) & (m["episode"] == episode - 1)]
        assert steps == int(row["env_steps"].iloc[0])


def test_false_stops_the_batch_at_its_blocks_end_and_keeps_what_was_trained():
    class StopAt(Callback):
        def on_episode(self, seed, episode, env_steps, metrics):
            return episode < 13  # False from episode 13: the block of 10-19 ends it

    res = bcrl.train(CFG, progress=False, callbacks=[StopAt()])
    per_seed = res.metrics.groupby("seed")["episode"].max().to_dict()
    assert per_seed == {0: 19, 1: 19, 2: 19}  # each batch stops on its own, after 20
    full = bcrl.train(CFG.replace(episodes=20), progress=False)
    cols = ["seed", "episode", "return", "length", "env_steps"]
    assert res.metrics[cols].equals(full.metrics[cols])  # the same episodes, not others


def test_stop_at_reward_stops_once_every_seed_of_the_batch_reached_it():
    res = bcrl.train(
        CFG.replace(episodes=200, seeds=(0, 1)),
        progress=False,
        callbacks=[StopAtReward(40.0, window=10)],
    )
    last = res.metrics.sort_values("episode").groupby("seed").tail(10)
    assert res.metrics["episode"].max() < 199  # stopped early
    assert (last.groupby("seed")["return"].mean() >= 40.0).all()
    with pytest.raises(ValueError, match="on must be"):
        StopAtReward(1.0, on="test")


def test_a_raising_callback_stops_training_with_the_checkpoint_written_and_names_the_error(
    tmp_path,
):
    class Broken(Callback):
        def on_episode(self, seed, episode, env_steps, metrics):
            if episode == 25:
                raise KeyError("no such metric")

    ckpt = Checkpointer(tmp_path / "ckpt", every=10)
    cfg = CFG.replace(seeds=(0,))
    with pytest.raises(CallbackError, match=r"Broken.on_episode raised KeyError.*episode 25"):
        bcrl.train(cfg, progress=False, checkpoint=ckpt, callbacks=[Broken()])
    resumed = bcrl.train(cfg, progress=False, checkpoint=Checkpointer(tmp_path / "ckpt", 10),
                         resume=True)  # fmt: skip
    full = bcrl.train(cfg, progress=False)
    cols = ["seed", "episode", "return", "length", "env_steps"]
    assert resumed.metrics[cols].equals(full.metrics[cols])  # from episode 30, exactly


def test_loggers_are_the_clis_sinks_and_are_closed_at_the_end(tmp_path):
    csv = CsvSink(tmp_path / "log.csv")
    res = bcrl.train(CFG.replace(seeds=(0,)), progress=False, loggers=[csv])
    assert csv.file.closed
    log = pd.read_csv(tmp_path / "log.csv")
    ret = log[log["metric"] == "episode/return"].sort_values("episode")
    assert np.array_equal(ret["value"], res.metrics["return"])
    assert np.array_equal(ret["env_steps"], res.metrics["env_steps"])
    with pytest.raises(TypeError, match="loggers take bcrl.io.loggers sinks"):
        bcrl.train(CFG.replace(seeds=(0,)), progress=False, loggers=["tb"])
    with pytest.raises(TypeError, match="callbacks take"):
        bcrl.train(CFG.replace(seeds=(0,)), progress=False, callbacks=[print])
