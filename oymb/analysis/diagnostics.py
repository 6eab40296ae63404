"""The paper's Figure 1: how much of each minibatch has a non-zero reward, episode by episode."""

from __future__ import annotations

import math
from contextlib import closing

import numpy as np
import pandas as pd

from oymb.core.buffer import HER, REAL
from oymb.core.sampler import draw
from oymb.core.schedules import Schedule
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer


def composition_trace(
    config: TrainConfig, schedule: Schedule, draws: int, seed: int = 0
) -> pd.DataFrame:
    """Train ``config`` with OYMB on ``schedule``; after each agent's episode, draw ``draws``
    minibatches from its memory by the OYMB box at the episode's lambda (uniform for a variant
    without one, as HER) and record the mean, min and max share of non-zero rewards, with the
    sizes of its real-goal and HER pools.

    The diagnostic draws use their own random stream, so training is as without them.
    """
    trainer = LockstepTrainer(config, schedule=schedule)
    rng = np.random.default_rng(seed)
    batch = trainer.config.batch_size
    rows = []

    def after_step(finished: list[dict]) -> None:
        for row in finished:
            a = trainer.agents.index((row["variant"], row["run"]))
            lam = 0.0 if math.isnan(row["lam"]) else row["lam"]  # no lambda: uniform
            picked = draw(
                trainer.memory, np.full(draws, lam), rng.random((draws, batch)), np.full(draws, a)
            ).indices
            shares = (trainer.memory.reward[a, picked] > 0).mean(axis=1)
            rows.append({
                "variant": row["variant"], "run": row["run"], "episode": row["episode"],
                "lam": row["lam"], "memory_size": int(trainer.memory.size[a]),
                "real_pool": int(trainer.memory.count[REAL][a]),
                "her_pool": int(trainer.memory.count[HER][a]),
                "mean": shares.mean(), "min": shares.min(), "max": shares.max(),
            })

    with closing(trainer):
        trainer.run(after_step)
    return pd.DataFrame(rows).sort_values(["variant", "run", "episode"]).reset_index(drop=True)
