"""The schedules between episodes: epsilon (exploration) and lambda (OYMB's share).

See docs/design.md, "Schedules". Every schedule is a pure function of the episodes finished,
so it has no state of its own to save: an agent's lambda or epsilon is restored with its
episode count.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


def check_lambda(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value!r}")


@dataclass(frozen=True)
class EpsilonSchedule:
    """Epsilon-greedy's rate: linear from ``start`` at episode 0 to ``end`` after the first
    ``horizon`` fraction of the run's ``episodes``, then ``end``."""

    start: float
    end: float
    episodes: int
    horizon: float = 1.0

    def __post_init__(self):
        if not 0.0 < self.horizon <= 1.0:
            raise ValueError(f"epsilon_horizon must lie in (0, 1], got {self.horizon!r}")

    @property
    def annealing_episodes(self) -> int:
        """Episodes from epsilon = start to the first episode at epsilon = end, inclusive."""
        return max(round(self.horizon * self.episodes), 1)

    def __call__(self, episode: np.ndarray) -> np.ndarray:
        frac = np.asarray(episode, float) / max(self.annealing_episodes - 1, 1)
        return self.start + (self.end - self.start) * np.minimum(frac, 1.0)


class Schedule(Protocol):
    """How lambda moves between episodes."""

    def initial(self) -> float: ...

    def next(self, lam: np.ndarray, episodes_done: np.ndarray) -> np.ndarray:
        """Lambda for the next episode, given the current one and the episodes finished."""


@dataclass(frozen=True)
class MultiplicativeSchedule:
    """The paper's schedule: after each episode lambda <- delta * lambda, clipped to the limit.

    The limit is a floor when delta < 1 and a cap when delta > 1 (delta = 1 keeps lambda).
    """

    lam: float
    delta: float
    limit: float

    def __post_init__(self):
        check_lambda("lam", self.lam)
        check_lambda("lam_limit", self.limit)
        if not self.delta > 0:
            raise ValueError(f"delta must be > 0, got {self.delta!r}")
        if (self.delta < 1 and self.limit > self.lam) or (self.delta > 1 and self.limit < self.lam):
            side = "a floor <= lam" if self.delta < 1 else "a cap >= lam"
            raise ValueError(
                f"lam_limit {self.limit!r} is on the wrong side of lam {self.lam!r}: "
                f"with delta {self.delta!r} it must be {side}"
            )

    def initial(self) -> float:
        return self.lam

    def next(self, lam: np.ndarray, episodes_done: np.ndarray) -> np.ndarray:
        moved = self.delta * lam
        if self.delta < 1:
            return np.maximum(moved, self.limit)
        if self.delta > 1:
            return np.minimum(moved, self.limit)
        return moved


@dataclass(frozen=True)
class ManualSchedule:
    """A piecewise-constant schedule: ``values[i]`` from episode ``starts[i]`` on."""

    starts: tuple[int, ...]
    values: tuple[float, ...]

    def __post_init__(self):
        if len(self.starts) != len(self.values) or not self.starts or self.starts[0] != 0:
            raise ValueError(
                f"a manual schedule needs matching starts and values with starts[0] == 0, "
                f"got starts={self.starts!r} values={self.values!r}"
            )
        if list(self.starts) != sorted(set(self.starts)):
            raise ValueError(f"manual schedule starts must increase, got {self.starts!r}")
        for v in self.values:
            check_lambda("manual schedule value", v)

    def initial(self) -> float:
        return self.values[0]

    def value(self, episode: int | np.ndarray) -> np.ndarray:
        """Lambda in effect during ``episode`` (0-based)."""
        at = np.searchsorted(np.asarray(self.starts), episode, side="right") - 1
        return np.asarray(self.values)[at]

    def next(self, lam: np.ndarray, episodes_done: np.ndarray) -> np.ndarray:
        return self.value(episodes_done)


FIGURE1_SCHEDULE = ManualSchedule(starts=(0, 25, 50), values=(0.04, 0.025, 0.055))
"""The manual schedule of the paper's Figure 1 (docs/design.md, "Figure 1")."""
