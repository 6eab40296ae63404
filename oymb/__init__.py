"""oymb: the OYMB replay-memory sampler for Hindsight Experience Replay, with its experiments."""

from oymb import kernels

kernels.pin()  # before anything below loads torch or numpy

from oymb.envs.tasks import TASKS, get_task, make_goal_env, register_robo  # noqa: E402

__version__ = "0.1.0"
__all__ = ["TASKS", "get_task", "make_goal_env", "__version__"]

register_robo()
