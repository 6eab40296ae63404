"""The ``zoo`` runner: one rl-baselines3-zoo run per job, at the zoo's own settings.

A study cell with ``runner = "zoo"`` is a ``ZooConfig``: a zoo algorithm (``zoo = "tqc"``) and an
environment id whose entry the zoo packages (``oymb.integrations.zoo.ENTRIES`` maps today's
gymnasium-robotics ids to the zoo's ``-v1`` entries). The run is made by rl_zoo3's own
``ExperimentManager``: it reads the entry, preprocesses it (schedules, ``normalize`` as
``VecNormalize`` with the entry's gamma, wrappers, the buffer's arguments), builds the
environments and the model, and evaluates with its ``EvalCallback``. This runner only gives it the
entry under today's id, the cell's ``hyperparams`` on top (the zoo's own keys, as its
``--hyperparams`` would), the seed, and the buffer class of the variant: ``her`` keeps the entry's
``HerReplayBuffer``, ``oymb`` takes ``OYMBReplayBuffer`` with the cell's OYMB settings.

A run's rows are its training episodes (``phase = "train"``: as an ``sb3`` cell's, with the
episode's ``return``) and its
evaluations (``phase = "eval"``: the steps so far, the share of the ``eval_episodes`` greedy
episodes that succeeded and their mean return). Run i is the zoo's ``--seed seed + i``; as in the
zoo, the evaluation environment is seeded with the run's seed too.
"""

from __future__ import annotations

import argparse
import contextlib
import inspect
import io
import tempfile
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.core.checks import check_counts
from oymb.core.registry import load
from oymb.experiments import sb3_runner
from oymb.integrations.zoo import wrappers  # noqa: F401 (what env_wrapper may name, in the fingerprint)

VARIANTS = tuple(sb3_runner.VARIANTS)
OYMB_SETTINGS = sb3_runner.OYMB_SETTINGS
"""What only the ``oymb`` variant reads (a ``her`` arm is shared by cells differing in these)."""
ZOO_KEYS = {"n_timesteps", "policy", "normalize", "n_envs", "env_wrapper", "vec_env_wrapper", "frame_stack",
            "callback", "monitor_kwargs", "env_kwargs", "policy_kwargs", "replay_buffer_kwargs",
            "noise_type", "noise_std"}
"""Entry keys the zoo reads itself rather than passing to the algorithm."""
SET_BY_RUNNER = {"replay_buffer_class", "seed", "device", "verbose", "env", "tensorboard_log",
                 "_init_setup_model"}
"""What ``hyperparams`` may not set: the runner sets it (the buffer class is the variant's)."""
COLUMNS = ["phase", "episode", "timesteps", "success", "cumulative_successes", "return", "batch_success",
           "lam", "batch_real", "batch_relabelled", "batch_rest", "eval_success", "eval_return"]


@dataclass(frozen=True)
class ZooConfig:
    """One zoo job: ``runs`` runs from ``first_run`` of every variant, on the same seeds."""

    zoo: str
    """An rl_zoo3 algorithm whose packaged file has an entry for ``env`` (``tqc``, ``sac``, ...)."""
    env: str
    """A gymnasium id, e.g. ``FetchReach-v4``."""
    entry: str = ""
    """The env whose zoo entry the run takes (default ``env``'s own): an entry for a task the zoo
    has no entry for, said in the cell."""
    env_kwargs: dict = field(default_factory=dict)
    """Arguments of the env, for training and evaluation both (the zoo's ``--env-kwargs``)."""
    variants: tuple[str, ...] = VARIANTS
    runs: int = 1
    seed: int = 0
    """Run i is the zoo's ``--seed seed + i``."""
    timesteps: int = 0
    """Environment steps per run; 0 takes the entry's ``n_timesteps``."""
    hyperparams: dict = field(default_factory=dict)
    """Entry keys replaced, in the zoo's own terms (what its ``--hyperparams`` would set)."""
    lam: float = 0.25
    delta: float = 1.0
    lam_limit: float | None = None
    real_split: str = "pooled"
    eval_freq: int = 1000
    """Steps between evaluations (the zoo's command line: 25,000, longer than FetchReach's budget)."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation (the zoo's command line: 5)."""
    first_run: int = 0

    runner = "zoo"

    def __post_init__(self):
        object.__setattr__(self, "variants", tuple(self.variants))
        self.validate()

    def to_dict(self) -> dict:
        return {"runner": self.runner, **asdict(self)}

    @property
    def run_indices(self) -> range:
        return range(self.first_run, self.first_run + self.runs)

    def for_variant(self, variant: str) -> ZooConfig:
        ignored = sb3_runner.unread(self, DEFAULTS, variant)
        return replace(self, variants=(variant,), **ignored)

    def read_settings(self) -> dict:
        return sb3_runner.read_settings(self)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value and what is accepted."""
        for name in ("zoo", "env"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ValueError(f"{name} must be a non-empty string, got {getattr(self, name)!r}")
        check_counts(self, ("runs", "eval_freq", "eval_episodes"), ("seed", "first_run", "timesteps"))
        names = self.variants
        if not names or set(names) - set(VARIANTS) or len(set(names)) < len(names):
            raise ValueError(f"variants must be a non-empty list drawn from {VARIANTS} without repeats, "
                             f"got {list(names)!r}")
        for name in ("hyperparams", "env_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a table, got {getattr(self, name)!r}")
        if not isinstance(self.entry, str):
            raise ValueError(f"entry must be an env id, got {self.entry!r}")
        if self.real_split not in sb3_runner.REAL_SPLITS:
            raise ValueError(f"real_split must be one of {sb3_runner.REAL_SPLITS}, got {self.real_split!r}")
        from oymb.core.schedules import MultiplicativeSchedule

        try:
            limit = self.lam if self.lam_limit is None else self.lam_limit
            MultiplicativeSchedule(self.lam, self.delta, limit)
        except (ValueError, TypeError) as e:
            raise ValueError(f"OYMB's schedule: {e}") from None

    def check(self) -> None:
        """What needs rl_zoo3: an entry for the env that uses HER's buffer, and hyperparameters the
        zoo or the algorithm takes. ``ValueError`` in one line."""
        from oymb.integrations.zoo import entry, uses_her

        algo = algo_class(self.zoo)
        found = entry(self.zoo, self.entry or self.env)
        register_envs(self.env)
        if not uses_her(found):
            raise ValueError(f"the zoo's {self.zoo} entry for {self.env!r} does not use HerReplayBuffer")
        accepted = (set(inspect.signature(algo).parameters) | ZOO_KEYS) - SET_BY_RUNNER
        for name in self.hyperparams:
            if name not in accepted:
                raise ValueError(f"hyperparams: the zoo's {self.zoo} takes no key {name!r}" +
                                 (" (the runner sets it)" if name in SET_BY_RUNNER else ""))


DEFAULTS = ZooConfig("tqc", "FetchReach-v4")


def algo_class(name: str):
    try:
        from rl_zoo3 import ALGOS
    except ImportError:
        raise ValueError("zoo cells need rl-baselines3-zoo: pip install -e '.[robotics]'") from None
    if name not in ALGOS:
        raise ValueError(f"zoo must be one of rl_zoo3's algorithms {sorted(ALGOS)}, got {name!r}")
    return ALGOS[name]


def register_envs(env: str) -> None:
    """Register the packages' envs (``sb3_runner.ENV_MODULES``) when ``env`` is not yet known, as
    the zoo's ``--gym-packages`` does."""
    import gymnasium as gym

    from oymb.experiments.sb3_runner import ENV_MODULES

    for module in ENV_MODULES if env not in gym.registry else ():
        with contextlib.suppress(ImportError):
            gym.register_envs(__import__(module))
    if env not in gym.registry:
        raise ValueError(f"env {env!r} is not a registered gymnasium id")


def from_spec(spec: dict) -> ZooConfig:
    """The ``ZooConfig`` a study cell's table describes (``ValueError`` or ``TypeError``)."""
    keys = [f for f in ZooConfig.__dataclass_fields__ if f != "first_run"]
    bad = set(spec) - set(keys)
    if bad:
        raise ValueError(f"unknown key {sorted(bad)[0]!r}; a zoo cell takes {sorted(keys)}")
    for name in ("zoo", "env"):
        if name not in spec:
            raise ValueError(f"no {name}")
    config = ZooConfig(**spec)
    config.check()
    return config


def from_dict(values: dict) -> ZooConfig:
    return ZooConfig(**{k: v for k, v in values.items() if k != "runner"})


def buffer(config: ZooConfig, variant: str) -> type:
    """The variant's buffer class. OYMB's settings are bound to the class, so the entry's
    ``replay_buffer_kwargs`` reach it as the zoo passes them. Neither counts the successes it
    draws (``batch_success`` is NaN): under the entries' ``VecNormalize`` a minibatch's rewards are
    normalised, and the count compares them with the reward for reaching the goal."""
    entry = sb3_runner.VARIANTS[variant]
    if not entry.sb3_settings:
        return load(entry.sb3_buffer)
    settings = {name: getattr(config, name) for name in entry.sb3_settings}
    base = load(entry.sb3_buffer)

    class Configured(base):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **{**settings, **kwargs})

    Configured.__name__ = Configured.__qualname__ = base.__name__
    return Configured


def evaluations(callbacks) -> pd.DataFrame:
    """The zoo's ``EvalCallback`` record: one row per evaluation."""
    from stable_baselines3.common.callbacks import EvalCallback

    found = next(c for c in callbacks if isinstance(c, EvalCallback))
    successes = found.evaluations_successes or [[np.nan]] * len(found.evaluations_timesteps)
    return pd.DataFrame({
        "phase": "eval", "episode": np.arange(len(found.evaluations_timesteps)),
        "timesteps": found.evaluations_timesteps,
        "eval_success": [float(np.mean(s)) for s in successes],
        "eval_return": [float(np.mean(r)) for r in found.evaluations_results]})


def returns_recorder():
    """An SB3 callback recording each finished training episode's return, as the zoo's
    ``Monitor`` reports it (``info["episode"]["r"]``)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class ReturnRecorder(BaseCallback):
        def __init__(self):
            super().__init__()
            self.returns: list[float] = []

        def _on_step(self) -> bool:
            self.returns += [float(info["episode"]["r"]) for done, info in
                             zip(self.locals["dones"], self.locals["infos"]) if done]
            return True

    return ReturnRecorder()


def train_run(config: ZooConfig, variant: str, run: int) -> tuple[pd.DataFrame, int]:
    """One run through rl_zoo3's ``ExperimentManager``: its training and evaluation rows and its steps."""
    import yaml
    from rl_zoo3.exp_manager import ExperimentManager

    from oymb.experiments.sb3_runner import episode_recorder
    from oymb.integrations.zoo import entry

    seed = config.seed + run
    register_envs(config.env)
    with tempfile.TemporaryDirectory() as folder, contextlib.redirect_stdout(io.StringIO()):
        conf = Path(folder) / "hyperparams.yml"
        conf.write_text(yaml.safe_dump({config.env: entry(config.zoo, config.entry or config.env)}))
        args = argparse.Namespace(algo=config.zoo, env=config.env, seed=seed, n_timesteps=config.timesteps,
                                  eval_freq=config.eval_freq, eval_episodes=config.eval_episodes,
                                  hyperparams={**config.hyperparams, "replay_buffer_class": variant})
        manager = ExperimentManager(
            args, config.zoo, config.env, str(Path(folder) / "logs"), n_timesteps=config.timesteps,
            eval_freq=config.eval_freq, n_eval_episodes=config.eval_episodes, seed=seed, device="cpu",
            env_kwargs=dict(config.env_kwargs),
            hyperparams={**config.hyperparams, "replay_buffer_class": buffer(config, variant)},
            config=str(conf), verbose=0, log_interval=-1)  # the command line's default
        model, _ = manager.setup_experiment()
        record, returns = episode_recorder(), returns_recorder()
        manager.callbacks += [record, returns]
        manager.learn(model)
        evaluated = evaluations(manager.callbacks)
    trained = pd.DataFrame(record.rows, columns=["timesteps", "success", "batch_success", "lam", "batch_real",
                                                 "batch_relabelled", "batch_rest"])
    trained.insert(0, "episode", np.arange(len(trained)))
    trained.insert(0, "phase", "train")
    trained.insert(4, "cumulative_successes", trained.success.cumsum())
    trained.insert(5, "return", returns.returns)
    rows = pd.concat([trained, evaluated], ignore_index=True).reindex(columns=COLUMNS)
    rows.insert(0, "seed", seed)
    rows.insert(0, "run", run)
    rows.insert(0, "variant", variant)
    return rows, int(model.num_timesteps)


def train(config: ZooConfig) -> tuple[pd.DataFrame, int]:
    """Every run of the job under each variant, variant after variant."""
    runs = [train_run(config, variant, run) for variant in config.variants for run in config.run_indices]
    return pd.concat([rows for rows, _ in runs], ignore_index=True), sum(steps for _, steps in runs)
