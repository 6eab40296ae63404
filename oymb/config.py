"""``TrainConfig``: one lockstep training job, its defaults from the task table, validated."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from oymb.buffer import STRATEGIES
from oymb.schedules import EpsilonSchedule, MultiplicativeSchedule, Schedule
from oymb.tasks import get_task

VARIANTS = ("her", "oymb")
"""``her``: the memory sampled uniformly (the baseline); ``oymb``: sampled by the OYMB box."""


def agent_seed(seed: int, run: int) -> int:
    """The seed of run ``run`` (the same under every variant, and whatever job holds the run)."""
    return int(np.random.SeedSequence([seed, run]).generate_state(1)[0])


@dataclass(frozen=True)
class TrainConfig:
    """One lockstep training job; ``None`` fields take the task table's value."""

    task: str
    """Task name, a key of ``oymb.tasks.TASKS``."""
    runs: int | None = None
    """Runs per variant."""
    episodes: int | None = None
    """Episodes per run."""
    seed: int = 0
    """Root seed; run i is seeded from (seed, i) under every variant."""
    lam: float | None = None
    """OYMB's initial lambda."""
    delta: float | None = None
    """OYMB's per-episode multiplicative change of lambda."""
    lam_limit: float | None = None
    """OYMB's floor or cap on lambda."""
    variants: tuple[str, ...] = VARIANTS
    """Which variants to train: ``her`` (uniform sampling) and/or ``oymb``."""
    her_strategy: str = "final"
    """HER relabelling: ``final`` (the paper) or ``future``."""
    her_k: int = 4
    """Relabelled goals per step for the ``future`` strategy."""
    capacity: int | None = None
    """Memory slots per agent; default holds the whole run (docs/design.md, "DQN settings")."""
    batch_size: int | None = None
    """Minibatch size; default from the task's DQN settings."""
    epsilon_horizon: float = 1.0
    """Fraction of the run's episodes over which epsilon anneals to its end value."""
    first_run: int = 0
    """Index of the job's first run: the job trains runs first_run .. first_run + runs - 1."""

    def resolve(self) -> TrainConfig:
        """This config with every default filled in from the task table, validated."""
        task = get_task(self.task)
        episodes = self.episodes if self.episodes is not None else task.episodes
        resolved = TrainConfig(
            task=self.task,
            runs=self.runs if self.runs is not None else task.runs,
            episodes=episodes,
            seed=self.seed,
            lam=self.lam if self.lam is not None else task.lam,
            delta=self.delta if self.delta is not None else task.delta,
            lam_limit=self.lam_limit if self.lam_limit is not None else task.lam_limit,
            variants=tuple(self.variants),
            her_strategy=self.her_strategy,
            her_k=self.her_k,
            capacity=(
                self.capacity if self.capacity is not None
                else self.copies * episodes * task.episode_length
            ),
            batch_size=self.batch_size if self.batch_size is not None else task.dqn.batch_size,
            epsilon_horizon=self.epsilon_horizon,
            first_run=self.first_run,
        )
        resolved.validate()
        return resolved

    @property
    def copies(self) -> int:
        """Tuples stored per environment step: the real one and its relabelled copies."""
        return 1 + (self.her_k if self.her_strategy == "future" else 1)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value and what is accepted."""
        for name in ("runs", "episodes", "capacity", "batch_size", "her_k"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
                raise ValueError(f"{name} must be a positive integer, got {value!r}")
        for name in ("seed", "first_run"):
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                raise ValueError(f"{name} must be a non-negative integer, got {value!r}")
        if not self.variants or any(v not in VARIANTS for v in self.variants):
            raise ValueError(f"variants must be drawn from {VARIANTS}, got {self.variants!r}")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants must not repeat, got {self.variants!r}")
        if self.her_strategy not in STRATEGIES:
            raise ValueError(f"her_strategy must be one of {STRATEGIES}, got {self.her_strategy!r}")
        for name in ("lam", "delta", "lam_limit", "epsilon_horizon"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        self.schedule()
        self.epsilon_schedule()
        if self.batch_size > self.capacity:
            raise ValueError(
                f"batch_size {self.batch_size} is larger than the memory capacity {self.capacity}"
            )
        need = self.copies * get_task(self.task).episode_length
        if self.capacity < need:
            raise ValueError(f"capacity {self.capacity} is too small; need at least {need}")

    @property
    def run_indices(self) -> range:
        return range(self.first_run, self.first_run + self.runs)

    def schedule(self) -> Schedule:
        return MultiplicativeSchedule(self.lam, self.delta, self.lam_limit)

    def epsilon_schedule(self) -> EpsilonSchedule:
        dqn = get_task(self.task).dqn
        return EpsilonSchedule(dqn.epsilon_start, dqn.epsilon_end, self.episodes, self.epsilon_horizon)

    def to_dict(self) -> dict:
        return asdict(self)
