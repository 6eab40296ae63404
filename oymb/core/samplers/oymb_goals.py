"""The OYMB box with its real part split across goals (the variant ``oymb-goals``)."""

from __future__ import annotations

import numpy as np

from oymb.core.sampler import draw
from oymb.core.samplers.oymb import OYMBSampler


class OYMBGoalsSampler(OYMBSampler):
    """The OYMB box with its real part split equally across the goals that have real successes
    (``oymb.core.sampler.split_real``); on a single-goal task, ``OYMBSampler``."""

    per_goal = True

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents, schedule)
        self.goal_set: np.ndarray | None = None  # the task's goals, read off the memory's env

    def sample(self, memory, uniforms, agents):
        if self.goal_set is None:
            self.goal_set = memory.env.goal_set()
        return draw(memory, self.share.lam[self.local(agents)], uniforms, agents, self.goal_set)
