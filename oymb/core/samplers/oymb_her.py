"""The box's guaranteed share from the relabelled (HER) pool only (the variant ``oymb-her``)."""

from __future__ import annotations

from oymb.core.samplers.one_pool import draw_from
from oymb.core.samplers.oymb import OYMBSampler


class OYMBHerSampler(OYMBSampler):
    """round(B lambda) relabelled successes (with replacement) once the pool has any, the rest
    uniform: no real share."""

    def sample(self, memory, uniforms, agents):
        return draw_from(memory, "relabelled", self.share.lam[self.local(agents)], uniforms, agents)
