"""The task table (paper Table 2; docs/design.md, "Tasks"): the one place each task's settings live."""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym

from oymb.envs.bitflip import BitFlipGoalEnv
from oymb.envs.goal_envs import (
    GoalEnv,
    LunarLanderGentleGoalEnv,
    LunarLanderGoalEnv,
    LunarLanderTouchdownGoalEnv,
    MountainCarGoalEnv,
    RoboGoalEnv,
)


@dataclass(frozen=True)
class DQNSettings:
    """DQN hyperparameters: the paper's, ours where it is silent (docs/design.md, "DQN settings")."""

    hidden: tuple[int, ...] = (64, 32)
    """Hidden layer widths of the dense ReLU network (paper)."""
    batch_size: int = 64
    """Minibatch size of the one Adam step per environment step (paper)."""
    learning_rate: float = 1e-3
    """Adam learning rate (ours)."""
    gamma: float = 0.99
    """Discount factor (ours)."""
    epsilon_start: float = 1.0
    """Initial exploration rate (paper)."""
    epsilon_end: float = 0.01
    """Final exploration rate, reached at the last episode (paper; annealed over the whole run)."""


@dataclass(frozen=True)
class Task:
    """One row of the task table."""

    name: str
    env_id: str
    """Gymnasium id of the base environment."""
    wrapper: type[GoalEnv]
    """The goal-env wrapper that gives the task its goals and sparse reward."""
    episode_length: int
    """Time limit in steps (paper section 4.2)."""
    episodes: int
    """Training episodes per run (paper)."""
    runs: int
    """Independent runs per variant (paper); run i has the same seed under both variants."""
    lam: float
    """OYMB's initial share of non-zero-reward tuples per minibatch (paper Table 2)."""
    delta: float
    """OYMB's multiplicative change of lambda after each episode (paper Table 2)."""
    lam_limit: float
    """OYMB's floor (delta < 1) or cap (delta > 1) on lambda (paper Table 2)."""
    goals: tuple[str, ...]
    """The names of the real goals an episode can have (the env's ``goal_set``, in order): one,
    but for ``robo-multi``, whose every reset draws one of three."""
    dqn: DQNSettings = field(default_factory=DQNSettings)


BITFLIP_SIZES = (8, 10, 12, 15, 18)
"""The bit counts of the BitFlipping tasks (``bitflip-<n>``)."""

TASKS: dict[str, Task] = {
    t.name: t
    for t in (
        Task("lunarlander", "LunarLander-v3", LunarLanderGoalEnv, 1000, 1000, 15, 0.65, 0.996, 0.01,
             ("pad",)),
        Task("mountaincar", "MountainCar-v0", MountainCarGoalEnv, 250, 250, 10, 0.05, 1.0, 0.05,
             ("flag",)),
        Task("robo-easy", "oymb/RoboEasy-v0", RoboGoalEnv, 150, 250, 5, 0.25, 1.0, 0.25, ("easy",)),
        Task("robo-medium", "oymb/RoboMedium-v0", RoboGoalEnv, 150, 250, 5, 0.25, 1.0, 0.25,
             ("medium",)),
        Task("robo-hard", "oymb/RoboHard-v0", RoboGoalEnv, 300, 250, 5, 0.25, 1.0, 0.25, ("hard",)),
        Task("lunarlander-touchdown", "LunarLander-v3", LunarLanderTouchdownGoalEnv, 1000, 1000, 15,
             0.65, 0.996, 0.01, ("pad",)),
        Task("lunarlander-gentle", "LunarLander-v3", LunarLanderGentleGoalEnv, 1000, 1000, 15,
             0.65, 0.996, 0.01, ("pad",)),
        Task("robo-multi", "oymb/RoboMulti-v0", RoboGoalEnv, 300, 250, 5, 0.25, 1.0, 0.25,
             ("easy", "medium", "hard")),
        # BitFlipping at the confirmatory SB3 cells' sizes: their 10,000 steps as whole episodes
        *(Task(f"bitflip-{n}", f"oymb/BitFlip{n}-v0", BitFlipGoalEnv, n, 10_000 // n, 12, 0.25, 1.0,
               0.25, ("ones",)) for n in BITFLIP_SIZES),
    )
}

PAPER_TASKS: tuple[str, ...] = (
    "lunarlander", "mountaincar", "robo-easy", "robo-medium", "robo-hard",
)
"""The paper's five tasks (its Table 2); the other two are LunarLander under other success
definitions (docs/design.md, "Three LunarLander successes")."""

BITFLIP_TASKS: tuple[str, ...] = tuple(f"bitflip-{n}" for n in BITFLIP_SIZES)
"""BitFlipping in lockstep, at the sizes the Stable-Baselines3 cells run it (``oymb.envs.bitflip``)."""

MULTI_GOAL_TASKS: tuple[str, ...] = tuple(t.name for t in TASKS.values() if len(t.goals) > 1)
"""Tasks whose episodes draw their goal from several (the question of docs/design.md,
"Multiple goals"); their results record each episode's goal."""


def get_task(name: str) -> Task:
    """The task called ``name``; an unknown name raises ``ValueError`` listing the valid ones."""
    try:
        return TASKS[name]
    except KeyError:
        raise ValueError(f"unknown task {name!r}; expected one of: {', '.join(TASKS)}") from None


def make_goal_env(name: str, render_mode: str | None = None) -> GoalEnv:
    """Build task ``name`` as a goal env with its time limit (docs/design.md, "Goals" and "Tasks")."""
    task = get_task(name)
    env = gym.make(
        task.env_id,
        max_episode_steps=task.episode_length,
        render_mode=render_mode,
        disable_env_checker=True,
    )
    return task.wrapper(env)


def goal_env_id(task: str) -> str:
    """The gymnasium id of task ``task`` as a goal env (its wrapper and time limit included)."""
    return f"oymb/{task}-goal-v0"


def register_robo() -> None:
    """Register the Robo ids (``oymb/Robo*-v0``) with their goals and time limits from the task
    table, and the BitFlipping ids (``oymb/BitFlip<n>-v0``)."""
    for n in BITFLIP_SIZES:
        if f"oymb/BitFlip{n}-v0" not in gym.registry:
            gym.register(id=f"oymb/BitFlip{n}-v0", entry_point="oymb.envs.bitflip:BitFlipEnv",
                         kwargs={"n_bits": n}, max_episode_steps=n)
    for task in TASKS.values():  # every task as a goal env, for Stable-Baselines3 (goal_env_id)
        if goal_env_id(task.name) not in gym.registry:
            gym.register(id=goal_env_id(task.name), entry_point="oymb.envs.tasks:make_goal_env",
                         kwargs={"name": task.name}, disable_env_checker=True)
    for task in TASKS.values():
        if task.env_id.startswith("oymb/Robo") and task.env_id not in gym.registry:
            goal = task.goals[0] if len(task.goals) == 1 else task.goals
            gym.register(
                id=task.env_id,
                entry_point="oymb.envs.robo:RoboEnv",
                kwargs={"goal": goal},
                max_episode_steps=task.episode_length,
            )
