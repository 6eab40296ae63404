"""The box with its guaranteed share capped by HER's own success share (the variant
``oymb-capped``; the rule is ``oymb.core.cap``)."""

from __future__ import annotations

import numpy as np

from oymb.core.buffer import HER, REAL, HerReplayMemory
from oymb.core.cap import capped
from oymb.core.sampler import draw
from oymb.core.samplers.oymb import OYMBSampler


def her_share(memory: HerReplayMemory, agents) -> np.ndarray:
    """Per agent, the share of successful tuples in its memory: what a uniform draw (HER's) holds
    in expectation, exactly, since the relabelled copies are stored tuples (0 while empty)."""
    successes = memory.count[REAL][agents] + memory.count[HER][agents]
    size = memory.size[agents]
    return np.where(size > 0, successes / np.maximum(size, 1), 0.0)


class OYMBCappedSampler(OYMBSampler):
    """The OYMB box at ``min(lambda, CAP x HER's share)``, lambda on its schedule as ``oymb``'s."""

    def sample(self, memory, uniforms, agents):
        lam = self.share.lam[self.local(agents)]
        return draw(memory, capped(lam, her_share(memory, agents)), uniforms, agents)
