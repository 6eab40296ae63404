"""Goal-env wrappers (docs/design.md, "Goals"): the gymnasium-robotics / Stable-Baselines3 convention.

Each wrapper turns a task's environment into a ``Dict`` observation with keys ``observation``,
``achieved_goal`` and ``desired_goal``, gives a vectorised ``compute_reward`` (1 on success,
else 0) and ``observation_for_goal``, which recomputes any goal-dependent observation feature
for another goal (used by HER relabelling). A task's real goals are a finite set
(``goal_set``): one goal for every task but ``robo-multi``, whose episode draws one of three.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from oymb.envs import robo


class IntDiscrete(spaces.Discrete):
    """``Discrete`` whose membership test of a Python int is a plain range check.

    Gymnasium's builds ``np.iinfo`` on every call (microseconds), and LunarLander and
    MountainCar assert membership on every step; other values get gymnasium's test.
    """

    def __init__(self, space: spaces.Discrete):
        super().__init__(int(space.n), start=int(space.start))
        self._range = range(int(space.start), int(space.start + space.n))

    def contains(self, x: Any) -> bool:
        if type(x) is int:
            return x in self._range
        return super().contains(x)


class GoalEnv(gym.Wrapper):
    """Base of the goal wrappers: subclasses define the goal spaces and the success test."""

    goal_space: spaces.Box
    desired: np.ndarray
    ends_on_success: bool = False
    """Whether meeting the real goal ends the episode (where the base env does not end it)."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.observation_space = spaces.Dict(
            {
                "observation": env.observation_space,
                "achieved_goal": self.goal_space,
                "desired_goal": self.goal_space,
            }
        )
        self.base = env.unwrapped
        """The innermost environment (looked up once: ``unwrapped`` walks the wrappers)."""
        if isinstance(self.base.action_space, spaces.Discrete):
            self.base.action_space = IntDiscrete(self.base.action_space)
        self._read_goal()
        self._many_goals = len(self.goal_set()) > 1

    def _read_goal(self) -> None:
        self.desired = self.real_goal(self.base)
        self.desired.flags.writeable = False
        self._desired = self.desired.tolist()  # Python floats: is_success runs every step

    def real_goal(self, env: gym.Env) -> np.ndarray:
        """The real goal of the running episode, read off the unwrapped environment."""
        raise NotImplementedError

    def goal_set(self) -> np.ndarray:
        """Every real goal the task can give an episode, one row each, in the task table's
        order of its goals (``Task.goals``)."""
        return self.desired[None].copy()

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        """The goal the current state achieves."""
        raise NotImplementedError

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        """Sparse reward, batched over leading axes: 1.0 where the achieved goal meets the goal."""
        raise NotImplementedError

    def is_success(self, achieved_goal: np.ndarray) -> bool:
        """Whether one achieved goal meets the real goal: ``compute_reward``'s fast scalar twin."""
        raise NotImplementedError

    def observation_for_goal(self, obs: np.ndarray, achieved: np.ndarray, goal: np.ndarray):
        """``obs`` with its goal-dependent features recomputed for ``goal`` (batched)."""
        return obs

    def _dict(self, obs: np.ndarray, achieved: np.ndarray) -> dict[str, np.ndarray]:
        return {"observation": obs, "achieved_goal": achieved, "desired_goal": self.desired}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        obs, info = self.env.reset(seed=seed, options=options)
        if self._many_goals:  # the episode's own goal
            self._read_goal()
        return self._dict(obs, self.achieved_goal(obs, False)), info

    def step(self, action):
        obs, _, terminated, truncated, info = self.env.step(action)
        achieved = self.achieved_goal(obs, terminated)
        success = self.is_success(achieved)
        info["is_success"] = success
        terminated = terminated or (success and self.ends_on_success)
        return self._dict(obs, achieved), float(success), terminated, truncated, info


def goal_ids(goals: np.ndarray, goal_set: np.ndarray) -> np.ndarray:
    """The row of ``goal_set`` each goal (batched over leading axes) equals exactly, else -1."""
    same = np.all(np.asarray(goals)[..., None, :] == goal_set, axis=-1)
    return np.where(same.any(axis=-1), same.argmax(axis=-1), -1)


class RoboGoalEnv(GoalEnv):
    """Robo: achieved goal = the agent's cell (row, col); success when it equals the goal cell."""

    goal_space = spaces.Box(0.0, float(max(robo.WALLS.shape) - 1), shape=(2,), dtype=np.float32)

    def real_goal(self, env: gym.Env) -> np.ndarray:
        return env.goal.astype(np.float32)

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        return self.base.cell.astype(np.float32)

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        same = np.all(np.asarray(achieved_goal) == np.asarray(desired_goal), axis=-1)
        return same.astype(np.float32)

    def is_success(self, achieved_goal: np.ndarray) -> bool:
        return achieved_goal.tolist() == self._desired

    def goal_set(self) -> np.ndarray:
        return np.array([robo.GOALS[name] for name in self.base.goal_names], np.float32)

    def observation_for_goal(self, obs: np.ndarray, achieved: np.ndarray, goal: np.ndarray):
        out = np.array(obs, dtype=np.float32, copy=True)
        out[..., 0] = robo.goal_distance(achieved, goal)
        return out


class MountainCarGoalEnv(GoalEnv):
    """MountainCar: achieved goal = [position]; success when position >= the goal position."""

    goal_space = spaces.Box(-1.2, 0.6, shape=(1,), dtype=np.float32)

    def real_goal(self, env: gym.Env) -> np.ndarray:
        return np.array([env.goal_position], dtype=np.float32)

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        return np.array(obs[:1], dtype=np.float32)

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        reached = np.asarray(achieved_goal)[..., 0] >= np.asarray(desired_goal)[..., 0]
        return reached.astype(np.float32)

    def is_success(self, achieved_goal: np.ndarray) -> bool:
        return achieved_goal.item(0) >= self._desired[0]


LANDER_TOLERANCE = 0.2
"""Half-width, in LunarLander's normalised units, of a goal's x and y window (the pad's flags)."""


class LunarLanderGoalEnv(GoalEnv):
    """LunarLander: achieved goal = [x, y, landed]; the real goal is [0, 0, 1], the pad at rest.

    ``landed`` is 1 only on the terminal step of a landing (the lander came to rest without a
    crash, the environment's own +100 outcome), else 0. A goal is met when ``landed`` matches
    and x and y lie within ``LANDER_TOLERANCE`` of the goal's, so the real goal is met exactly
    when the episode ends at rest with |x| <= 0.2 (y at rest on the flat pad is about 0).
    """

    goal_space = spaces.Box(
        np.array([-2.5, -2.5, 0.0], dtype=np.float32),
        np.array([2.5, 2.5, 1.0], dtype=np.float32),
        dtype=np.float32,
    )

    def real_goal(self, env: gym.Env) -> np.ndarray:
        return np.array([0.0, 0.0, 1.0], dtype=np.float32)

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        lander = self.base
        landed = terminated and not lander.game_over and not lander.lander.awake
        return np.array((obs[0], obs[1], landed), dtype=np.float32)

    def compute_reward(self, achieved_goal, desired_goal, info: Any = None) -> np.ndarray:
        a, d = np.asarray(achieved_goal), np.asarray(desired_goal)
        near = np.all(np.abs(a[..., :2] - d[..., :2]) <= LANDER_TOLERANCE, axis=-1)
        return (near & (a[..., 2] == d[..., 2])).astype(np.float32)

    def is_success(self, achieved_goal: np.ndarray) -> bool:
        (x, y, landed), d = achieved_goal.tolist(), self._desired
        return abs(x - d[0]) <= LANDER_TOLERANCE and abs(y - d[1]) <= LANDER_TOLERANCE and landed == d[2]


class LunarLanderTouchdownGoalEnv(LunarLanderGoalEnv):
    """LunarLander, touchdown: achieved goal = [x, y, contact], the real goal [0, 0, 1].

    ``contact`` is 1 while both legs touch the ground (observation entries 6 and 7), so the
    real goal is met on the first step with both legs down within ``LANDER_TOLERANCE`` of the
    pad's centre in x and y; that step ends the episode.
    """

    ends_on_success = True

    def contact(self, obs: np.ndarray) -> bool:
        return obs[6] == 1.0 and obs[7] == 1.0

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        return np.array((obs[0], obs[1], self.contact(obs)), dtype=np.float32)


GENTLE_SPEED = 0.2
"""Speed (norm of observation entries 2 and 3) below which a touchdown counts as gentle."""
GENTLE_ANGLE = 0.2
"""|angle| (observation entry 4) below which a touchdown counts as upright."""


class LunarLanderGentleGoalEnv(LunarLanderTouchdownGoalEnv):
    """LunarLander, gentle touchdown (the paper's "gently lowering a vehicle down to a landing
    pad"): as touchdown, but ``contact`` counts only while the lander is also slow
    (speed < ``GENTLE_SPEED``) and upright (|angle| < ``GENTLE_ANGLE``)."""

    def contact(self, obs: np.ndarray) -> bool:
        slow = math.hypot(obs[2], obs[3]) < GENTLE_SPEED
        return super().contact(obs) and slow and abs(obs[4]) < GENTLE_ANGLE
