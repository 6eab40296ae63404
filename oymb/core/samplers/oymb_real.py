"""The box's guaranteed share from the real-goal pool only (the variant ``oymb-real``)."""

from __future__ import annotations

from oymb.core.samplers.one_pool import draw_from
from oymb.core.samplers.oymb import OYMBSampler


class OYMBRealSampler(OYMBSampler):
    """round(B lambda) real-goal successes where the pool has them, the rest uniform: no
    relabelled share."""

    def sample(self, memory, uniforms, agents):
        return draw_from(memory, "real", self.share.lam[self.local(agents)], uniforms, agents)
