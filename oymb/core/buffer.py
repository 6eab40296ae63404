"""Replay memory with Hindsight Experience Replay, one ring per agent (paper section 3;
docs/design.md, "HER" and "The OYMB box").

All agents of a lockstep run share preallocated arrays with a leading agent axis; each agent
has its own ring (``pos``, ``size``) and its own two pools of slots: ``real`` (reward-1 tuples
under the real goal) and ``her`` (reward-1 tuples under a relabelled goal). A slot that the
ring overwrites leaves its pool, so a pool never holds a stale index.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from oymb.envs.goal_envs import GoalEnv

NO_POOL, REAL, HER = 0, 1, 2
POOL_NAMES = {REAL: "real", HER: "her"}
STRATEGIES = ("final", "future")
HER_SUCCESS = ("equal", "task")
"""Which relabelled tuples succeed (docs/design.md, "HER"): ``equal``, the paper's box (reward 1
only when the achieved goal equals g' exactly), or ``task``, the task's own success test on g'
(its ``compute_reward``, as Stable-Baselines3 and gymnasium-robotics do)."""


class Transitions(NamedTuple):
    """A gathered minibatch, every array with leading axes (agents, batch)."""

    obs: np.ndarray
    goal: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray


def _layout(shapes: dict[str, tuple[int, ...]]) -> tuple[dict[str, slice | int], int]:
    """Each field's columns of a row laid out in the order of ``shapes`` (a slice for a
    vector field, an index for a scalar one, shape ``()``), and the row's width."""
    columns, start = {}, 0
    for field, shape in shapes.items():
        columns[field] = slice(start, start + shape[0]) if shape else start
        start += shape[0] if shape else 1
    return columns, start


class HerReplayMemory:
    """Preallocated per-agent rings of ``(s, g, a, r, s', terminated)`` tuples with HER.

    Real transitions are added as they happen (:meth:`add`); :meth:`end_episode` stores the
    episode again under relabelled goals: ``"final"`` uses the achieved goal of the episode's
    last state (the paper's), ``"future"`` uses ``her_k`` achieved goals drawn from each
    step's own future (Andrychowicz et al., 2017). Relabelled rewards follow ``her_success``
    (``HER_SUCCESS``) and goal-dependent observation features are recomputed for the new goal.
    A relabelled tuple counts as terminal when it succeeds under its goal or the real one ended
    the episode. Relabelled copies whose goal equals the real goal are not stored (duplicates).
    """

    def __init__(
        self,
        goal_env: GoalEnv,
        n_agents: int,
        capacity: int,
        max_episode_steps: int,
        strategy: str = "final",
        her_k: int = 4,
        her_success: str = "equal",
    ):
        if strategy not in STRATEGIES:
            raise ValueError(f"unknown HER strategy {strategy!r}; expected one of {STRATEGIES}")
        if her_success not in HER_SUCCESS:
            raise ValueError(f"unknown her_success {her_success!r}; expected one of {HER_SUCCESS}")
        copies = 1 + (her_k if strategy == "future" else 1)
        if capacity < copies * max_episode_steps:
            raise ValueError(
                f"capacity {capacity} is too small; need at least {copies * max_episode_steps} "
                f"({copies} copies of a {max_episode_steps}-step episode)"
            )
        self.env = goal_env
        self.strategy, self.her_k, self.her_success = strategy, her_k, her_success
        self.n_agents, self.capacity = n_agents, capacity
        obs_dim = goal_env.observation_space["observation"].shape[0]
        goal_dim = goal_env.observation_space["desired_goal"].shape[0]
        shape = (n_agents, capacity)
        shapes = {"obs": (obs_dim,), "goal": (goal_dim,), "action": (), "reward": (),
                  "next_obs": (obs_dim,), "terminated": ()}
        self._columns, width = _layout(shapes)
        self.rows = np.zeros((*shape, width), np.float32)
        """Every slot's tuple in one row (actions as exact float32 integers), so gathering a
        minibatch reads one place in memory per tuple; the fields are views of it."""
        for field, columns in self._columns.items():
            setattr(self, field, self.rows[..., columns])
        self.pos = np.zeros(n_agents, np.int64)
        self.size = np.zeros(n_agents, np.int64)
        self.added = np.zeros(n_agents, np.int64)
        """Tuples each agent has ever written (its slots are written in ring order)."""
        # pools: pool[kind][a, :count[kind][a]] are slots; pool_of/pool_at locate a slot.
        self.pool = {REAL: np.zeros(shape, np.int32), HER: np.zeros(shape, np.int32)}
        self.count = {REAL: np.zeros(n_agents, np.int64), HER: np.zeros(n_agents, np.int64)}
        self.pool_of = np.zeros(shape, np.int8)
        self.pool_at = np.zeros(shape, np.int32)
        # the running episode of each agent: achieved goals s_0..s_t and the slots of its steps
        # real transitions of a running episode fill consecutive ring slots from _episode_start
        self._episode_start = np.zeros(n_agents, np.int64)
        self._episode_len = np.zeros(n_agents, np.int64)
        self._episode_achieved = np.zeros((n_agents, max_episode_steps + 1, goal_dim), np.float32)

    @property
    def real_indices(self) -> list[np.ndarray]:
        """Per agent, the slots of reward-1 tuples under the real goal."""
        return [self.pool[REAL][a, : self.count[REAL][a]] for a in range(self.n_agents)]

    @property
    def her_indices(self) -> list[np.ndarray]:
        """Per agent, the slots of reward-1 tuples under a relabelled goal."""
        return [self.pool[HER][a, : self.count[HER][a]] for a in range(self.n_agents)]

    def start_episode(self, agent: int, achieved_goal: np.ndarray) -> None:
        """Begin agent's episode at a state that achieves ``achieved_goal``."""
        self._episode_start[agent] = self.pos[agent]
        self._episode_len[agent] = 0
        self._episode_achieved[agent, 0] = achieved_goal

    def add(
        self,
        agents: np.ndarray,
        obs: np.ndarray,
        goal: np.ndarray,
        action: np.ndarray,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: np.ndarray,
        next_achieved: np.ndarray,
    ) -> None:
        """Store one real transition for each agent in ``agents`` (distinct; arrays aligned
        with it)."""
        agents = np.asarray(agents, np.int64)
        slots = self._claim(agents, np.ones(len(agents), np.int64))
        self._write(agents, slots, obs, goal, action, reward, next_obs, terminated, REAL)
        self._episode_len[agents] += 1
        self._episode_achieved[agents, self._episode_len[agents]] = next_achieved

    def end_episode(self, agent: int, rng: np.random.Generator) -> None:
        """Store agent's finished episode again under relabelled goals (HER)."""
        steps = int(self._episode_len[agent])
        if steps == 0:
            return
        slots = (self._episode_start[agent] + np.arange(steps)) % self.capacity
        achieved = self._episode_achieved[agent, : steps + 1]  # s_0 .. s_T
        if self.strategy == "final":
            step_of, goals = np.arange(steps), np.repeat(achieved[-1:], steps, axis=0)
        else:
            step_of = np.repeat(np.arange(steps), self.her_k)
            future = rng.integers(step_of, steps) + 1  # an achieved goal of s_{t+1} .. s_T
            goals = achieved[future]
        keep = ~np.all(goals == self.goal[agent, slots[0]], axis=-1)  # the episode's real goal
        step_of, goals = step_of[keep], goals[keep]
        if len(step_of) == 0:
            return
        src = slots[step_of]
        next_achieved = achieved[step_of + 1]
        if self.her_success == "equal":
            reward = np.all(next_achieved == goals, axis=-1).astype(np.float32)
        else:
            reward = self.env.compute_reward(next_achieved, goals, None).astype(np.float32)
        obs = self.env.observation_for_goal(self.obs[agent, src], achieved[step_of], goals)
        next_obs = self.env.observation_for_goal(self.next_obs[agent, src], next_achieved, goals)
        terminated = np.maximum(self.terminated[agent, src], reward)
        action = self.action[agent, src]
        agents = np.full(len(src), agent)
        self.insert(HER, agents, obs, goals, action, reward, next_obs, terminated)

    def insert(self, kind: int, agents: np.ndarray, *columns: np.ndarray) -> np.ndarray:
        """Write tuples (``Transitions`` columns, one row per entry of ``agents``, grouped by
        agent) into the next ring slots; reward-1 rows join pool ``kind`` (REAL or HER).
        Returns the slots written."""
        agents = np.asarray(agents, np.int64)
        owners, first, counts = np.unique(agents, return_index=True, return_counts=True)
        order = np.argsort(first)
        slots = self._claim(owners[order], counts[order])
        self._write(agents, slots, *columns, kind)
        return slots

    def _claim(self, agents: np.ndarray, counts: np.ndarray) -> np.ndarray:
        """Reserve the next ``counts[i]`` ring slots of each agent, evicting what they held."""
        if (counts == 1).all():
            slots = self.pos[agents].copy()
        else:
            slots = np.concatenate(
                [(self.pos[a] + np.arange(n)) % self.capacity for a, n in zip(agents, counts)]
            )
        for a in agents[self.size[agents] + counts > self.capacity]:
            self._evict(a, slots[np.repeat(agents, counts) == a])
        self.pos[agents] = (self.pos[agents] + counts) % self.capacity
        self.size[agents] = np.minimum(self.size[agents] + counts, self.capacity)
        self.added[agents] += counts
        return slots

    def _evict(self, agent: int, slots: np.ndarray) -> None:
        for slot in slots[self.pool_of[agent, slots] != NO_POOL]:
            kind = int(self.pool_of[agent, slot])
            at, last = self.pool_at[agent, slot], self.count[kind][agent] - 1
            moved = self.pool[kind][agent, last]
            self.pool[kind][agent, at] = moved
            self.pool_at[agent, moved] = at
            self.count[kind][agent] = last
            self.pool_of[agent, slot] = NO_POOL

    def _write(self, agents, slots, obs, goal, action, reward, next_obs, terminated, kind):
        rows = np.empty((len(slots), self.rows.shape[-1]), np.float32)
        for field, values in zip(Transitions._fields, (obs, goal, action, reward, next_obs, terminated)):
            rows[:, self._columns[field]] = values
        self.rows[agents, slots] = rows
        for a, slot in zip(agents[reward > 0], slots[reward > 0]):
            self.pool[kind][a, self.count[kind][a]] = slot
            self.pool_at[a, slot] = self.count[kind][a]
            self.pool_of[a, slot] = kind
            self.count[kind][a] += 1

    def gather(self, indices: np.ndarray, agents: np.ndarray | None = None) -> Transitions:
        """The tuples at ``indices`` (agents, batch): row i from agent ``agents[i]`` (default:
        every agent in order)."""
        agents = np.arange(self.n_agents) if agents is None else np.asarray(agents)
        flat = (agents[:, None] * self.capacity + indices).ravel()
        rows = np.take(self.rows.reshape(-1, self.rows.shape[-1]), flat, axis=0)
        rows = rows.reshape(*indices.shape, -1)
        batch = Transitions(*(rows[..., self._columns[f]] for f in Transitions._fields))
        return batch._replace(action=batch.action.astype(np.int64))

    @property
    def bytes_per_slot(self) -> int:
        """Memory one slot of one agent takes in all the preallocated arrays."""
        arrays = [self.rows, self.pool_of, self.pool_at, *self.pool.values()]
        return sum(a.itemsize * int(np.prod(a.shape[2:])) for a in arrays)

    def state_dict(self, since: np.ndarray | None = None) -> dict:
        """The memory's contents; with ``since`` (per-agent sizes already saved), only rows
        added after them, which is exact while the ring has never wrapped."""
        wrapped = bool((self.size == self.capacity).any())
        start = np.zeros(self.n_agents, np.int64) if since is None or wrapped else since
        rows = {
            f: [getattr(self, f)[a, start[a] : self.size[a]] for a in range(self.n_agents)]
            for f in (*Transitions._fields, "pool_of")
        }
        state = {
            "start": start,
            "rows": rows,
            "pos": self.pos.copy(),
            "size": self.size.copy(),
            "added": self.added.copy(),
            "episode": [self._episode_start.copy(), self._episode_len.copy(),
                        self._episode_achieved.copy()],
        }
        if wrapped:  # eviction has reordered the pools: save them as they are
            state["pools"] = {POOL_NAMES[k]: [self.pool[k].copy(), self.count[k].copy()] for k in (REAL, HER)}
        return state

    @staticmethod
    def is_incremental(state: dict) -> bool:
        """Whether ``state`` holds only rows added since an earlier state."""
        return bool(np.asarray(state["start"]).any())

    def load_state_dicts(self, states: list[dict]) -> None:
        """Restore from a full state followed by incremental ones, in the order saved."""
        for state in states:
            for f, per_agent in state["rows"].items():
                for a, rows in enumerate(per_agent):
                    getattr(self, f)[a, state["start"][a] : state["start"][a] + len(rows)] = rows
            self.pos[:], self.size[:], self.added[:] = state["pos"], state["size"], state["added"]
        last = states[-1]
        start, length, achieved = last["episode"]
        self._episode_start[:], self._episode_len[:], self._episode_achieved[:] = start, length, achieved
        if "pools" in last:
            for k in (REAL, HER):
                pool, count = last["pools"][POOL_NAMES[k]]
                self.pool[k][:], self.count[k][:] = pool, count
        else:  # never wrapped: each pool lists its slots in the order they were added
            for k in (REAL, HER):
                for a in range(self.n_agents):
                    slots = np.flatnonzero(self.pool_of[a, : self.size[a]] == k)
                    self.pool[k][a, : len(slots)] = slots
                    self.count[k][a] = len(slots)
        for k in (REAL, HER):
            for a in range(self.n_agents):
                slots = self.pool[k][a, : self.count[k][a]]
                self.pool_at[a, slots] = np.arange(len(slots))
