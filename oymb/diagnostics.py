"""The paper's Figure 1: how much of each minibatch has a non-zero reward, episode by episode."""

from __future__ import annotations

import numpy as np
import pandas as pd

from oymb.sampler import Schedule, draw
from oymb.trainer import LockstepTrainer, TrainConfig


def composition_trace(
    config: TrainConfig, schedule: Schedule, draws: int, seed: int = 0
) -> pd.DataFrame:
    """Train ``config`` with OYMB on ``schedule``; after each agent's episode, draw ``draws``
    minibatches from its memory with its own sampler (OYMB at the episode's lambda, or
    uniform for HER) and record the mean, min and max share of non-zero rewards.

    The diagnostic draws use their own random stream, so training is as without them.
    """
    trainer = LockstepTrainer(config, schedule=schedule)
    rng = np.random.default_rng(seed)
    batch = trainer.config.batch_size
    rows = []
    while not trainer.finished.all():
        for row in trainer.step():
            a = trainer.agents.index((row["variant"], row["run"]))
            lam = np.zeros(len(trainer.agents))
            lam[a] = 0.0 if row["variant"] == "her" else row["lam"]
            shares = np.empty(draws)
            for i in range(draws):
                uniforms = np.zeros((len(trainer.agents), batch))
                uniforms[a] = rng.random(batch)
                picked = draw(trainer.memory, lam, uniforms).indices[a]
                shares[i] = (trainer.memory.reward[a, picked] > 0).mean()
            rows.append({
                "variant": row["variant"], "run": row["run"], "episode": row["episode"],
                "lam": row["lam"], "memory_size": int(trainer.memory.size[a]),
                "mean": shares.mean(), "min": shares.min(), "max": shares.max(),
            })
    return pd.DataFrame(rows).sort_values(["variant", "run", "episode"]).reset_index(drop=True)
