"""The OYMB box, the one rule both runners draw by (docs/design.md, "The OYMB box").

``guaranteed`` is how many tuples of a minibatch come from each success pool, ``split`` how a
real share is divided across goals, and ``LambdaState`` the share's schedule over episodes. The
lockstep samplers (``oymb.core.samplers``) and Stable-Baselines3's ``OYMBReplayBuffer``
(``oymb.integrations.sb3``) call these and nothing else for the box: numpy only, so a
Stable-Baselines3 run's code fingerprint holds no lockstep machinery.
"""

from __future__ import annotations

import numpy as np

from oymb.core.registry import TASK, Option
from oymb.core.schedules import MultiplicativeSchedule, Schedule


def guaranteed(lam, batch_size: int, real_pool, her_pool):
    """The paper's box: n = round(B lambda), n_real = min(n, real pool), n_her = n - n_real;
    (n_real, n_her, rest), elementwise over arrays of agents (or for one batch, as ints).

    Rule for a short or empty relabelled pool: its draws are with replacement, so a short pool is
    reused; an empty one hands its n_her draws to the rest of the batch.
    """
    n = np.rint(batch_size * np.asarray(lam, float)).astype(np.int64)
    n_real = np.minimum(n, real_pool)
    n_her = np.where(np.asarray(her_pool) > 0, n - n_real, 0)
    if np.ndim(n_real) == 0 and np.ndim(n_her) == 0:
        n_real, n_her = int(n_real), int(n_her)
    return n_real, n_her, batch_size - n_real - n_her


def split(n_real: int, n_goals: int) -> list[int]:
    """``n_real`` positions split equally across ``n_goals`` goals, in their order: ``n_real //
    n_goals`` each and the remainder one each to the first goals (docs/design.md, "Multiple
    goals")."""
    if n_goals == 0:
        return []
    each, remainder = divmod(int(n_real), n_goals)
    return [each + (k < remainder) for k in range(n_goals)]


class LambdaState:
    """The guaranteed share of ``n`` agents (or one buffer), each at its own lambda: it starts at
    ``schedule.initial()`` and moves by the schedule after each of that agent's episodes."""

    def __init__(self, schedule: Schedule, n: int = 1):
        self.schedule = schedule
        self.lam = np.full(n, schedule.initial())

    def end_episode(self, i: int, episodes_done: int) -> None:
        """Agent ``i`` (its position here) has finished ``episodes_done`` episodes."""
        self.lam[i] = self.schedule.next(self.lam[i : i + 1], np.array([episodes_done]))[0]

    def state_dict(self) -> dict:
        return {"lam": self.lam.copy()}

    def load_state_dict(self, state: dict) -> None:
        self.lam[:] = state["lam"]


def _in_unit(value) -> bool:
    return 0.0 <= value <= 1.0


SCHEDULE_OPTIONS = (
    Option("lam", "number", TASK, "OYMB's initial lambda, in [0, 1].", _in_unit, "lie in [0, 1]"),
    Option("delta", "number", TASK, "OYMB's per-episode factor on lambda, > 0.", lambda v: v > 0, "be > 0"),
    Option("lam_limit", "number", TASK, "OYMB's floor (delta < 1) or cap (delta > 1) on lambda.",
           _in_unit, "lie in [0, 1]"),
)
"""The settings of the guaranteed share's schedule, declared once for every box sampler."""


def check_schedule(config) -> None:
    """The three settings together: the limit on the side of lam that delta moves it to."""
    MultiplicativeSchedule(config.lam, config.delta, config.lam_limit)
