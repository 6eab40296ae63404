"""OYMB's guaranteed share with the rest of the batch prioritised (the variant ``oymb-per``)."""

from __future__ import annotations

import numpy as np

from oymb.core.box import SCHEDULE_OPTIONS, LambdaState, check_schedule
from oymb.core.sampler import Draw, box_counts, from_pools, pool_positions
from oymb.core.samplers.per import PER_OPTIONS, PrioritisedSampler


class OYMBPrioritisedSampler(PrioritisedSampler):
    """OYMB's guaranteed share from the success pools, at weight 1, and the rest of the batch
    by priority with its importance weights (the variant ``oymb-per``)."""

    settings = SCHEDULE_OPTIONS + PER_OPTIONS

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents)
        self.share = LambdaState(schedule or config.schedule(), len(self.agents))

    @classmethod
    def check_config(cls, config):
        check_schedule(config)

    def sample(self, memory, uniforms, agents):
        rows = self.local(agents)
        self._admit(memory, agents, rows)
        n_real, n_relabelled, n_rest = box_counts(memory, self.share.lam[rows], uniforms.shape[1], agents)
        is_real, is_relabelled = pool_positions(n_real, n_relabelled, uniforms.shape[1])
        guaranteed = is_real | is_relabelled
        slots, weights = self._prioritised(memory, uniforms, agents, rows, part=~guaranteed)
        slots = from_pools(memory, slots, uniforms, np.asarray(agents), is_real, is_relabelled)
        weights = np.where(guaranteed, 1.0, weights)
        return Draw(slots, n_real, n_relabelled, n_rest, weights.astype(np.float32))

    def end_episode(self, agent, episodes_done):
        super().end_episode(agent, episodes_done)
        self.share.end_episode(agent - self.first, episodes_done)

    def facts(self, agent):
        return {**super().facts(agent), "lam": float(self.share.lam[agent - self.first])}

    def state_dict(self):
        return {**super().state_dict(), **self.share.state_dict()}

    def load_state_dict(self, state):
        super().load_state_dict(state)
        self.share.load_state_dict(state)
