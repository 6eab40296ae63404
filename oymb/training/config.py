"""``TrainConfig``: one lockstep training job, its defaults from the task table, validated.

Its fields are the project's one list of settings: the trainer's own (``JobSettings``, each
field's docstring its help) and those the registered samplers declare (``Option``, beside each
sampler). The command line's flags and a study cell's keys are generated from them
(``settings()``), and so are their checks.
"""

from __future__ import annotations

import ast
import inspect
import math
from dataclasses import asdict, dataclass, field, fields, make_dataclass
from functools import cache

import numpy as np

from oymb.core.buffer import HER_SUCCESS, STRATEGIES
from oymb.core.checks import LOSSES, check_counts
from oymb.core.registry import TASK, all_options
from oymb.core.schedules import EpsilonSchedule, MultiplicativeSchedule, Schedule
from oymb.core.variants import DEFAULT_VARIANTS, VARIANTS, get_variant
from oymb.envs.tasks import TASKS, Task, get_task


def agent_seed(seed: int, run: int) -> int:
    """The seed of run ``run`` (the same under every variant, and whatever job holds the run)."""
    return int(np.random.SeedSequence([seed, run]).generate_state(1)[0])


def setting(default, kind: str, choices=None, study: bool = True):
    """A config field with how it is parsed: ``kind`` is one of ``positive``, ``count`` (a
    non-negative integer), ``number``, ``choice`` (of ``choices``) or ``names`` (a list of
    ``choices``); ``study=False`` keeps it off a study cell's keys."""
    return field(default=default, metadata={"kind": kind, "choices": choices, "study": study})


SAMPLER_OPTIONS = all_options(VARIANTS.values())
"""Every setting a registered lockstep sampler declares, by name: only some samplers read each."""
SAMPLER_SETTINGS = tuple(SAMPLER_OPTIONS)


@dataclass(frozen=True)
class JobSettings:
    """The trainer's own settings, which every variant reads; ``None`` fields take the task
    table's value. ``TrainConfig`` adds the samplers' declared settings."""

    task: str = setting(None, "choice", tuple(TASKS))
    """Task name, a key of the task table."""
    runs: int | None = setting(None, "positive")
    """Runs per variant."""
    episodes: int | None = setting(None, "positive")
    """Episodes per run."""
    seed: int = setting(0, "count")
    """Root seed; run i is seeded from (seed, i) under every variant."""
    variants: tuple[str, ...] = setting(DEFAULT_VARIANTS, "names", tuple(VARIANTS))
    """Which variants to train, all in lockstep on the same seeds."""
    her_strategy: str = setting("final", "choice", STRATEGIES)
    """HER relabelling: final (the paper) or future."""
    her_k: int = setting(4, "positive")
    """Relabelled goals per step for the future strategy."""
    her_success: str = setting("equal", "choice", HER_SUCCESS)
    """Which relabelled tuples succeed: equal (achieved goal == g', the paper's box) or task
    (the task's own success test on g', as Stable-Baselines3 does)."""
    capacity: int | None = setting(None, "positive")
    """Memory slots per agent; default holds the whole run."""
    batch_size: int | None = setting(None, "positive")
    """Minibatch size; default from the task's DQN settings."""
    epsilon_horizon: float = setting(1.0, "number")
    """Fraction of the episodes over which epsilon anneals to its end value, in (0, 1]."""
    epsilon_end: float | None = setting(None, "number")
    """Epsilon's end value, in [0, 1]; default from the task's DQN settings."""
    learning_rate: float | None = setting(None, "number")
    """Adam's learning rate, > 0; default from the task's DQN settings."""
    hidden: tuple[int, ...] | None = setting(None, "widths")
    """Hidden layer widths of the Q-network; default from the task's DQN settings."""
    target_update: int | None = setting(None, "positive")
    """Copy the online network into the target network every this many of the agent's steps;
    default: at the end of each episode (the paper's)."""
    target_tau: float = setting(1.0, "number")
    """Each target update moves the target network to tau * online + (1 - tau) * target, in (0, 1]
    (1: a copy, the paper's; Stable-Baselines3's ``tau``)."""
    loss: str = setting("squared", "choice", LOSSES)
    """The TD loss: squared (the paper's) or huber (smooth L1, Stable-Baselines3's DQN)."""
    max_grad_norm: float | None = setting(None, "number")
    """Clip each agent's gradient to this norm before Adam's step, > 0 (Stable-Baselines3's DQN:
    10); default: no clipping."""
    learning_starts: int = setting(0, "count")
    """Steps each agent takes before its first update (the paper's: 0)."""
    eval_every: int = setting(0, "count")
    """Evaluate each agent greedily after every this many of its episodes, on its own separately
    seeded environment (0: never); results in the diagnostics file."""
    eval_episodes: int = setting(10, "positive")
    """Greedy episodes per evaluation."""
    first_run: int = setting(0, "count", study=False)
    """Index of the job's first run: trains runs first_run .. first_run + runs - 1 (a study
    splits a cell's runs into jobs itself)."""

    def resolve(self) -> ResolvedConfig:
        """This config with every default filled in from the task table, validated; numbers as
        floats (8 and 8.0 are one setting)."""
        task = get_task(self.task)
        episodes = self.episodes if self.episodes is not None else task.episodes
        filled = asdict(self) | {
            "runs": self.runs if self.runs is not None else task.runs,
            "episodes": episodes,
            "variants": tuple(self.variants),
            "batch_size": self.batch_size if self.batch_size is not None else task.dqn.batch_size,
            "epsilon_end": self.epsilon_end if self.epsilon_end is not None else task.dqn.epsilon_end,
            "learning_rate": self.learning_rate if self.learning_rate is not None else task.dqn.learning_rate,
            "hidden": tuple(self.hidden) if self.hidden is not None else task.dqn.hidden,
        }
        for option in SAMPLER_OPTIONS.values():
            if option.default == TASK and filled[option.name] is None:
                filled[option.name] = getattr(task, option.name)
        for s in settings():
            if s.kind == "number" and _is_number(filled[s.name]):
                filled[s.name] = float(filled[s.name])
        if self.capacity is None:
            filled["capacity"] = copies(self.her_strategy, self.her_k) * episodes * task.episode_length
        return ResolvedConfig(**filled)

    def to_dict(self) -> dict:
        return asdict(self)


def _is_number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


TrainConfig = make_dataclass(
    "TrainConfig",
    [(o.name, object, setting(None if o.default == TASK else o.default, o.kind, o.choices))
     for o in SAMPLER_OPTIONS.values()],
    bases=(JobSettings,), frozen=True,
    namespace={"__doc__": "One lockstep training job: the trainer's settings (``JobSettings``) and "
               "every setting a registered sampler declares; ``None`` fields take the task table's "
               "value.", "__module__": __name__},
)


def copies(her_strategy: str, her_k: int) -> int:
    """Tuples stored per environment step: the real one and its relabelled copies."""
    return 1 + (her_k if her_strategy == "future" else 1)


@dataclass(frozen=True)
class ResolvedConfig(TrainConfig):
    """A ``TrainConfig`` with every value filled in and validated (at construction, so a
    ``dataclasses.replace`` of it is validated too); ``spec`` is its task's row of the table."""

    def __post_init__(self):
        self.validate()
        object.__setattr__(self, "spec", get_task(self.task))

    spec: Task = field(init=False, repr=False, compare=False, metadata={"kind": None})

    def resolve(self) -> ResolvedConfig:
        return self

    def to_dict(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self) if f.name != "spec"}

    @property
    def copies(self) -> int:
        return copies(self.her_strategy, self.her_k)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value and what is accepted."""
        task = get_task(self.task)
        check_counts(self, ("runs", "episodes", "capacity", "batch_size", "her_k", "eval_episodes"),
                     ("seed", "first_run", "learning_starts", "eval_every"))
        if self.target_update is not None:
            check_counts(self, ("target_update",), ())
        if not isinstance(self.hidden, tuple) or not self.hidden or not all(
                isinstance(w, int) and not isinstance(w, bool) and w > 0 for w in self.hidden):
            raise ValueError(f"hidden must be a non-empty list of positive integers, got {self.hidden!r}")
        if self.loss not in LOSSES:
            raise ValueError(f"loss must be one of {LOSSES}, got {self.loss!r}")
        if not isinstance(self.variants, tuple) or not self.variants:
            raise ValueError(f"variants must be a non-empty list of {tuple(VARIANTS)}, got {self.variants!r}")
        for name in self.variants:
            if name not in VARIANTS:
                raise ValueError(f"variants must be drawn from {tuple(VARIANTS)}, got {name!r}")
        if len(set(self.variants)) != len(self.variants):
            raise ValueError(f"variants must not repeat, got {self.variants!r}")
        for name, accepted in (("her_strategy", STRATEGIES), ("her_success", HER_SUCCESS)):
            if getattr(self, name) not in accepted:
                raise ValueError(f"{name} must be one of {accepted}, got {getattr(self, name)!r}")
        for name, accepts, test in (("epsilon_horizon", None, None),
                                    ("epsilon_end", "lie in [0, 1]", lambda v: 0 <= v <= 1),
                                    ("learning_rate", "be > 0", lambda v: v > 0),
                                    ("target_tau", "lie in (0, 1]", lambda v: 0 < v <= 1),
                                    ("max_grad_norm", "be > 0", lambda v: v > 0)):
            value = getattr(self, name)
            if value is None and name == "max_grad_norm":
                continue
            if not _is_number(value) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
            if test is not None and not test(value):
                raise ValueError(f"{name} must {accepts}, got {value!r}")
        for option in SAMPLER_OPTIONS.values():
            option.validate(getattr(self, option.name))
        for name in self.variants:
            get_variant(name).sampler_class.check_config(self)
        self.epsilon_schedule()
        if self.batch_size > self.capacity:
            raise ValueError(
                f"batch_size {self.batch_size} is larger than the memory capacity {self.capacity}"
            )
        need = copies(self.her_strategy, self.her_k) * task.episode_length
        if self.capacity < need:
            raise ValueError(f"capacity {self.capacity} is too small; need at least {need}")

    @property
    def run_indices(self) -> range:
        return range(self.first_run, self.first_run + self.runs)

    def schedule(self) -> Schedule:
        return MultiplicativeSchedule(self.lam, self.delta, self.lam_limit)

    def epsilon_schedule(self) -> EpsilonSchedule:
        dqn = get_task(self.task).dqn
        return EpsilonSchedule(dqn.epsilon_start, self.epsilon_end, self.episodes, self.epsilon_horizon)

    def for_variant(self, variant: str) -> ResolvedConfig:
        """``variant``'s part of this job, with the sampler settings it does not read at their
        defaults (so jobs that differ only in those give it the same runs)."""
        depends = get_variant(variant).settings
        defaults = TrainConfig(self.task).resolve()
        ignored = {name: getattr(defaults, name) for name in SAMPLER_SETTINGS if name not in depends}
        return replace_config(self, variants=(variant,), **ignored)

    def read_settings(self) -> dict:
        """What decides this job's runs: every setting but the sampler settings none of its
        variants reads (adding a sampler, or a setting to one, leaves other jobs as they were)."""
        read = {name for v in self.variants for name in get_variant(v).settings}
        return {k: v for k, v in self.to_dict().items() if k not in SAMPLER_OPTIONS or k in read}


def replace_config(config: ResolvedConfig, **changes) -> ResolvedConfig:
    """``config`` with ``changes``, validated."""
    return ResolvedConfig(**{**config.to_dict(), **changes})


@dataclass(frozen=True)
class Setting:
    """One setting as the command line and a study file see it."""

    name: str
    kind: str
    choices: tuple | None
    default: object
    help: str
    study: bool

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


@cache
def settings() -> tuple[Setting, ...]:
    """Every ``TrainConfig`` field with its kind, choices, default and docstring (a sampler
    setting's from its declaration)."""
    tree = ast.parse(inspect.getsource(JobSettings))
    body = tree.body[0].body
    docs = {name: option.doc for name, option in SAMPLER_OPTIONS.items()}
    for node, after in zip(body, body[1:]):
        if isinstance(node, ast.AnnAssign) and isinstance(after, ast.Expr):
            docs[node.target.id] = " ".join(str(after.value.value).split())
    return tuple(
        Setting(f.name, f.metadata["kind"], f.metadata["choices"], f.default, docs[f.name],
                f.metadata["study"])
        for f in fields(TrainConfig)
    )
