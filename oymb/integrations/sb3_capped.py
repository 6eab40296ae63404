"""``OYMBReplayBuffer`` with its guaranteed share capped by HER's own success share (the variant
``oymb-capped`` in Stable-Baselines3; the rule is ``oymb.core.cap``)."""

from __future__ import annotations

import numpy as np
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.her.goal_selection_strategy import GoalSelectionStrategy

from oymb.core.cap import capped
from oymb.integrations.sb3 import OYMBReplayBuffer


class OYMBCappedReplayBuffer(OYMBReplayBuffer):
    """Each minibatch drawn at ``min(lam, CAP x her_share())``; ``lam`` keeps its schedule."""

    def her_share(self) -> float:
        """The share of successful tuples a ``HerReplayBuffer`` minibatch of this buffer holds in
        expectation: its stored part's real successes and its relabelled part's successes, each
        valid transition's goals drawn as ``HerReplayBuffer`` draws them (recomputed when an
        episode ends or, once the buffer is full, when an add may have dropped one)."""
        key = (self.episodes_done, self.pos if self.full else -1)
        if getattr(self, "_her_share_key", None) != key:
            self._her_share_key, self._her_share = key, self._expected_share()
        return self._her_share

    def _expected_share(self) -> float:
        valid = self.ep_length > 0
        if not valid.any():
            return 0.0
        lengths = self.ep_length[valid]
        if self.goal_selection_strategy == GoalSelectionStrategy.FINAL:
            candidates = np.ones_like(lengths)
        elif self.goal_selection_strategy == GoalSelectionStrategy.FUTURE:
            slots = np.nonzero(valid)[0]
            candidates = lengths - (slots - self.ep_start[valid]) % self.buffer_size
        else:
            candidates = lengths
        relabelled = float(np.mean(self.relabel_successes[valid] / candidates))
        real = float(np.mean(self.real_success[valid]))
        return (1 - self.her_ratio) * real + self.her_ratio * relabelled

    def sample(self, batch_size: int, env: VecNormalize | None = None):  # type: ignore[override]
        scheduled = self.lam
        self.lam = float(capped(scheduled, self.her_share()))
        try:
            return super().sample(batch_size, env)
        finally:
            self.lam = scheduled
