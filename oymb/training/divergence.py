"""The divergence guard: training stops at the first non-finite loss or Q-value."""

from __future__ import annotations

import numpy as np


class DivergenceError(RuntimeError):
    """A loss or Q-value stopped being finite."""


class DivergenceGuard:
    """Checks values per agent and raises ``DivergenceError`` naming the first bad agent."""

    def __init__(self, task: str, agents: list[tuple[str, int]]):
        self.task, self.agents = task, agents

    def check(self, what: str, values: np.ndarray, agents: np.ndarray, episodes: np.ndarray) -> None:
        """``values`` has one leading row per entry of ``agents``, playing ``episodes``."""
        finite = np.isfinite(values).reshape(len(agents), -1).all(axis=1)
        if finite.all():
            return
        i = int(np.flatnonzero(~finite)[0])
        variant, run = self.agents[int(agents[i])]
        raise DivergenceError(
            f"non-finite {what} in task {self.task}, variant {variant}, run {run}, "
            f"episode {int(episodes[i])}"
        )
