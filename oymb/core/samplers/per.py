"""Prioritised experience replay over the HER memory (Schaul et al. 2016, proportional;
docs/design.md, "Prioritised replay"): the variant ``per``.

Each agent's slots carry priorities ``(|TD error| + eps)^alpha`` in a sum tree; a draw picks
slot i with probability P(i) = p_i / sum p and weights it by ``(N P(i))^-beta``, normalised by
the largest weight of its row's prioritised part. New tuples (real and relabelled) enter at the
agent's largest priority so far; beta anneals linearly from ``per_beta`` at the first episode
to 1 at the last. The trees of all agents are one array, searched level by level for every
(agent, batch position) at once: no per-sample Python loop.
"""

from __future__ import annotations

import numpy as np

from oymb.core.buffer import HerReplayMemory
from oymb.core.registry import Option
from oymb.core.sampler import Draw, Sampler


class SumTrees:
    """One binary sum tree per agent over ``capacity`` leaves, all in one float64 array.

    Node 1 is a tree's root and node i has children 2i and 2i + 1; leaf j is node
    ``leaves + j``. Every internal node is recomputed from its two children whenever a leaf
    below it changes, so the sums never drift and a rebuild gives the same numbers.
    """

    def __init__(self, n: int, capacity: int):
        self.leaves = 1 << max(0, (capacity - 1).bit_length())
        self.depth = self.leaves.bit_length() - 1
        self.width = 2 * self.leaves
        self.tree = np.zeros((n, self.width))
        self._flat = self.tree.reshape(-1)

    def total(self, rows: np.ndarray) -> np.ndarray:
        return self._flat[np.asarray(rows) * self.width + 1]

    def covering(self, size: int) -> tuple[int, int]:
        """The leftmost node whose subtree holds leaves 0 .. size - 1, and its height: every
        leaf beyond is 0, so its sum is the root's and a search from it ends where one from the
        root does (adding 0.0 is exact), in fewer levels."""
        height = max(0, (size - 1).bit_length())
        return self.leaves >> height, height

    def get(self, rows: np.ndarray, slots: np.ndarray) -> np.ndarray:
        """The leaves at ``slots`` of ``rows`` (broadcast together)."""
        return self._flat[rows * self.width + self.leaves + slots]

    def set(self, rows: np.ndarray, slots: np.ndarray, values: np.ndarray) -> None:
        """Set leaves (1-D, aligned; a repeated leaf takes its last value) and their ancestors."""
        flat = self._flat
        base = np.asarray(rows, np.int64) * self.width
        node = np.asarray(slots, np.int64) + self.leaves
        flat[base + node] = values
        for _ in range(self.depth):
            node >>= 1
            left = base + 2 * node
            flat[left - node] = flat[left] + flat[left + 1]  # the parent, base + node

    def find(self, rows: np.ndarray, targets: np.ndarray, size: int | None = None) -> np.ndarray:
        """Per row of ``targets`` (rows, batch) in [0, total): the leaf whose prefix-sum span
        holds each target (descending: left when the target is below the left child's sum).
        ``size``: no row has a non-zero leaf at or beyond it (the search starts lower)."""
        start, height = self.covering(size or self.leaves)
        base = (np.asarray(rows, np.int64) * self.width)[:, None]
        node = np.full(targets.shape, start, np.int64)
        targets = targets.copy()
        for _ in range(height):
            node <<= 1
            left_sum = self._flat[base + node]
            right = targets >= left_sum
            targets -= left_sum * right
            node += right
        return node - self.leaves

    def leaf_values(self, n_slots: int) -> np.ndarray:
        return self.tree[:, self.leaves : self.leaves + n_slots].copy()

    def load_leaves(self, values: np.ndarray) -> None:
        """Set the first leaves of every tree to ``values`` (rows, n) and rebuild the sums."""
        self.tree[:] = 0.0
        self.tree[:, self.leaves : self.leaves + values.shape[1]] = values
        start = self.leaves
        while start > 1:
            half = start // 2
            children = self.tree[:, start : 2 * start]
            self.tree[:, half:start] = children[:, 0::2] + children[:, 1::2]
            start = half


PER_OPTIONS = (
    Option("per_alpha", "number", 0.6, "PER's priority exponent: priorities are (|TD error| + eps)^alpha.",
           lambda v: v >= 0, "be >= 0"),
    Option("per_beta", "number", 0.4, "PER's importance-sampling exponent at the first episode, annealed "
           "linearly to 1.", lambda v: 0.0 <= v <= 1.0, "lie in [0, 1]"),
    Option("per_eps", "number", 1e-6, "PER's constant added to |TD error|, > 0.", lambda v: v > 0, "be > 0"),
)
"""The settings of prioritised replay, declared once for every prioritised sampler."""


class PrioritisedSampler(Sampler):
    """Proportional prioritised replay over the whole HER memory (the variant ``per``)."""

    settings = PER_OPTIONS
    prioritised = True

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents)
        n = len(self.agents)
        self.alpha, self.beta0, self.eps = config.per_alpha, config.per_beta, config.per_eps
        self.episodes = config.episodes
        self.trees = SumTrees(n, config.capacity)
        self.max_priority = np.ones(n)
        """Each agent's largest priority so far: new tuples enter at it."""
        self.seen = np.zeros(n, np.int64)
        """How many tuples each agent's memory had written when its tree last took in new ones."""
        self.filled = np.zeros(n, np.int64)
        """Slots of each agent's tree that hold a tuple."""
        self.episode = np.zeros(n, np.int64)

    def beta(self, rows) -> np.ndarray:
        """The importance-sampling exponent of each agent's running episode."""
        progress = np.minimum(1.0, self.episode[rows] / max(1, self.episodes - 1))
        return self.beta0 + (1.0 - self.beta0) * progress

    def _admit(self, memory: HerReplayMemory, agents: np.ndarray, rows) -> None:
        """Give the slots written since the last draw the agent's largest priority (a slot
        overwritten by the ring loses its old priority with its old tuple)."""
        added = memory.added[agents]
        counts = np.minimum(added - self.seen[rows], memory.capacity)
        total = int(counts.sum())
        if total:
            local = np.arange(len(self.agents))[rows]
            owner = np.repeat(local, counts)
            offset = np.arange(total) - np.repeat(np.cumsum(counts) - counts, counts)
            slots = (np.repeat(added - counts, counts) + offset) % memory.capacity
            self.trees.set(owner, slots, self.max_priority[owner])
        self.seen[rows] = added
        self.filled[rows] = memory.size[agents]

    def _prioritised(self, memory, uniforms, agents, rows, part: np.ndarray | None = None):
        """Slots drawn by priority for every position of ``uniforms`` and their importance
        weights, normalised by each row's largest weight over ``part`` (default: all)."""
        local = np.arange(len(self.agents))[rows]
        total = self.trees.total(local)[:, None]
        size = memory.size[agents][:, None]
        slots = self.trees.find(local, uniforms * total, int(size.max()))
        slots = np.minimum(slots, size - 1)  # rounding at the top end never picks an empty leaf
        probability = self.trees.get(local[:, None], slots) / total
        weights = (size * probability) ** -self.beta(rows)[:, None]
        if part is not None:
            weights = np.where(part, weights, 0.0)
        top = weights.max(axis=1, keepdims=True)
        weights /= np.where(top > 0, top, 1.0)  # a row whose batch is all guaranteed has no part
        return slots, weights

    def sample(self, memory, uniforms, agents):
        rows = self.local(agents)
        self._admit(memory, agents, rows)
        slots, weights = self._prioritised(memory, uniforms, agents, rows)
        nothing = np.zeros(len(agents), np.int64)
        return Draw(slots, nothing, nothing, np.full(len(agents), uniforms.shape[1]),
                    weights.astype(np.float32))

    def update_priorities(self, agents, indices, td_errors):
        rows = self.local(agents)
        local = np.repeat(np.arange(len(self.agents))[rows], indices.shape[1])
        priorities = (np.abs(td_errors.astype(np.float64)) + self.eps) ** self.alpha
        self.trees.set(local, indices.reshape(-1), priorities.reshape(-1))
        rows_max = priorities.max(axis=1)  # one row per agent
        self.max_priority[rows] = np.maximum(self.max_priority[rows], rows_max)

    def end_episode(self, agent, episodes_done):
        self.episode[agent - self.first] = episodes_done

    def facts(self, agent):
        return {**super().facts(agent), "beta": float(self.beta(agent - self.first))}

    def state_dict(self):
        return {"leaves": self.trees.leaf_values(int(self.filled.max(initial=0))),
                "max_priority": self.max_priority.copy(), "seen": self.seen.copy(),
                "filled": self.filled.copy(), "episode": self.episode.copy()}

    def load_state_dict(self, state):
        self.trees.load_leaves(np.asarray(state["leaves"], np.float64))
        for name in ("max_priority", "seen", "filled", "episode"):
            getattr(self, name)[:] = state[name]
