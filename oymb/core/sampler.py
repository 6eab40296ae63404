"""What a minibatch sampler is, and the draw every box-based one shares (docs/design.md,
"Samplers" and "The OYMB box").

A sampler only chooses indices into a :class:`~oymb.core.buffer.HerReplayMemory`; the memory's
``gather`` fetches them (as Stable-Baselines3's buffers separate ``sample`` from gathering).
Each job's agents are grouped by variant, and each group has one sampler; the samplers are in
``oymb.core.samplers``, one module each, registered in ``oymb.core.variants``. A draw reports
its parts in the words both runners use: *real* (the real-goal success pool), *relabelled*
(the HER success pool) and the *rest* (the whole memory, uniformly or by priority).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, NamedTuple

import numpy as np

from oymb.core.box import guaranteed, split
from oymb.core.buffer import HER, REAL, HerReplayMemory
from oymb.core.registry import Option
from oymb.envs.goal_envs import goal_ids


class Draw(NamedTuple):
    """The indices of one minibatch per agent and where they came from."""

    indices: np.ndarray
    """Slots, shape (agents, batch)."""
    real: np.ndarray
    """Per agent, how many came from the real-goal success pool (the batch's first positions)."""
    relabelled: np.ndarray
    """Per agent, how many came from the relabelled (HER) success pool (the next positions)."""
    rest: np.ndarray
    """Per agent, how many came from the whole memory (uniformly, or by priority)."""
    weights: np.ndarray | None = None
    """Importance weights (agents, batch) float32, or None where every weight is 1."""


def box_counts(memory: HerReplayMemory, lam, batch: int, agents=None):
    """``guaranteed`` for ``agents`` (default: all) of ``memory`` at their own ``lam``."""
    agents = slice(None) if agents is None else agents
    return guaranteed(lam, batch, memory.count[REAL][agents], memory.count[HER][agents])


def pool_positions(n_real: np.ndarray, n_relabelled: np.ndarray, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Which batch positions the real pool and the relabelled pool fill: the first n_real, then
    n_relabelled."""
    position = np.arange(batch)[None, :]
    is_real = position < n_real[:, None]
    return is_real, ~is_real & (position < (n_real + n_relabelled)[:, None])


def from_pools(memory: HerReplayMemory, indices: np.ndarray, uniforms: np.ndarray, rows: np.ndarray,
               is_real: np.ndarray, is_relabelled: np.ndarray) -> np.ndarray:
    """``indices`` with the positions ``is_real`` and ``is_relabelled`` drawn uniformly (each
    position's own uniform) from the agents' real and relabelled pools."""
    for kind, chosen in ((REAL, is_real), (HER, is_relabelled)):
        if chosen.any():
            at = np.floor(uniforms * memory.count[kind][rows][:, None]).astype(np.int64)
            indices = np.where(chosen, memory.pool[kind][rows[:, None], at], indices)
    return indices


def draw(
    memory: HerReplayMemory, lam: np.ndarray, uniforms: np.ndarray, agents: np.ndarray | None = None,
    goal_set: np.ndarray | None = None,
) -> Draw:
    """One OYMB minibatch per row of ``uniforms`` with per-row ``lam`` (0 gives vanilla HER's
    uniform draw); row i draws from agent ``agents[i]``'s memory (default: row i from agent i).

    ``uniforms`` in [0, 1), shape (rows, batch), is the only randomness: position j of a
    row's batch maps its uniform into the real pool, the relabelled pool or the whole memory.
    With ``goal_set`` (the task's real goals, one per row), the real part is split across them
    by ``split_real``.
    """
    rows = np.arange(memory.n_agents) if agents is None else np.asarray(agents)
    batch = uniforms.shape[1]
    n_real, n_relabelled, n_rest = box_counts(memory, lam, batch, agents)
    is_real, is_relabelled = pool_positions(n_real, n_relabelled, batch)
    indices = np.floor(uniforms * memory.size[rows][:, None]).astype(np.int64)
    indices = from_pools(memory, indices, uniforms, rows, is_real, is_relabelled)
    if goal_set is not None and len(goal_set) > 1:
        split_real(memory, indices, n_real, uniforms, rows, goal_set)
    return Draw(indices, n_real, n_relabelled, n_rest)


def split_real(memory: HerReplayMemory, indices: np.ndarray, n_real: np.ndarray,
               uniforms: np.ndarray, rows: np.ndarray, goal_set: np.ndarray) -> None:
    """Redraw each row's real part (its first ``n_real`` positions) in place, split (``split``)
    across the goals of ``goal_set`` that have real successes in that agent's pool, in
    ``goal_set``'s order. Position j still uses its own uniform, mapped into its goal's part of
    the real pool (kept in pool order), so with one such goal the draw is the pooled one."""
    for i in np.flatnonzero(n_real > 0):
        a = rows[i]
        slots = memory.pool[REAL][a, : memory.count[REAL][a]]
        goal = goal_ids(memory.goal[a, slots], goal_set)
        active = [g for g in range(len(goal_set)) if (goal == g).any()]
        if len(active) < 2:
            continue
        start = 0
        for g, share in zip(active, split(int(n_real[i]), len(active))):
            own = slots[goal == g]
            at = np.floor(uniforms[i, start : start + share] * len(own)).astype(np.int64)
            indices[i, start : start + share] = own[at]
            start += share


class Sampler(ABC):
    """Chooses the minibatches of one variant's agents: global indices ``agents`` (ascending,
    contiguous) of a job whose config is ``config``.

    The trainer calls ``sample`` before each update, ``update_priorities`` after it (with each
    drawn tuple's TD error), ``end_episode`` when an agent finishes one, ``facts`` for the
    episode's row, and ``state_dict``/``load_state_dict`` for checkpoints. A subclass overrides
    ``sample`` and whichever of the others it needs, and declares the settings it reads in
    ``settings`` (docs/design.md, "Adding a sampler").
    """

    settings: ClassVar[tuple[Option, ...]] = ()
    """The config settings this sampler reads (the config's fields and checks are made from
    them; the others do not enter its runs' identity)."""
    prioritised: ClassVar[bool] = False
    """Whether draws carry importance weights (and rows record their mean and beta)."""
    per_goal: ClassVar[bool] = False
    """Whether the real part is split across the task's goals (``split_real``)."""

    def __init__(self, config, agents: np.ndarray, schedule=None):
        self.config = config
        self.agents = np.asarray(agents, np.int64)
        self.first = int(self.agents[0]) if len(self.agents) else 0

    @classmethod
    def check_config(cls, config) -> None:
        """Checks across this sampler's settings (each one alone is checked by its ``Option``);
        ``ValueError`` in one line."""
        return

    def local(self, agents: np.ndarray) -> np.ndarray | slice:
        """Positions of global ``agents`` in this sampler's arrays (a slice when all of them)."""
        return slice(None) if len(agents) == len(self.agents) else np.asarray(agents) - self.first

    @abstractmethod
    def sample(self, memory: HerReplayMemory, uniforms: np.ndarray, agents: np.ndarray) -> Draw:
        """One minibatch for each of ``agents`` (ascending, all this sampler's) from
        ``uniforms`` in [0, 1), shape (len(agents), batch)."""

    def update_priorities(self, agents: np.ndarray, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """After the update on the slots ``indices`` drawn for ``agents``: each tuple's TD
        error (agents, batch)."""
        return

    def end_episode(self, agent: int, episodes_done: int) -> None:
        """``agent`` has finished ``episodes_done`` episodes."""
        return

    def facts(self, agent: int) -> dict:
        """What the row of ``agent``'s running episode records of the sampler."""
        return {"lam": float("nan")}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        return
