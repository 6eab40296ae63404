"""Issue 52's two remedies for over-estimation in Stable-Baselines3's DQN: van Hasselt et al.'s
(2016) Double DQN target and TD targets clipped to the task's discounted-return range. They are
settings of one small ``DQN`` subclass, so they work with any replay buffer DQN takes
(``HerReplayBuffer``, ``OYMBReplayBuffer``) and ``save``/``load`` keep them."""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import Any

import numpy as np
import torch as th
from stable_baselines3 import DQN
from stable_baselines3.common.type_aliases import DictReplayBufferSamples, ReplayBufferSamples
from torch.nn import functional as F


def return_range(r_min: float, r_max: float, gamma: float, horizon: int | None = None) -> tuple[float, float]:
    """The discounted returns of an episode whose per-step rewards lie in ``[r_min, r_max]`` and
    that lasts 1 to ``horizon`` steps (None: unbounded). Every true Q-value lies in it, so a TD
    target outside it is estimation error. Episodes of any length count because a terminal step's
    target is its reward alone: with rewards of -1 at every step (MountainCar) the range is
    ``[-1/(1-gamma), -1]``, not the single point a full-length episode gives. SB3 bootstraps
    through time limits, so its DQN's values are those of an unbounded episode: leave ``horizon``
    None there."""
    for name, value in (("r_min", r_min), ("r_max", r_max)):
        if isinstance(value, bool) or not isinstance(value, Real) or not math.isfinite(value):
            raise ValueError(f"return_range: {name}={value!r} is not a finite number")
    if r_min > r_max:
        raise ValueError(f"return_range: r_min={r_min!r} exceeds r_max={r_max!r}; pass r_min <= r_max")
    finite = horizon is not None
    if finite and (isinstance(horizon, bool) or not isinstance(horizon, Integral) or horizon < 1):
        raise ValueError(f"return_range: horizon={horizon!r} is not a whole number of steps >= 1 (or None)")
    real = isinstance(gamma, Real) and not isinstance(gamma, bool)
    if not real or not (0 <= gamma < 1 or (finite and gamma == 1)):
        accepted = "[0, 1] with a horizon" if finite else "[0, 1) (1 only with a finite horizon)"
        raise ValueError(f"return_range: gamma={gamma!r} is outside {accepted}")
    if gamma == 1:
        steps = float(horizon)
    else:
        steps = (1 - gamma**horizon) / (1 - gamma) if finite else 1 / (1 - gamma)
    return float(min(r_min, r_min * steps)), float(max(r_max, r_max * steps))


def _checked_double(double: Any) -> bool:
    if not isinstance(double, (bool, np.bool_)):
        raise ValueError(f"DoubleDQN: double={double!r} is not True or False")
    return bool(double)


def _checked_clip(target_clip: Any) -> tuple[float, float] | None:
    """``(low, high)`` as floats; a loaded model's comes back from SB3's JSON as a list."""
    if target_clip is None:
        return None
    accepted = "None or (low, high) with low <= high, e.g. return_range(r_min, r_max, gamma)"
    try:
        low, high = (float(bound) for bound in target_clip)
    except (TypeError, ValueError):
        raise ValueError(f"DoubleDQN: target_clip={target_clip!r} is not {accepted}") from None
    if math.isnan(low) or math.isnan(high) or low > high:
        raise ValueError(f"DoubleDQN: target_clip={target_clip!r} is not {accepted}")
    return low, high


class DoubleDQN(DQN):
    """SB3's ``DQN`` with its TD target changed by two settings, each a constructor argument:

    - ``double`` (default True): Double DQN, the online network picks the next action and the
      target network values it; False keeps SB3's max over the target network;
    - ``target_clip``: ``(low, high)`` every target is clamped to, e.g. ``return_range(-1, 0,
      gamma)`` for BitFlipping's rewards; None (default) leaves targets as they are.

    With ``double=False`` and no clip it trains exactly as ``DQN`` does, bit for bit (tested)."""

    def __init__(self, *args: Any, double: bool = True, target_clip: tuple[float, float] | None = None,
                 **kwargs: Any):
        self.double, self.target_clip = _checked_double(double), _checked_clip(target_clip)
        super().__init__(*args, **kwargs)

    def _setup_model(self) -> None:
        # ``load`` restores the settings into ``__dict__`` before it calls this: check them again
        self.double, self.target_clip = _checked_double(self.double), _checked_clip(self.target_clip)
        super()._setup_model()

    def td_targets(self, replay_data: ReplayBufferSamples | DictReplayBufferSamples) -> th.Tensor:
        """The minibatch's TD targets, shape (batch, 1): SB3's, with the double pick and the clip."""
        discounts = replay_data.discounts if replay_data.discounts is not None else self.gamma
        with th.no_grad():
            next_q_values = self.q_net_target(replay_data.next_observations)
            if self.double:
                picked = self.q_net(replay_data.next_observations).argmax(dim=1, keepdim=True)
                next_q_values = next_q_values.gather(1, picked)
            else:
                next_q_values, _ = next_q_values.max(dim=1)
            next_q_values = next_q_values.reshape(-1, 1)
            target_q_values = replay_data.rewards + (1 - replay_data.dones) * discounts * next_q_values
            if self.target_clip is not None:
                target_q_values = target_q_values.clamp(*self.target_clip)
        return target_q_values

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        """SB3 2.9.2's ``DQN.train`` (pinned in pyproject) with its target block moved into
        ``td_targets``: SB3 has no hook there. The bit-identity test fails if the two drift apart."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        losses = []
        for _ in range(gradient_steps):
            replay_data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)  # type: ignore[union-attr]
            target_q_values = self.td_targets(replay_data)
            current_q_values = self.q_net(replay_data.observations)
            current_q_values = th.gather(current_q_values, dim=1, index=replay_data.actions.long())
            loss = F.smooth_l1_loss(current_q_values, target_q_values)
            losses.append(loss.item())
            self.policy.optimizer.zero_grad()
            loss.backward()
            th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
            self.policy.optimizer.step()
        self._n_updates += gradient_steps
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/loss", np.mean(losses))
