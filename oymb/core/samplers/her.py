"""Vanilla HER's sampler (the variant ``her``)."""

from __future__ import annotations

import numpy as np

from oymb.core.sampler import Sampler, draw


class UniformSampler(Sampler):
    """Uniform over the whole memory, with replacement (the OYMB box at lambda 0)."""

    def sample(self, memory, uniforms, agents):
        return draw(memory, np.zeros(len(agents)), uniforms, agents)
