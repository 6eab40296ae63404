"""OYMB for Stable-Baselines3: ``OYMBReplayBuffer``, a drop-in for SB3's ``HerReplayBuffer``
(README.md, "OYMB in Stable-Baselines3"; docs/design.md, "The OYMB box in Stable-Baselines3").

Every ``sample(B)`` holds round(B lambda) successful tuples when the pools have them: real
successes first (stored transitions that met their own desired goal), then relabelled
successes (a stored transition with a goal the strategy may give it and that it meets), and
the rest is sampled exactly as ``HerReplayBuffer`` samples; lambda moves by ``delta`` after
each finished episode, clipped at ``lam_limit``. With ``lam=0`` it is ``HerReplayBuffer``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.type_aliases import DictReplayBufferSamples
from stable_baselines3.common.vec_env import VecEnv, VecNormalize
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy
from stable_baselines3.her.her_replay_buffer import HerReplayBuffer

from oymb.schedules import MultiplicativeSchedule

PAIR_CHUNK = 4096
"""Goal pairs handed to ``compute_reward`` at once when counting an episode's relabelled
successes (bounds the memory for image goals)."""


@dataclass(frozen=True)
class Composition:
    """One minibatch's make-up, in its order: real successes, relabelled successes, the rest."""

    real: int
    relabelled: int
    rest: int


def box(batch_size: int, lam: float, real_pool: int, relabelled_pool: int) -> Composition:
    """The paper's box: n = round(B lambda), n_real = min(n, real pool), n_relabelled = n - n_real.

    Rule for short pools: both pools are drawn from with replacement, so a short pool is
    reused; an empty relabelled pool hands its share to the rest (as ``oymb.sampler`` does).
    """
    n = int(np.rint(batch_size * lam))
    real = min(n, real_pool)
    relabelled = n - real if relabelled_pool > 0 else 0
    return Composition(real, relabelled, batch_size - real - relabelled)


class OYMBReplayBuffer(HerReplayBuffer):
    """``HerReplayBuffer`` whose minibatches hold a controlled share of successful tuples.

    Takes every argument of ``HerReplayBuffer`` with the same defaults and meaning, plus the
    paper's schedule: ``lam`` (the share of successful tuples; 0 gives ``HerReplayBuffer``),
    ``delta`` (lambda's multiplicative change after each finished episode) and ``lam_limit``
    (its floor when delta < 1, its cap when delta > 1; default ``lam``).

    A tuple is a success when its reward equals the reward for reaching its goal exactly,
    ``compute_reward(goal, goal, info)``: so 0/1 rewards and -1/0 rewards (``BitFlippingEnv``,
    gymnasium-robotics) both work. A stored transition whose info has ``is_success`` uses that.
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
    ):
        super().__init__(
            buffer_size, observation_space, action_space, env, device=device, n_envs=n_envs,
            optimize_memory_usage=optimize_memory_usage,
            handle_timeout_termination=handle_timeout_termination, n_sampled_goal=n_sampled_goal,
            goal_selection_strategy=goal_selection_strategy, copy_info_dict=copy_info_dict,
        )
        self.schedule = MultiplicativeSchedule(lam, delta, lam if lam_limit is None else lam_limit)
        self.lam = float(self.schedule.initial())
        """Today's share of successful tuples per minibatch."""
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
        self.real_success[self.pos] = self._met_own_goal(next_obs, reward, infos)
        super().add(obs, next_obs, action, reward, done, infos)
        for _ in range(int(np.sum(done))):
            self.episodes_done += 1
            self.lam = float(self.schedule.next(np.array([self.lam]), np.array([self.episodes_done]))[0])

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

    def _pools(self) -> tuple[np.ndarray, np.ndarray]:
        """Flat (slot, env) indices of the real successes, and each slot's count of relabelled
        successes, among the transitions that may be sampled: those of finished episodes not
        yet overwritten."""
        valid = self.ep_length > 0
        return np.flatnonzero(self.real_success & valid), (self.relabel_successes * valid).reshape(-1)

    def pool_sizes(self) -> tuple[int, int]:
        """(real successes, relabelled successes) that may be sampled; a relabelled success
        counts once per goal."""
        real_pool, weights = self._pools()
        return len(real_pool), int(weights.sum())

    def sample(self, batch_size: int, env: VecNormalize | None = None) -> DictReplayBufferSamples:  # type: ignore[override]
        real_pool, weights = self._pools()
        relabelled_pool = np.flatnonzero(weights)
        counts = box(batch_size, self.lam, len(real_pool), int(weights.sum()))
        shape = self.ep_length.shape
        parts, self.last_indices = [], {}
        if counts.real:
            slots, envs = np.unravel_index(np.random.choice(real_pool, counts.real), shape)
            self.last_indices["real"] = (slots, envs)
            parts.append(self._get_real_samples(slots, envs, env))
        if counts.relabelled:
            cumulative = np.cumsum(weights[relabelled_pool])
            picks = np.searchsorted(cumulative, np.random.random(counts.relabelled) * cumulative[-1], "right")
            slots, envs = np.unravel_index(relabelled_pool[picks], shape)
            goal_slots = self._successful_goal_slots(slots, envs)
            self.last_indices["relabelled"] = (slots, envs, goal_slots)
            parts.append(self._get_relabelled_samples(slots, envs, goal_slots, env))
        if counts.rest:
            parts.append(super().sample(counts.rest, env))
        self.last_composition = counts
        return concatenate(parts)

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
