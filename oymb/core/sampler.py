"""Minibatch samplers (docs/design.md, "Samplers" and "The OYMB box").

A sampler only chooses indices into a :class:`~oymb.core.buffer.HerReplayMemory`; the memory's
``gather`` fetches them (as Stable-Baselines3's buffers separate ``sample`` from gathering).
Each job's agents are grouped by variant, and each group has one sampler: ``UniformSampler``
(vanilla HER) and ``OYMBSampler`` (the OYMB box) here, the prioritised ones in ``oymb.core.per``.
Each draw reports its composition.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oymb.core.buffer import HER, REAL, HerReplayMemory
from oymb.core.schedules import Schedule
from oymb.envs.goal_envs import goal_ids


class Draw(NamedTuple):
    """The indices of one minibatch per agent and where they came from."""

    indices: np.ndarray
    """Slots, shape (agents, batch)."""
    n_real: np.ndarray
    """Per agent, how many came from the real-goal pool."""
    n_her: np.ndarray
    """Per agent, how many came from the HER pool."""
    n_uniform: np.ndarray
    """Per agent, how many came from the whole memory (uniformly, or by priority)."""
    weights: np.ndarray | None = None
    """Importance weights (agents, batch) float32, or None where every weight is 1."""


def composition_counts(
    lam: np.ndarray, batch_size: int, memory: HerReplayMemory, agents: np.ndarray | None = None
):
    """The paper's box: n = round(B lambda), n_real = min(n, |real|), n_her = n - n_real.

    ``lam`` is aligned with ``agents`` (default: every agent of the memory, in order).
    Rule for a short or empty HER pool: HER draws are with replacement, so a short pool is
    reused; an empty pool hands its n_her draws to the whole memory.
    """
    agents = slice(None) if agents is None else agents
    n = np.rint(batch_size * np.asarray(lam, float)).astype(np.int64)
    n_real = np.minimum(n, memory.count[REAL][agents])
    n_her = np.where(memory.count[HER][agents] > 0, n - n_real, 0)
    return n_real, n_her, batch_size - n_real - n_her


def draw(
    memory: HerReplayMemory, lam: np.ndarray, uniforms: np.ndarray, agents: np.ndarray | None = None,
    goal_set: np.ndarray | None = None,
) -> Draw:
    """One OYMB minibatch per row of ``uniforms`` with per-row ``lam`` (0 gives vanilla HER's
    uniform draw); row i draws from agent ``agents[i]``'s memory (default: row i from agent i).

    ``uniforms`` in [0, 1), shape (rows, batch), is the only randomness: position j of a
    row's batch maps its uniform into the real pool, the HER pool or the whole memory. With
    ``goal_set`` (the task's real goals, one per row), the real part is split across them by
    ``split_real``.
    """
    rows = np.arange(memory.n_agents) if agents is None else np.asarray(agents)
    batch = uniforms.shape[1]
    n_real, n_her, n_uniform = composition_counts(lam, batch, memory, agents)
    is_real, is_her = pool_positions(n_real, n_her, batch)
    indices = np.floor(uniforms * memory.size[rows][:, None]).astype(np.int64)
    for kind, chosen in ((REAL, is_real), (HER, is_her)):
        if chosen.any():
            at = np.floor(uniforms * memory.count[kind][rows][:, None]).astype(np.int64)
            from_pool = memory.pool[kind][rows[:, None], at]
            indices = np.where(chosen, from_pool, indices)
    if goal_set is not None and len(goal_set) > 1:
        split_real(memory, indices, n_real, uniforms, rows, goal_set)
    return Draw(indices, n_real, n_her, n_uniform)


def split_real(memory: HerReplayMemory, indices: np.ndarray, n_real: np.ndarray,
               uniforms: np.ndarray, rows: np.ndarray, goal_set: np.ndarray) -> None:
    """Redraw each row's real part (its first ``n_real`` positions) in place, split equally
    across the goals of ``goal_set`` that have real successes in that agent's pool, in
    ``goal_set``'s order: ``n_real // k`` each, and the remainder one each to the first goals
    (docs/design.md, "Multiple goals"). Position j still uses its own uniform, mapped into its
    goal's part of the real pool (kept in pool order), so with one such goal the draw is the
    pooled one."""
    for i in np.flatnonzero(n_real > 0):
        a = rows[i]
        slots = memory.pool[REAL][a, : memory.count[REAL][a]]
        goal = goal_ids(memory.goal[a, slots], goal_set)
        active = [g for g in range(len(goal_set)) if (goal == g).any()]
        if len(active) < 2:
            continue
        each, remainder = divmod(int(n_real[i]), len(active))
        start = 0
        for k, g in enumerate(active):
            share = each + (k < remainder)
            own = slots[goal == g]
            at = np.floor(uniforms[i, start : start + share] * len(own)).astype(np.int64)
            indices[i, start : start + share] = own[at]
            start += share


def pool_positions(n_real: np.ndarray, n_her: np.ndarray, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Which batch positions the real pool and the HER pool fill: the first n_real, then n_her."""
    position = np.arange(batch)[None, :]
    is_real = position < n_real[:, None]
    return is_real, ~is_real & (position < (n_real + n_her)[:, None])


class Sampler:
    """Chooses the minibatches of one variant's agents: global indices ``agents`` (ascending,
    contiguous) of a job whose config is ``config``.

    The interface the trainer uses: ``sample`` before each update, ``learned`` after it (with
    each drawn tuple's TD error), ``end_episode`` when an agent finishes one, ``facts`` for the
    episode's row, and ``state_dict``/``load_state_dict`` for checkpoints. A subclass overrides
    ``sample`` and whichever of the others it needs.
    """

    prioritised = False
    """Whether draws carry importance weights (and rows record their mean and beta)."""
    per_goal = False
    """Whether the real part is split across the task's goals (``split_real``)."""

    def __init__(self, config, agents: np.ndarray, schedule: Schedule | None = None):
        self.config = config
        self.agents = np.asarray(agents, np.int64)
        self.first = int(self.agents[0]) if len(self.agents) else 0

    def local(self, agents: np.ndarray) -> np.ndarray | slice:
        """Positions of global ``agents`` in this sampler's arrays (a slice when all of them)."""
        return slice(None) if len(agents) == len(self.agents) else np.asarray(agents) - self.first

    def sample(self, memory: HerReplayMemory, uniforms: np.ndarray, agents: np.ndarray) -> Draw:
        """One minibatch for each of ``agents`` (ascending, all this sampler's) from
        ``uniforms`` in [0, 1), shape (len(agents), batch)."""
        raise NotImplementedError

    def learned(self, agents: np.ndarray, indices: np.ndarray, td_errors: np.ndarray) -> None:
        """After the update on the slots ``indices`` drawn for ``agents``: each tuple's TD
        error (agents, batch)."""

    def end_episode(self, agent: int, episodes_done: int) -> None:
        """``agent`` has finished ``episodes_done`` episodes."""

    def facts(self, agent: int) -> dict:
        """What the row of ``agent``'s running episode records of the sampler."""
        return {"lam": float("nan")}

    def state_dict(self) -> dict:
        return {}

    def load_state_dict(self, state: dict) -> None:
        pass


class UniformSampler(Sampler):
    """Vanilla HER: uniform over the whole memory, with replacement (the OYMB box at lambda 0)."""

    def sample(self, memory, uniforms, agents):
        return draw(memory, np.zeros(len(agents)), uniforms, agents)


class OYMBSampler(Sampler):
    """The OYMB box at each agent's own lambda, which starts at ``schedule.initial()`` (default:
    the config's multiplicative schedule) and moves by the schedule after each episode."""

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents)
        self.schedule = schedule or config.schedule()
        self.lam = np.full(len(self.agents), self.schedule.initial())

    def sample(self, memory, uniforms, agents):
        return draw(memory, self.lam[self.local(agents)], uniforms, agents)

    def end_episode(self, agent, episodes_done):
        i = agent - self.first
        self.lam[i] = self.schedule.next(self.lam[i : i + 1], np.array([episodes_done]))[0]

    def facts(self, agent):
        return {"lam": float(self.lam[agent - self.first])}

    def state_dict(self):
        return {"lam": self.lam.copy()}

    def load_state_dict(self, state):
        self.lam[:] = state["lam"]


class OYMBGoalsSampler(OYMBSampler):
    """The OYMB box with its real part split equally across the goals that have real successes
    (``split_real``); on a single-goal task, ``OYMBSampler``."""

    per_goal = True

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents, schedule)
        self.goal_set: np.ndarray | None = None  # the task's goals, read off the memory's env

    def sample(self, memory, uniforms, agents):
        if self.goal_set is None:
            self.goal_set = memory.env.goal_set()
        return draw(memory, self.lam[self.local(agents)], uniforms, agents, self.goal_set)
