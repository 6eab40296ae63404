"""Minibatch samplers: uniform (vanilla HER) and OYMB (the paper's sampler box), with schedules.

A sampler only chooses indices into a :class:`~oymb.buffer.HerReplayMemory`; the memory's
``gather`` fetches them. Each draw reports its composition.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from oymb.buffer import HER, REAL, HerReplayMemory


class Draw(NamedTuple):
    """The indices of one minibatch per agent and where they came from."""

    indices: np.ndarray
    """Slots, shape (agents, batch)."""
    n_real: np.ndarray
    """Per agent, how many came from the real-goal pool."""
    n_her: np.ndarray
    """Per agent, how many came from the HER pool."""
    n_uniform: np.ndarray
    """Per agent, how many were drawn uniformly from the whole memory."""


def check_lambda(name: str, value: float) -> None:
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value!r}")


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
"""The manual schedule of the paper's Figure 1 (SPEC section 5)."""


def composition_counts(
    lam: np.ndarray, batch_size: int, memory: HerReplayMemory, agents: np.ndarray | None = None
):
    """The paper's box: n = round(B lambda), n_real = min(n, |real|), n_her = n - n_real.

    ``lam`` is aligned with ``agents`` (default: every agent of the memory, in order).
    Rule for a short or empty HER pool: HER draws are with replacement, so a short pool is
    reused; an empty pool hands its n_her draws to the uniform part.
    """
    agents = slice(None) if agents is None else agents
    n = np.rint(batch_size * np.asarray(lam, float)).astype(np.int64)
    n_real = np.minimum(n, memory.count[REAL][agents])
    n_her = np.where(memory.count[HER][agents] > 0, n - n_real, 0)
    return n_real, n_her, batch_size - n_real - n_her


def draw(
    memory: HerReplayMemory, lam: np.ndarray, uniforms: np.ndarray, agents: np.ndarray | None = None
) -> Draw:
    """One OYMB minibatch per row of ``uniforms`` with per-row ``lam`` (0 gives vanilla HER's
    uniform draw); row i draws from agent ``agents[i]``'s memory (default: row i from agent i).

    ``uniforms`` in [0, 1), shape (rows, batch), is the only randomness: position j of a
    row's batch maps its uniform into the real pool, the HER pool or the whole memory.
    """
    rows = np.arange(memory.n_agents) if agents is None else np.asarray(agents)
    batch = uniforms.shape[1]
    n_real, n_her, n_uniform = composition_counts(lam, batch, memory, agents)
    position = np.arange(batch)[None, :]
    is_real = position < n_real[:, None]
    is_her = ~is_real & (position < (n_real + n_her)[:, None])
    indices = np.floor(uniforms * memory.size[rows][:, None]).astype(np.int64)
    for kind, chosen in ((REAL, is_real), (HER, is_her)):
        if chosen.any():
            at = np.floor(uniforms * memory.count[kind][rows][:, None]).astype(np.int64)
            from_pool = memory.pool[kind][rows[:, None], at]
            indices = np.where(chosen, from_pool, indices)
    return Draw(indices, n_real, n_her, n_uniform)


class UniformSampler:
    """Vanilla HER: every tuple of the agent's memory equally likely, with replacement."""

    def sample(self, memory: HerReplayMemory, uniforms: np.ndarray) -> Draw:
        """One minibatch per agent from ``uniforms`` in [0, 1), shape (agents, batch)."""
        return draw(memory, np.zeros(memory.n_agents), uniforms)


class OYMBSampler:
    """OYMB: lambda's share of each minibatch from the real pool first, then the HER pool.

    ``lam`` holds one lambda per agent; :meth:`end_episode` moves it by the schedule.
    Draws within each pool and over the whole memory are uniform with replacement.
    """

    def __init__(self, schedule: Schedule, n_agents: int):
        self.schedule = schedule
        self.lam = np.full(n_agents, schedule.initial(), dtype=np.float64)

    def end_episode(self, agents: np.ndarray, episodes_done: np.ndarray) -> None:
        """Advance the schedule of ``agents`` that have finished ``episodes_done`` episodes."""
        self.lam[agents] = self.schedule.next(self.lam[agents], episodes_done)

    def sample(self, memory: HerReplayMemory, uniforms: np.ndarray) -> Draw:
        """One minibatch per agent from ``uniforms`` in [0, 1), shape (agents, batch)."""
        return draw(memory, self.lam, uniforms)
