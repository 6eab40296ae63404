"""Two lockstep trainers over halves of a task's runs, overlapping learning with env stepping.

Each half's environments step in their own worker process. While one half's environments
step, this process stores, samples and learns for the other half, so on two cores the
environments (about half of a lockstep step) cost little extra. Agents are independent, so
splitting them changes no result beyond float rounding of the batched matrix products.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from oymb.sampler import Schedule
from oymb.trainer import LockstepTrainer, TrainConfig, sort_rows


class PipelinedTrainer:
    """The :class:`~oymb.trainer.LockstepTrainer` interface over two interleaved halves."""

    def __init__(self, config: TrainConfig, schedule: Schedule | None = None):
        self.config = config = config.resolve()
        runs = list(range(config.runs))
        halves = [runs[: (len(runs) + 1) // 2], runs[(len(runs) + 1) // 2 :]]
        self.parts = [
            LockstepTrainer(config, schedule, runs=half, env_worker=True) for half in halves if half
        ]
        self.agents = [agent for part in self.parts for agent in part.agents]

    @property
    def finished(self) -> np.ndarray:
        return np.concatenate([part.finished for part in self.parts])

    @property
    def successes(self) -> np.ndarray:
        return np.concatenate([part.successes for part in self.parts])

    @property
    def rows(self) -> list[dict]:
        return [row for part in self.parts for row in part.rows]

    @property
    def total_episodes(self) -> int:
        return sum(part.total_episodes for part in self.parts)

    def step(self) -> list[dict]:
        """One lockstep step of every half: each half learns while the other's envs step."""
        for part in self.parts:
            if part.pending is None and not part.finished.all():
                part.send()
        rows = []
        for part in self.parts:
            if part.pending is not None:
                rows += part.receive()
                if not part.finished.all():
                    part.send()
        return rows

    def run(self) -> pd.DataFrame:
        while not self.finished.all():
            self.step()
        return self.results()

    def results(self) -> pd.DataFrame:
        return sort_rows(self.rows)

    def memory_sizes(self) -> np.ndarray:
        return np.concatenate([part.memory_sizes() for part in self.parts])

    def state_dict(self, memory_since: np.ndarray | None = None) -> dict:
        bounds = np.cumsum([0] + [len(part.agents) for part in self.parts])
        return {
            "parts": [
                part.state_dict(None if memory_since is None else memory_since[lo:hi])
                for part, lo, hi in zip(self.parts, bounds[:-1], bounds[1:])
            ]
        }

    def load_state_dicts(self, states: list[dict]) -> None:
        for i, part in enumerate(self.parts):
            part.load_state_dicts([state["parts"][i] for state in states])

    def close(self) -> None:
        for part in self.parts:
            part.close()
