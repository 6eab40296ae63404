"""The OYMB box's sampler (the variant ``oymb``)."""

from __future__ import annotations

from oymb.core.box import SCHEDULE_OPTIONS, LambdaState, check_schedule
from oymb.core.sampler import Sampler, draw


class OYMBSampler(Sampler):
    """The OYMB box at each agent's own lambda, which starts at ``schedule.initial()`` (default:
    the config's multiplicative schedule) and moves by the schedule after each episode."""

    settings = SCHEDULE_OPTIONS

    def __init__(self, config, agents, schedule=None):
        super().__init__(config, agents)
        self.share = LambdaState(schedule or config.schedule(), len(self.agents))

    @classmethod
    def check_config(cls, config):
        check_schedule(config)

    def sample(self, memory, uniforms, agents):
        return draw(memory, self.share.lam[self.local(agents)], uniforms, agents)

    def end_episode(self, agent, episodes_done):
        self.share.end_episode(agent - self.first, episodes_done)

    def facts(self, agent):
        return {"lam": float(self.share.lam[agent - self.first])}

    def state_dict(self):
        return self.share.state_dict()

    def load_state_dict(self, state):
        self.share.load_state_dict(state)
