"""OYMB for Stable-Baselines3: ``OYMBReplayBuffer``, a drop-in for SB3's ``HerReplayBuffer``
(README.md, "OYMB in Stable-Baselines3"; docs/design.md, "The OYMB box in Stable-Baselines3").

Every ``sample(B)`` holds round(B lambda) successful tuples when the pools have them: real
successes first (stored transitions that met their own desired goal), then relabelled
successes (a stored transition with a goal the strategy may give it and that it meets), and
the rest is sampled exactly as ``HerReplayBuffer`` samples; lambda moves by ``delta`` after
each finished episode, clipped at ``lam_limit``. With ``lam=0`` it is ``HerReplayBuffer``.
The pools are kept incrementally (``PrefixSums``), so ``sample`` does not scan the buffer; with
``real_split="per-goal"`` the real share is split equally across the desired goals that have
real successes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from oymb.core.box import LambdaState, guaranteed, split
from oymb.core.schedules import MultiplicativeSchedule

PAIR_CHUNK = 4096
"""Goal pairs handed to ``compute_reward`` at once when counting an episode's relabelled
successes (bounds the memory for image goals)."""

BLOCK = 32
"""Flat indices per block of ``PrefixSums``: a draw reads one block's weights; a refresh moves
the sums of the blocks after the changed ones (a few tens of thousands at 1M slots)."""

VALID, REAL, RELABELLED = range(3)
"""The pools' columns in ``PrefixSums``: drawable transitions (SB3's ``ep_length > 0``), real
successes among them, and their counts of relabelled successes."""

REAL_SPLITS = ("pooled", "per-goal")


@dataclass(frozen=True)
class Composition:
    """One minibatch's make-up, in its order: real successes, relabelled successes, the rest."""

    real: int
    relabelled: int
    rest: int
    real_per_goal: tuple[int, ...] = ()
    """With ``real_split="per-goal"``: the real part's count for each goal, in the buffer's goal
    order (``OYMBReplayBuffer.goals``); empty with the pooled draw."""


def box(batch_size: int, lam: float, real_pool: int, relabelled_pool: int) -> Composition:
    """The minibatch's make-up by the paper's box (``oymb.core.box.guaranteed``, the rule the
    lockstep samplers use)."""
    return Composition(*guaranteed(lam, batch_size, real_pool, relabelled_pool))


Weights = Callable[[np.ndarray, Sequence[int]], np.ndarray]
"""``weights(flat, columns)``: the leaves' weights at the indices ``flat`` (any shape), one
column per entry of ``columns`` in the last axis, as int64."""


class PrefixSums:
    """Running sums of non-negative integer weights over the flat indices ``0..size-1``, in a
    few columns, kept per block of BLOCK indices: ``select`` finds the index at a prefix
    position with one binary search over the blocks and one block's weights, without a scan;
    a refresh rereads the changed blocks and moves the sums after them. The leaves' weights are
    not stored: each call reads them through its ``weights``."""

    def __init__(self, size: int, n_columns: int):
        self.size = size
        self.cumulative = np.zeros((n_columns, -(-size // BLOCK)), np.int64)
        """Per column, the sum of the weights up to the end of each block."""

    def totals(self) -> np.ndarray:
        """Each column's sum over all leaves."""
        return self.cumulative[:, -1]

    def _leaves(self, blocks: np.ndarray, weights: Weights, columns: Sequence[int]) -> np.ndarray:
        """The weights of the leaves of ``blocks``: one row of BLOCK per block, zero past the end."""
        leaves = blocks[:, None] * BLOCK + np.arange(BLOCK)
        inside = leaves < self.size
        return weights(np.minimum(leaves, self.size - 1), columns) * inside[..., None]

    def refresh(self, flat: np.ndarray, weights: Weights) -> None:
        """Recompute the sums over the leaves ``flat`` from their weights now."""
        blocks = np.unique(np.asarray(flat, np.int64) // BLOCK)
        totals = self._leaves(blocks, weights, range(len(self.cumulative))).sum(axis=1).T
        before = np.where(blocks > 0, self.cumulative[:, np.maximum(blocks - 1, 0)], 0)
        running = np.cumsum(totals - (self.cumulative[:, blocks] - before), axis=1)
        # each changed block's change moves every sum from that block on
        spans = np.diff(np.append(blocks, self.cumulative.shape[1]))
        self.cumulative[:, blocks[0]:] += np.repeat(running, spans, axis=1)

    def select(self, column: int, targets: np.ndarray, weights: Weights) -> np.ndarray:
        """For each target x in [0, total): the leaf i whose weights before it sum to at most x
        and through it to more than x, that is ``np.searchsorted(np.cumsum(w), x, "right")``
        over the leaves of nonzero weight w, with the same comparisons (int64 sums against x)."""
        cumulative = self.cumulative[column]
        blocks = np.searchsorted(cumulative, targets, "right")
        before = np.where(blocks > 0, cumulative[np.maximum(blocks - 1, 0)], 0)
        within = before[:, None] + np.cumsum(self._leaves(blocks, weights, [column])[..., 0], axis=1)
        return blocks * BLOCK + (within <= targets[:, None]).sum(axis=1)


class OYMBReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` whose minibatches hold a controlled share of successful tuples.

    Takes every argument of ``HerReplayBuffer`` with the same defaults and meaning, plus the
    paper's schedule: ``lam`` (the share of successful tuples; 0 gives ``HerReplayBuffer``),
    ``delta`` (lambda's multiplicative change after each finished episode) and ``lam_limit``
    (its floor when delta < 1, its cap when delta > 1; default ``lam``).

    A tuple is a success when its reward equals the reward for reaching its goal exactly,
    ``compute_reward(goal, goal, info)``: so 0/1 rewards and -1/0 rewards (``BitFlippingEnv``,
    gymnasium-robotics) both work. A stored transition whose info has ``is_success`` uses that.

    ``real_split`` says how the real share is drawn: ``"pooled"`` (default) uniformly from all
    real successes; ``"per-goal"`` split equally across the desired goals that have real
    successes in the pool (goals told apart by exact equality, numbered in order of their
    first real success; a remainder goes one each to the first goals in that order), each
    goal's share drawn uniformly from its own real successes. For goal envs whose desired
    goals come from a finite set.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.Space,
        env: VecEnv,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        n_sampled_goal: int = 4,
        goal_selection_strategy: GoalSelectionStrategy | str = "future",
        copy_info_dict: bool = False,
        lam: float = 0.25,
        delta: float = 1.0,
        lam_limit: float | None = None,
        real_split: str = "pooled",
    ):
        if real_split not in REAL_SPLITS:
            accepted = ", ".join(map(repr, REAL_SPLITS))
            raise ValueError(f"real_split must be one of {accepted}, got {real_split!r}")
        super().__init__(
            buffer_size, observation_space, action_space, env, device=device, n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination, n_sampled_goal=n_sampled_goal,
            goal_selection_strategy=goal_selection_strategy, copy_info_dict=copy_info_dict,
        )
        self.share = LambdaState(MultiplicativeSchedule(lam, delta, lam if lam_limit is None else lam_limit))
        self.episodes_done = 0
        """Finished episodes, over all environments."""
        self.real_success = np.zeros((self.buffer_size, self.n_envs), dtype=bool)
        """Whether each stored transition met its own desired goal."""
        self.relabel_successes = np.zeros((self.buffer_size, self.n_envs), dtype=np.int64)
        """How many of the goals the strategy may give each stored transition it meets (set when
        its episode ends; for ``final`` 0 or 1)."""
        self.last_composition = Composition(0, 0, 0)
        """The make-up of the last ``sample``."""
        self.last_indices: dict[str, tuple[np.ndarray, ...]] = {}
        """The (slot, env) indices of the last sample's real and relabelled successes, and the
        slot whose achieved goal each relabelled one was given."""
        self.real_split = real_split
        self.goals: list[np.ndarray] = []
        """With ``real_split="per-goal"``: the desired goals of real successes, in order of the
        first real success of each (the goal order of ``Composition.real_per_goal``)."""
        self._goal_ids: dict[bytes, int] = {}
        self.goal_of = np.full((self.buffer_size, self.n_envs) if real_split == "per-goal" else (0, 0), -1)
        """With ``real_split="per-goal"``: each stored real success's goal number, else -1."""
        self._goal_pools: list[np.ndarray] = []
        """Per goal, the flat (slot, env) indices of its drawable real successes, ascending."""
        self._sums = PrefixSums(self.buffer_size * self.n_envs, 3)
        """The pools (columns VALID, REAL, RELABELLED) over flat (slot, env) indices, kept as
        SB3's bookkeeping changes: at an episode's end and when an add overwrites one."""

    def __setstate__(self, state: dict[str, Any]) -> None:
        super().__setstate__(state)
        if "_sums" not in state:  # pickled before the pools were kept: build them once
            self.__dict__.update(real_split="pooled", goals=[], _goal_ids={}, goal_of=np.full((0, 0), -1),
                                 _goal_pools=[], _sums=PrefixSums(self.buffer_size * self.n_envs, 3))
            self._refresh(np.arange(self.buffer_size * self.n_envs))
        if "share" not in state:  # pickled when lambda was kept beside its schedule
            self.share = LambdaState(state["schedule"])
            self.share.lam[0] = state["lam"]
            self.__dict__.pop("schedule")
            self.__dict__.pop("lam")

    # ---- storing -------------------------------------------------------------------------

    def add(  # type: ignore[override]
        self,
        obs: dict[str, np.ndarray],
        next_obs: dict[str, np.ndarray],
        action: np.ndarray,
        reward: np.ndarray,
        done: np.ndarray,
        infos: list[dict[str, Any]],
    ) -> None:
        overwritten = self._overwritten()
        self._leave_goal_pools(overwritten)
        met = self._met_own_goal(next_obs, reward, infos)
        self.real_success[self.pos] = met
        if self.real_split == "per-goal":
            goals = zip(next_obs["desired_goal"], met, strict=True)
            self.goal_of[self.pos] = [self._goal_id(goal) if reached else -1 for goal, reached in goals]
        super().add(obs, next_obs, action, reward, done, infos)
        self._refresh(overwritten)
        for _ in range(int(np.sum(done))):
            self.episodes_done += 1
            self.share.end_episode(0, self.episodes_done)

    def _overwritten(self) -> np.ndarray:
        """The flat indices whose episodes ``HerReplayBuffer.add`` is about to drop (its
        arithmetic: from ``pos`` to the end of the stored episode there, per env)."""
        flat = []
        for env_idx in range(self.n_envs):
            length = self.ep_length[self.pos, env_idx]
            if length > 0:
                slots = np.arange(self.pos, self.ep_start[self.pos, env_idx] + length) % self.buffer_size
                flat.append(slots * self.n_envs + env_idx)
        return np.concatenate(flat) if flat else np.zeros(0, np.int64)

    def _leaf_weights(self, flat: np.ndarray, columns: Sequence[int]) -> np.ndarray:
        """The pools' weights (``PrefixSums`` leaves) at flat (slot, env) indices, from the
        buffer's own arrays."""
        valid = self.ep_length.reshape(-1)[flat] > 0
        by_column = {
            VALID: lambda: valid,
            REAL: lambda: self.real_success.reshape(-1)[flat] & valid,
            RELABELLED: lambda: self.relabel_successes.reshape(-1)[flat] * valid,
        }
        return np.stack([by_column[c]() for c in columns], axis=-1).astype(np.int64)

    def _refresh(self, flat: np.ndarray) -> None:
        """Bring the pools up to date at the flat indices ``flat`` (after SB3 changed them)."""
        if len(flat) == 0:
            return
        self._sums.refresh(flat, self._leaf_weights)
        if self.real_split == "per-goal":
            flat = np.unique(flat)
            joins = flat[self._leaf_weights(flat, [REAL])[:, 0] > 0]
            for goal in np.unique(self.goal_of.reshape(-1)[joins]):
                pool = self._goal_pools[goal]
                new = np.setdiff1d(joins[self.goal_of.reshape(-1)[joins] == goal], pool)
                self._goal_pools[goal] = np.insert(pool, np.searchsorted(pool, new), new)

    def _leave_goal_pools(self, flat: np.ndarray) -> None:
        """Take the flat indices ``flat`` out of their goals' pools (before they are overwritten)."""
        if self.real_split != "per-goal" or len(flat) == 0:
            return
        goals = self.goal_of.reshape(-1)[flat]
        for goal in np.unique(goals[goals >= 0]):
            pool = self._goal_pools[goal]
            self._goal_pools[goal] = pool[~np.isin(pool, flat[goals == goal])]

    def _goal_id(self, goal: np.ndarray) -> int:
        """The number of the desired goal ``goal`` (exact equality; a new goal gets the next)."""
        key = (np.asarray(goal) + 0).tobytes()  # + 0 makes -0.0 the same goal as 0.0
        if key not in self._goal_ids:
            self._goal_ids[key] = len(self.goals)
            self.goals.append(np.array(goal))
            self._goal_pools.append(np.zeros(0, np.int64))
        return self._goal_ids[key]

    def _met_own_goal(self, next_obs: dict[str, np.ndarray], reward: np.ndarray,
                      infos: list[dict[str, Any]]) -> np.ndarray:
        if all("is_success" in info for info in infos):
            return np.array([bool(info["is_success"]) for info in infos])
        goal = np.asarray(next_obs["desired_goal"]).reshape(self.n_envs, *self.obs_shape["desired_goal"])
        return np.asarray(reward).reshape(-1) == self._goal_reward(goal, goal, list(infos))

    def _compute_episode_length(self, env_idx: int) -> None:
        start, end = int(self._current_ep_start[env_idx]), int(self.pos)
        if end < start:
            end += self.buffer_size
        super()._compute_episode_length(env_idx)
        episode = np.arange(start, end) % self.buffer_size
        self.relabel_successes[episode, env_idx] = self._count_relabel_successes(episode, env_idx)
        self._refresh(episode * self.n_envs + env_idx)

    def _count_relabel_successes(self, episode: np.ndarray, env_idx: int) -> np.ndarray:
        """Per transition of ``episode`` (its slots, in order), how many of its candidate goals
        it meets."""
        length = len(episode)
        first, goal_at = self._candidate_goals(np.full(length, length), np.arange(length))
        counts = np.zeros(length, np.int64)
        for lo in range(0, len(first), PAIR_CHUNK):
            t, j = first[lo : lo + PAIR_CHUNK], goal_at[lo : lo + PAIR_CHUNK]
            met = self._meets(episode[t], episode[j], np.full(len(t), env_idx))
            counts += np.bincount(t[met], minlength=length)
        return counts

    def _candidate_goals(self, lengths: np.ndarray, positions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For transitions at ``positions`` of episodes of ``lengths``: (which transition, which
        position's achieved goal) for every goal the strategy may give it, transition by
        transition and goal positions ascending."""
        if self.goal_selection_strategy == GoalSelectionStrategy.FINAL:
            return np.arange(len(positions)), lengths - 1
        lows = positions if self.goal_selection_strategy == GoalSelectionStrategy.FUTURE else 0 * positions
        sizes = lengths - lows
        owner = np.repeat(np.arange(len(positions)), sizes)
        offsets = np.arange(sizes.sum()) - np.repeat(np.cumsum(sizes) - sizes, sizes)
        return owner, lows[owner] + offsets

    def _meets(self, slots: np.ndarray, goal_slots: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """Whether the transitions in ``slots`` meet the achieved goals stored in ``goal_slots``."""
        achieved = self.next_observations["achieved_goal"][slots, envs]
        goals = self.next_observations["achieved_goal"][goal_slots, envs]
        infos = self._infos(slots, envs)
        return self._goal_reward(achieved, goals, infos) == self._goal_reward(goals, goals, infos)

    def _infos(self, slots: np.ndarray, envs: np.ndarray) -> list[dict[str, Any]]:
        if self.copy_info_dict:
            return list(self.infos[slots, envs])
        return [{} for _ in range(len(slots))]

    def _goal_reward(self, achieved: np.ndarray, desired: np.ndarray, infos: list[dict]) -> np.ndarray:
        assert self.env is not None, "OYMBReplayBuffer needs its VecEnv (set_env) to compute rewards"
        reward = self.env.env_method("compute_reward", achieved, desired, infos, indices=[0])[0]
        return np.asarray(reward, dtype=np.float32).reshape(-1)

    # ---- sampling ------------------------------------------------------------------------

    @property
    def lam(self) -> float:
        """Today's share of successful tuples per minibatch (set it to move the share by hand)."""
        return float(self.share.lam[0])

    @lam.setter
    def lam(self, value: float) -> None:
        self.share.lam[0] = value

    def pool_sizes(self) -> tuple[int, int]:
        """(real successes, relabelled successes) that may be sampled; a relabelled success
        counts once per goal."""
        _, real, relabelled = (int(total) for total in self._sums.totals())
        return real, relabelled

    def goal_pool_sizes(self) -> tuple[int, ...]:
        """With ``real_split="per-goal"``: the real successes that may be sampled, per goal (in
        the order of ``goals``)."""
        return tuple(len(pool) for pool in self._goal_pools)

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        """The box's real and relabelled successes, then the rest as ``HerReplayBuffer`` samples it
        (the same random calls in the same order); the stored transitions of the real part and of
        the rest's unrelabelled part are gathered in one pass."""
        real_pool, relabelled_pool = self.pool_sizes()
        counts = box(batch_size, self.lam, real_pool, relabelled_pool)
        shape = self.ep_length.shape
        self.last_indices = {}
        real = np.zeros(0, np.int64)
        if self.real_split == "per-goal":
            real, per_goal = self._draw_real_per_goal(counts.real)
            counts = replace(counts, real_per_goal=per_goal)
        elif counts.real:
            picks = np.random.randint(0, real_pool, size=counts.real)  # as np.random.choice draws
            real = self._sums.select(REAL, picks, self._leaf_weights)
        if counts.real:
            self.last_indices["real"] = np.unravel_index(real, shape)
        relabelled = None
        if counts.relabelled:
            targets = np.random.random(counts.relabelled) * relabelled_pool
            slots, envs = np.unravel_index(self._sums.select(RELABELLED, targets, self._leaf_weights), shape)
            goal_slots = self._successful_goal_slots(slots, envs)
            self.last_indices["relabelled"] = relabelled = (slots, envs, goal_slots)
        stored, virtual, gathered = real, None, None
        if counts.rest:  # HerReplayBuffer.sample's draw: its stored part after its relabelled one
            rest = self._valid_sample(counts.rest)
            n_virtual = int(self.her_ratio * counts.rest)
            stored, virtual = np.concatenate([real, rest[n_virtual:]]), rest[:n_virtual]
        parts = []
        if len(stored):
            gathered = self._get_real_samples(*np.unravel_index(stored, shape), env)
            parts.append(take(gathered, slice(0, counts.real)))
        if relabelled is not None:
            parts.append(self._get_relabelled_samples(*relabelled, env))
        if counts.rest:
            virtual_part = self._get_virtual_samples(*np.unravel_index(virtual, shape), env)
            parts += [take(gathered, slice(counts.real, None)), virtual_part]
        self.last_composition = counts
        return concatenate([p for p in parts if p is not None])

    def _draw_real_per_goal(self, n_real: int) -> tuple[np.ndarray, tuple[int, ...]]:
        """``n_real`` real successes split (``oymb.core.box.split``) across the goals that have any,
        in goal order, each goal's share drawn uniformly from its own: the flat indices, goal after
        goal, and each goal's count."""
        sizes = self.goal_pool_sizes()
        active = [goal for goal, size in enumerate(sizes) if size]
        shares = [0] * len(sizes)
        for goal, share in zip(active, split(n_real, len(active)) if n_real else ()):
            shares[goal] = share
        flat = [self._goal_pools[goal][np.random.randint(0, sizes[goal], size=share)]
                for goal, share in enumerate(shares) if share]
        return (np.concatenate(flat) if flat else np.zeros(0, np.int64)), tuple(shares)

    def _valid_sample(self, batch_size: int) -> np.ndarray:
        """``HerReplayBuffer.sample``'s draw of flat (slot, env) indices, the same random call,
        from the kept pool of valid transitions instead of a scan of ``ep_length``."""
        n_valid = int(self._sums.totals()[VALID])
        if not n_valid:
            raise RuntimeError(
                "Unable to sample before the end of the first episode. We recommend choosing a value "
                "for learning_starts that is greater than the maximum number of timesteps in the environment."
            )
        return self._sums.select(VALID, np.random.randint(0, n_valid, size=batch_size), self._leaf_weights)

    def _successful_goal_slots(self, slots: np.ndarray, envs: np.ndarray) -> np.ndarray:
        """For each transition, one goal it meets among its candidates, uniformly."""
        starts, lengths = self.ep_start[slots, envs], self.ep_length[slots, envs]
        positions = (slots - starts) % self.buffer_size
        owner, goal_at = self._candidate_goals(lengths, positions)
        goal_slots = (starts[owner] + goal_at) % self.buffer_size
        met = self._meets(slots[owner], goal_slots, envs[owner])
        owner, goal_slots = owner[met], goal_slots[met]
        n_met = np.bincount(owner, minlength=len(slots))
        first = np.cumsum(n_met) - n_met
        return goal_slots[first + np.floor(np.random.random(len(slots)) * n_met).astype(np.int64)]

    def _get_virtual_samples(self, batch_indices: np.ndarray, env_indices: np.ndarray,
                             env: VecNormalize | None = None) -> DictReplayBufferSamples:
        """``HerReplayBuffer``'s relabelling; an empty part asks the environment nothing (a rest of
        one tuple has no relabelled part, and some envs' ``compute_reward`` fails on no goals)."""
        if len(batch_indices) == 0:
            return self._get_real_samples(batch_indices, env_indices, env)
        return super()._get_virtual_samples(batch_indices, env_indices, env)

    def _get_relabelled_samples(self, slots: np.ndarray, envs: np.ndarray, goal_slots: np.ndarray,
                                env: VecNormalize | None) -> DictReplayBufferSamples:
        """The transitions in ``slots`` with the achieved goals of ``goal_slots`` as their goals
        and the rewards the environment gives for them (as ``HerReplayBuffer`` relabels)."""
        obs = {key: o[slots, envs] for key, o in self.observations.items()}
        next_obs = {key: o[slots, envs] for key, o in self.next_observations.items()}
        goals = self.next_observations["achieved_goal"][goal_slots, envs]
        obs["desired_goal"] = next_obs["desired_goal"] = goals
        rewards = self._goal_reward(next_obs["achieved_goal"], goals, self._infos(slots, envs))
        obs, next_obs = self._normalize_obs(obs, env), self._normalize_obs(next_obs, env)
        return DictReplayBufferSamples(
            observations={key: self.to_torch(o) for key, o in obs.items()},
            actions=self.to_torch(self.actions[slots, envs]),
            next_observations={key: self.to_torch(o) for key, o in next_obs.items()},
            dones=self.to_torch(self.dones[slots, envs] * (1 - self.timeouts[slots, envs])).reshape(-1, 1),
            rewards=self.to_torch(self._normalize_reward(rewards.reshape(-1, 1), env)),
        )


def take(samples: DictReplayBufferSamples, rows: slice) -> DictReplayBufferSamples | None:
    """The rows ``rows`` of ``samples`` (None when there are none)."""
    if len(samples.actions[rows]) == 0:
        return None
    return DictReplayBufferSamples(
        observations={key: o[rows] for key, o in samples.observations.items()},
        actions=samples.actions[rows],
        next_observations={key: o[rows] for key, o in samples.next_observations.items()},
        dones=samples.dones[rows],
        rewards=samples.rewards[rows],
    )


def concatenate(parts: list[DictReplayBufferSamples]) -> DictReplayBufferSamples:
    """The minibatches in ``parts``, one after the other."""
    if len(parts) == 1:
        return parts[0]
    return DictReplayBufferSamples(
        observations={key: th.cat([p.observations[key] for p in parts]) for key in parts[0].observations},
        actions=th.cat([p.actions for p in parts]),
        next_observations={key: th.cat([p.next_observations[key] for p in parts])
                           for key in parts[0].next_observations},
        dones=th.cat([p.dones for p in parts]),
        rewards=th.cat([p.rewards for p in parts]),
    )
