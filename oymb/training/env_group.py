"""The agents' environments: stepped together, restarted and replayed (for a resume).

Every environment keeps its own random stream (seeded once), so the order in which they
are stepped or restarted changes no number.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from oymb.envs.tasks import get_task, make_goal_env


class EnvRandom(np.random.Generator):
    """``np.random.default_rng(seed)``'s stream, with a faster scalar ``uniform``.

    LunarLander draws two scalar uniforms per step, and numpy's argument handling costs more
    than the draw. ``low + (high - low) * random()`` is numpy's own formula on the same
    double, so every number is the same; any other call (and any bounds numpy refuses) goes
    to numpy.
    """

    def __init__(self, seed: int):
        super().__init__(np.random.PCG64(seed))

    def uniform(self, low=0.0, high=1.0, size=None):
        if size is None and type(low) is float and type(high) is float:
            span = high - low
            if 0.0 <= span < math.inf:
                return low + span * self.random()
        return super().uniform(low, high, size)


class Stepped(NamedTuple):
    """The outcome of one step of several environments, row i for the i-th one stepped."""

    obs: np.ndarray
    achieved: np.ndarray
    reward: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray
    restarted: dict[int, tuple]
    """Row -> (first observation, first achieved goal, desired goal, random state before the
    reset) of the episode that began after that row's episode ended."""


class EnvGroup:
    """Environments of some agents, seeded one each and stepped in this process.

    Each environment's random state at the start of its running episode and the actions
    taken since are kept, so :meth:`load_state_dict` can put it back exactly where it was
    (Box2D's state cannot be saved, only replayed).
    """

    def __init__(self, task: str, seeds: list[int]):
        self.envs = [make_goal_env(task) for _ in seeds]
        for env, seed in zip(self.envs, seeds):
            env.unwrapped.np_random = EnvRandom(seed)
        n = len(seeds)
        self.env_states: list[dict] = [{} for _ in range(n)]
        """Each env's random state before the reset that began its running episode."""
        self.steps = np.zeros(n, np.int64)
        """Steps of each env's running episode."""
        self.actions = np.zeros((n, get_task(task).episode_length), np.int16)
        """The actions of each env's running episode."""
        self.running = np.zeros(n, bool)
        """Whether each env has an episode in progress (False once its last one ended)."""

    def restart(self, i: int) -> tuple:
        """Begin env i's next episode: (observation, achieved goal, desired goal, random state
        before it)."""
        state = self.envs[i].unwrapped.np_random.bit_generator.state
        obs, _ = self.envs[i].reset()
        self.env_states[i], self.steps[i], self.running[i] = state, 0, True
        return obs["observation"], obs["achieved_goal"], obs["desired_goal"], state

    def step(self, rows: np.ndarray, actions: np.ndarray, restart: np.ndarray) -> Stepped:
        """Step envs ``rows``; an env whose episode ends restarts if ``restart`` says so."""
        self.actions[rows, self.steps[rows]] = actions
        self.steps[rows] += 1
        obs, achieved, reward, terminated, truncated = [], [], [], [], []
        restarted = {}
        for j, (i, action, again) in enumerate(zip(rows.tolist(), actions.tolist(), restart.tolist())):
            o, r, term, trunc, _ = self.envs[i].step(action)
            obs.append(o["observation"])
            achieved.append(o["achieved_goal"])
            reward.append(r)
            terminated.append(term)
            truncated.append(trunc)
            if (term or trunc) and again:
                restarted[j] = self.restart(i)
            elif term or trunc:
                self.running[i] = False
        return Stepped(
            np.stack(obs), np.stack(achieved), np.array(reward, np.float32),
            np.array(terminated), np.array(truncated), restarted,
        )

    def state_dict(self) -> dict:
        return {
            "env_states": list(self.env_states), "steps": self.steps.copy(),
            "actions": self.actions.copy(), "running": self.running.copy(),
        }

    def load_state_dict(self, state: dict) -> dict[int, np.ndarray]:
        """Put every running env back where it was (reset from its saved random state, then
        replay its actions); returns env -> its observation now."""
        self.env_states = list(state["env_states"])
        self.steps[:], self.actions[:], self.running[:] = state["steps"], state["actions"], state["running"]
        replayed = {}
        for i in np.flatnonzero(self.running).tolist():
            env = self.envs[i]
            env.unwrapped.np_random.bit_generator.state = self.env_states[i]
            obs, _ = env.reset()
            for action in self.actions[i, : self.steps[i]].tolist():
                obs, *_ = env.step(action)
            replayed[i] = obs["observation"]
        return replayed

    def close(self) -> None:
        for env in self.envs:
            env.close()
