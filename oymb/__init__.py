"""oymb: the OYMB replay-memory sampler for Hindsight Experience Replay, with its experiments."""

from oymb import _aliases
from oymb.envs.tasks import TASKS, get_task, make_goal_env, register_robo

__version__ = "0.1.0"
__all__ = ["TASKS", "get_task", "make_goal_env", "__version__"]
__getattr__ = _aliases.attribute  # oymb.config, oymb.trainer, ...: the modules' old names

_aliases.install()
register_robo()
