"""``OYMBReplayBuffer`` with its guaranteed share from one success pool only (the variants
``oymb-real`` and ``oymb-her`` in Stable-Baselines3): the other pool counts as empty, so the box
(``oymb.core.box.guaranteed``) hands its share to the rest, as the lockstep samplers do."""

from __future__ import annotations

from oymb.integrations.sb3 import OYMBReplayBuffer


class OYMBRealReplayBuffer(OYMBReplayBuffer):
    """The guaranteed share from the real successes only."""

    def pool_sizes(self) -> tuple[int, int]:
        return super().pool_sizes()[0], 0


class OYMBHerReplayBuffer(OYMBReplayBuffer):
    """The guaranteed share from the relabelled successes only."""

    def pool_sizes(self) -> tuple[int, int]:
        return 0, super().pool_sizes()[1]
