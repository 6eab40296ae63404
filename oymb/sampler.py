"""Minibatch sampling: the OYMB box (docs/design.md, "The OYMB box"); lambda 0 is vanilla HER.

A sampler only chooses indices into a :class:`~oymb.buffer.HerReplayMemory`; the memory's
``gather`` fetches them. Each draw reports its composition.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oymb.buffer import HER, REAL, HerReplayMemory
from oymb.schedules import Schedule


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


class OYMBSampler:
    """Each agent's minibatch sampler: OYMB at its own lambda on ``schedule``, or vanilla HER.

    Agents where ``is_oymb`` is False stay at lambda 0 (uniform over the memory, the HER
    baseline); the others start at ``schedule.initial()`` and move by the schedule after each
    of their episodes. Draws within each pool and over the whole memory are uniform with
    replacement.
    """

    def __init__(self, schedule: Schedule, is_oymb: np.ndarray):
        self.schedule = schedule
        self.is_oymb = np.asarray(is_oymb, bool)
        self.lam = np.where(self.is_oymb, schedule.initial(), 0.0)

    def sample(self, memory: HerReplayMemory, uniforms: np.ndarray, agents: np.ndarray) -> Draw:
        """One minibatch for each of ``agents`` (ascending) from ``uniforms`` in [0, 1),
        shape (len(agents), batch)."""
        lam = self.lam if len(agents) == len(self.lam) else self.lam[agents]
        return draw(memory, lam, uniforms, agents)

    def end_episode(self, agent: int, episodes_done: int) -> None:
        """Advance ``agent``'s lambda after it has finished ``episodes_done`` episodes."""
        if self.is_oymb[agent]:
            self.lam[agent] = self.schedule.next(self.lam[agent : agent + 1], np.array([episodes_done]))[0]

    def state_dict(self) -> dict:
        return {"lam": self.lam.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.lam[:] = state["lam"]
