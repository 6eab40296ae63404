"""BitFlipping as a lockstep task: Stable-Baselines3's ``BitFlippingEnv`` (discrete, as the SB3
BitFlipping cells run it) in this project's goal-env form, so the paper's DQN and SB3's DQN can
run the same task (docs/design.md, "Tasks").

As in SB3: the state is ``n_bits`` bits drawn uniformly at reset, an action flips one bit, the
goal is every bit at 1 and the episode ends when it is met or after ``n_bits`` steps. Unlike it:
the reward is the project's sparse 0/1 (SB3's is -1/0), a constant shift of every value.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from oymb.envs.goal_envs import GoalEnv


class BitFlipEnv(gym.Env):
    """The bits; reward and termination come from the goal wrapper."""

    metadata = {"render_modes": []}

    def __init__(self, n_bits: int = 8, render_mode: str | None = None):
        if render_mode is not None:
            raise ValueError(f"BitFlipEnv renders nothing; got render_mode={render_mode!r}")
        self.n_bits = n_bits
        self.observation_space = spaces.Box(0.0, 1.0, (n_bits,), np.float32)
        self.action_space = spaces.Discrete(n_bits)
        self.state = np.zeros(n_bits, np.float32)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        self.state = self.np_random.integers(0, 2, self.n_bits).astype(np.float32)
        return self.state.copy(), {}

    def step(self, action):
        self.state[int(action)] = 1.0 - self.state[int(action)]
        return self.state.copy(), 0.0, False, False, {}


class BitFlipGoalEnv(GoalEnv):
    """Goal: every bit at 1; the achieved goal is the state; meeting the goal ends the episode."""

    ends_on_success = True

    def __init__(self, env: gym.Env):
        n = env.unwrapped.n_bits
        self.goal_space = spaces.Box(0.0, 1.0, (n,), np.float32)
        super().__init__(env)

    def real_goal(self, env: gym.Env) -> np.ndarray:
        return np.ones(env.n_bits, np.float32)

    def achieved_goal(self, obs: np.ndarray, terminated: bool) -> np.ndarray:
        return np.asarray(obs, np.float32).copy()

    def compute_reward(self, achieved_goal, desired_goal, info=None) -> np.ndarray:
        return np.all(np.asarray(achieved_goal) == np.asarray(desired_goal), axis=-1).astype(np.float32)

    def is_success(self, achieved_goal: np.ndarray) -> bool:
        return bool(np.all(achieved_goal == 1.0))
