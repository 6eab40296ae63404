"""Environment wrappers a zoo cell may name in its ``hyperparams`` (the zoo's ``env_wrapper`` key),
for goal tasks the zoo has no entry for. The zoo runner imports this module, so its code is part of
every zoo result's fingerprint."""

from __future__ import annotations

import gymnasium as gym


class IsSuccess(gym.Wrapper):
    """Report the env's ``info["success"]`` as ``info["is_success"]``, the key Stable-Baselines3's
    evaluation, the zoo's ``EvalCallback`` and this project's recorders read. gymnasium-robotics'
    mazes (``PointMaze_*``, ``AntMaze_*``) say ``success``; the Fetch tasks say ``is_success``."""

    def reset(self, **kwargs):
        observation, info = self.env.reset(**kwargs)
        return observation, self._with_is_success(info)

    def step(self, action):
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, self._with_is_success(info)

    @staticmethod
    def _with_is_success(info: dict) -> dict:
        if "success" in info:
            info = {**info, "is_success": float(bool(info["success"]))}
        return info
