"""The ``sb3`` runner: one Stable-Baselines3 run per job, HER against OYMB on a goal env.

A study cell with ``runner = "sb3"`` is an ``SB3Config``: an algorithm (DQN, SAC, TD3 or DDPG),
a gymnasium goal env id or SB3's ``BitFlippingEnv``, the HER settings, OYMB's schedule and the
algorithm's own arguments (README.md, "Running a study on a cluster"). Variant ``her`` trains
with SB3's ``HerReplayBuffer``, ``oymb`` with ``oymb.integrations.sb3.OYMBReplayBuffer``; run i is SB3's
``seed + i``. A run's rows are its finished training episodes: when each ended (SB3's
``num_timesteps``, all environments together), its ``info["is_success"]``, the running count
of successes and the make-up of the last minibatch sampled by then (OYMB only).

This module is the root of the SB3 runs' code fingerprint (``oymb.experiments.jobs``), with
``oymb/integrations/sb3.py`` and what they import, plus the SB3 version: it imports nothing of
``oymb`` but what decides a run's rows, and Stable-Baselines3 only when a run starts or a cell is checked.
"""

from __future__ import annotations

import inspect
from dataclasses import asdict, dataclass, field, replace

import numpy as np
import pandas as pd

from oymb.core.checks import check_counts
from oymb.core.registry import load
from oymb.core.variants import VARIANTS as REGISTERED

ALGOS = {"DQN": "discrete", "SAC": "continuous", "TD3": "continuous", "DDPG": "continuous"}
"""The algorithms that take a HER buffer, and the actions each needs."""
VARIANTS = {name: v for name, v in REGISTERED.items() if v.sb3_buffer}
"""The registered variants with a Stable-Baselines3 replay buffer (``oymb.core.variants``)."""
STRATEGIES = ("final", "future", "episode")
REAL_SPLITS = ("pooled", "per-goal")
OYMB_SETTINGS = tuple(dict.fromkeys(name for v in VARIANTS.values() for name in v.sb3_settings))
"""The settings only some variants' buffers read (each entry's ``sb3_settings``): a ``her`` arm is
shared by cells differing in these, and they do not enter its identity."""
SET_BY_RUNNER = {"env", "policy", "replay_buffer_class", "replay_buffer_kwargs", "seed", "device",
                 "verbose", "_init_setup_model", "tensorboard_log"}
"""Algorithm arguments ``algo_kwargs`` may not set: the runner sets them."""
GOAL_KEYS = {"observation", "achieved_goal", "desired_goal"}
ENV_MODULES = ("gymnasium_robotics",)
"""Packages whose envs are registered on demand (gymnasium 1.x needs ``gym.register_envs``)."""


@dataclass(frozen=True)
class SB3Config:
    """One SB3 job: ``runs`` runs from ``first_run`` of every variant, on the same seeds."""

    algo: str
    """DQN, SAC, TD3 or DDPG."""
    env: str
    """A gymnasium env id with a goal-env observation space, or ``BitFlippingEnv``."""
    timesteps: int
    """Environment steps per run (all environments together), SB3's ``total_timesteps``."""
    env_kwargs: dict = field(default_factory=dict)
    n_envs: int = 1
    variants: tuple[str, ...] = ("her", "oymb")
    runs: int = 1
    seed: int = 0
    """Run i is trained with SB3's ``seed=seed + i``."""
    her_strategy: str = "future"
    her_k: int = 4
    """HER's ``n_sampled_goal``."""
    lam: float = 0.25
    delta: float = 1.0
    lam_limit: float | None = None
    real_split: str = "pooled"
    policy: str = "MultiInputPolicy"
    algo_kwargs: dict = field(default_factory=dict)
    """The algorithm's own arguments (learning rate, buffer size, ...)."""
    diagnostics_every: int = 1000
    """Steps per row of the diagnostics file (``DIAGNOSTICS``)."""
    eval_every: int = 0
    """Evaluate the greedy policy every this many steps (all environments together; 0: never), on
    an environment of its own, seeded apart from training's; in the diagnostics file."""
    eval_episodes: int = 10
    """Greedy episodes per evaluation."""
    first_run: int = 0
    """Index of the job's first run (a study splits a cell's runs into jobs itself)."""

    runner = "sb3"

    def __post_init__(self):
        object.__setattr__(self, "variants", tuple(self.variants))
        self.validate()

    def to_dict(self) -> dict:
        return {"runner": self.runner, **asdict(self)}

    @property
    def run_indices(self) -> range:
        return range(self.first_run, self.first_run + self.runs)

    def for_variant(self, variant: str) -> SB3Config:
        """``variant``'s part of this job, with the settings it does not read at their defaults."""
        return replace(self, variants=(variant,), **unread(self, DEFAULTS, variant))

    def read_settings(self) -> dict:
        """What decides this job's runs: every setting but those none of its variants' buffers read."""
        return read_settings(self)

    def validate(self) -> None:
        """Raise ``ValueError`` naming the first bad value and what is accepted."""
        if self.algo not in ALGOS:
            raise ValueError(f"algo must be one of {tuple(ALGOS)}, got {self.algo!r}")
        check_counts(self, ("timesteps", "n_envs", "runs", "her_k", "diagnostics_every", "eval_episodes"),
                     ("seed", "first_run", "eval_every"))
        names = self.variants
        if not names or set(names) - set(VARIANTS) or len(set(names)) < len(names):
            raise ValueError(f"variants must be a non-empty list drawn from {tuple(VARIANTS)} without "
                             f"repeats, got {list(self.variants)!r}")
        for name, accepted in (("her_strategy", STRATEGIES), ("real_split", REAL_SPLITS)):
            if getattr(self, name) not in accepted:
                raise ValueError(f"{name} must be one of {accepted}, got {getattr(self, name)!r}")
        for name in ("lam", "delta", "lam_limit"):
            value = getattr(self, name)
            if value is not None and (not isinstance(value, int | float) or isinstance(value, bool)
                                      or not np.isfinite(value)):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        for name in ("env_kwargs", "algo_kwargs"):
            if not isinstance(getattr(self, name), dict):
                raise ValueError(f"{name} must be a table, got {getattr(self, name)!r}")
        if not 0 <= self.lam <= 1 or self.delta <= 0:
            raise ValueError(f"lam must lie in [0, 1] and delta be > 0, got lam {self.lam!r}, "
                             f"delta {self.delta!r}")

    def check(self) -> None:
        """Validate what needs Stable-Baselines3 and the env itself: the algorithm's arguments,
        a goal env, actions the algorithm can take. ``ValueError`` in one line."""
        algo = algo_class(self.algo)
        accepted = set(inspect.signature(algo).parameters) - SET_BY_RUNNER
        for name in self.algo_kwargs:
            if name not in accepted:
                raise ValueError(f"algo_kwargs: {self.algo} takes no argument {name!r}" +
                                 (" (the runner sets it)" if name in SET_BY_RUNNER else ""))
        env = make_env(self)
        try:
            space = env.observation_space
            if not hasattr(space, "spaces") or not GOAL_KEYS <= set(space.spaces) or \
                    not env.has_wrapper_attr("compute_reward"):
                raise ValueError(f"env {self.env!r} is not a goal env (a Dict observation of "
                                 f"{', '.join(sorted(GOAL_KEYS))} and compute_reward)")
            from gymnasium import spaces

            discrete = isinstance(env.action_space, spaces.Discrete)
            if discrete != (ALGOS[self.algo] == "discrete"):
                kind = "discrete" if discrete else "continuous"
                raise ValueError(f"{self.algo} needs {ALGOS[self.algo]} actions; env {self.env!r} "
                                 f"with {self.env_kwargs} has {kind} ones")
        finally:
            env.close()


DEFAULTS = SB3Config("DQN", "BitFlippingEnv", 1)


def unread(config, defaults, variant: str) -> dict:
    """The settings of ``OYMB_SETTINGS`` that ``variant``'s buffer does not read, at their defaults."""
    return {name: getattr(defaults, name) for name in OYMB_SETTINGS
            if name not in VARIANTS[variant].sb3_settings}


def read_settings(config) -> dict:
    """``config.to_dict()`` without the settings none of its variants' buffers reads, numbers of
    ``NUMBERS`` as floats (8 and 8.0 are one setting)."""
    read = {name for v in config.variants for name in VARIANTS[v].sb3_settings}
    found = {k: v for k, v in config.to_dict().items() if k not in OYMB_SETTINGS or k in read}
    return {k: float(v) if k in NUMBERS and isinstance(v, int) and not isinstance(v, bool) else v
            for k, v in found.items()}


NUMBERS = ("lam", "delta", "lam_limit")
"""The settings that are numbers (the others are counts, names or tables)."""


def from_spec(spec: dict) -> SB3Config:
    """The ``SB3Config`` a study cell's table describes (``ValueError`` or ``TypeError``)."""
    keys = [f.name for f in SB3Config.__dataclass_fields__.values() if f.name != "first_run"]
    bad = set(spec) - set(keys)
    if bad:
        raise ValueError(f"unknown key {sorted(bad)[0]!r}; an sb3 cell takes {sorted(keys)}")
    for name in ("algo", "env", "timesteps"):
        if name not in spec:
            raise ValueError(f"no {name}")
    config = SB3Config(**spec)
    config.check()
    return config


def from_dict(values: dict) -> SB3Config:
    return SB3Config(**{k: v for k, v in values.items() if k != "runner"})


def algo_class(name: str):
    try:
        import stable_baselines3
    except ImportError:
        raise ValueError("sb3 cells need Stable-Baselines3: pip install -e '.[sb3]'") from None
    return getattr(stable_baselines3, name)


def make_env(config: SB3Config):
    """One of the run's environments (``BitFlippingEnv`` or ``gymnasium.make``); never rendered."""
    import gymnasium as gym

    if config.env == "BitFlippingEnv":
        from stable_baselines3.common.envs import BitFlippingEnv

        return BitFlippingEnv(**config.env_kwargs)
    from oymb.envs.tasks import TASKS, goal_env_id

    as_task = {t.env_id: goal_env_id(t.name) for t in TASKS.values() if t.env_id.startswith("oymb/")}
    if config.env in as_task:  # a project env: as the lockstep trainer runs it, a goal env
        return gym.make(as_task[config.env], **config.env_kwargs)
    if config.env not in gym.registry:
        for module in ENV_MODULES:
            try:
                gym.register_envs(__import__(module))
            except ImportError:
                pass
    try:
        return gym.make(config.env, **config.env_kwargs)
    except gym.error.Error as e:
        raise ValueError(f"env {config.env!r}: {e}") from None


def buffer(config: SB3Config, variant: str) -> tuple[type, dict]:
    """The replay buffer class and arguments of ``variant``, counting successes (``counting``)."""
    kwargs = {"n_sampled_goal": config.her_k, "goal_selection_strategy": config.her_strategy}
    entry = VARIANTS[variant]
    return counting(load(entry.sb3_buffer)), {**kwargs, **{k: getattr(config, k) for k in entry.sb3_settings}}


DIAGNOSTICS = ["variant", "run", "timesteps", "samples", "distinct_share", "real_reuse_mean",
               "real_reuse_max", "relabelled_reuse_mean", "relabelled_reuse_max", "real_pool",
               "relabelled_pool", "valid",
               "td_real", "td_relabelled", "td_rest", "eval_success", "eval_return"]
"""Per window of ``diagnostics_every`` steps, as the lockstep diagnostics (``oymb.training.instruments``)
over minibatches: the share of distinct stored transitions in a minibatch, draws per distinct
transition of each success pool (OYMB only), the pools and the drawable transitions at its end,
and, for DQN, the mean |TD error| of each part of the batch (computed before the update, from the
networks the update uses); and with ``eval_every``, at the windows that end on an evaluation, the
greedy policy's success rate and mean return."""


def counting(buffer_class: type) -> type:
    """``buffer_class`` that also counts the successful tuples of its minibatches (reward equal
    to that of reaching the goal exactly, ``compute_reward(g, g)``, the test ``OYMBReplayBuffer``
    uses): how dense in successes HER's own batches are, and keeps its diagnostics (``DIAGNOSTICS``).
    It draws nothing, so every batch is the one ``buffer_class`` draws."""

    class Counting(buffer_class):
        model = None
        """The algorithm whose networks the TD errors are computed with (set after it is built)."""

        def sample(self, batch_size, env=None):
            self._stored = []
            samples = super().sample(batch_size, env)
            goals = samples.observations["desired_goal"].cpu().numpy()
            success = self.env.env_method("compute_reward", goals, goals, [{}] * len(goals), indices=[0])[0]
            rewards = samples.rewards.cpu().numpy().reshape(-1)
            self.drawn_successes = getattr(self, "drawn_successes", 0) + int((rewards == success).sum())
            self.drawn = getattr(self, "drawn", 0) + len(rewards)
            self._diagnose(samples)
            return samples

        def _get_real_samples(self, batch_indices, env_indices, env=None):
            self._stored.append(np.asarray(batch_indices) * self.n_envs + np.asarray(env_indices))
            return super()._get_real_samples(batch_indices, env_indices, env)

        def _get_virtual_samples(self, batch_indices, env_indices, env=None):
            self._stored.append(np.asarray(batch_indices) * self.n_envs + np.asarray(env_indices))
            return super()._get_virtual_samples(batch_indices, env_indices, env)

        def _diagnose(self, samples) -> None:
            window = self.__dict__.setdefault("window", {"samples": 0, "distinct": 0.0, "real": [],
                                                          "relabelled": [], "td": np.zeros(6)})
            made = getattr(self, "last_composition", None)
            pooled = getattr(self, "last_indices", {})
            parts = {name: pooled[name][0] * self.n_envs + pooled[name][1] for name in ("real", "relabelled")
                     if name in pooled}
            every = np.concatenate([*self._stored, parts.get("relabelled", np.zeros(0, np.int64))])
            window["samples"] += 1
            window["distinct"] += len(np.unique(every)) / max(len(every), 1)
            for name, flat in parts.items():
                window[name].append(flat)
            errors = self._td_errors(samples)
            if errors is not None:
                n_real = made.real if made is not None else 0
                n_relabelled = made.relabelled if made is not None else 0
                for k, part in enumerate((slice(0, n_real), slice(n_real, n_real + n_relabelled),
                                          slice(n_real + n_relabelled, None))):
                    window["td"][2 * k] += errors[part].sum()
                    window["td"][2 * k + 1] += len(errors[part])

        def _td_errors(self, samples) -> np.ndarray | None:
            model = self.model
            if model is None or not hasattr(model, "q_net_target"):
                return None
            import torch as th

            with th.no_grad():
                q = model.q_net(samples.observations).gather(1, samples.actions.long()).reshape(-1)
                following = model.q_net_target(samples.next_observations).max(dim=1).values
                kept = 1 - samples.dones.reshape(-1)
                target = samples.rewards.reshape(-1) + kept * model.gamma * following
            return (q - target).abs().cpu().numpy()

        def diagnostics_row(self) -> dict:
            """The window's row (and a fresh window)."""
            window = self.__dict__.pop("window", {"samples": 0, "distinct": 0.0, "real": [], "relabelled": [],
                                                  "td": np.zeros(6)})
            row = {"samples": window["samples"],
                   "distinct_share": window["distinct"] / window["samples"] if window["samples"] else np.nan}
            for name in ("real", "relabelled"):
                drawn = np.concatenate(window[name]) if window[name] else np.zeros(0, np.int64)
                counts = np.unique(drawn, return_counts=True)[1]
                row[f"{name}_reuse_mean"] = counts.mean() if len(counts) else np.nan
                row[f"{name}_reuse_max"] = counts.max() if len(counts) else np.nan
            real, relabelled = self.pool_sizes() if hasattr(self, "pool_sizes") else (np.nan, np.nan)
            row |= {"real_pool": real, "relabelled_pool": relabelled,
                    "valid": int((self.ep_length > 0).sum())}
            td = window["td"]
            row |= {f"td_{name}": td[2 * k] / td[2 * k + 1] if td[2 * k + 1] else np.nan
                    for k, name in enumerate(("real", "relabelled", "rest"))}
            return row

    Counting.__name__ = Counting.__qualname__ = buffer_class.__name__
    return Counting


EVAL_SEED = 1_000_003
"""The evaluation env of run i is seeded ``seed + i + EVAL_SEED``, apart from every training seed."""


def greedy_evaluation(config: SB3Config, run: int):
    """``evaluate(model)``: the greedy policy on an environment of its own (one, seeded once, then
    played on), over ``eval_episodes`` episodes: success rate (``is_success`` at each episode's end)
    and mean return. It draws from no training stream: a run's rows are the same with it on or off."""
    from stable_baselines3.common.evaluation import evaluate_policy
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    env = DummyVecEnv([lambda: Monitor(make_env(config))])
    env.seed(config.seed + run + EVAL_SEED)

    def evaluate(model) -> tuple[float, float]:
        ended = []

        def note(local, _):
            if local["done"]:
                ended.append(bool(local["info"].get("is_success", False)))

        returns, _ = evaluate_policy(model, env, config.eval_episodes, deterministic=True,
                                     return_episode_rewards=True, callback=note)
        return float(np.mean(ended[: config.eval_episodes])), float(np.mean(returns))

    return evaluate


def diagnostics_recorder(every: int, evaluate=None, eval_every: int = 0):
    """An SB3 callback taking the buffer's diagnostics row every ``every`` steps (all environments
    together) and at the end; with ``evaluate`` (the model -> (success rate, mean return)), an
    evaluation every ``eval_every`` steps, which ends a window."""
    from stable_baselines3.common.callbacks import BaseCallback

    class DiagnosticsRecorder(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rows: list[dict] = []
            self.next, self.next_eval = every, eval_every or None

        def _take(self, evaluation=(np.nan, np.nan)) -> None:
            self.rows.append({"timesteps": self.num_timesteps, **self.model.replay_buffer.diagnostics_row(),
                              "eval_success": evaluation[0], "eval_return": evaluation[1]})

        def _on_step(self) -> bool:
            if self.next_eval is not None and self.num_timesteps >= self.next_eval:
                self._take(evaluate(self.model))
                self.next_eval += eval_every
                self.next = self.num_timesteps + every
            elif self.num_timesteps >= self.next:
                self._take()
                self.next += every
            return True

        def _on_training_end(self) -> None:
            if not self.rows or self.rows[-1]["timesteps"] != self.num_timesteps:
                self._take()

    return DiagnosticsRecorder()


def episode_recorder():
    """An SB3 callback recording each finished training episode (in environment order within a
    step): the steps so far, ``is_success``, the share of successful tuples in the minibatches
    drawn since the previous episode ended (NaN before learning starts) and the buffer's last
    minibatch make-up."""
    from stable_baselines3.common.callbacks import BaseCallback

    class EpisodeRecorder(BaseCallback):
        def __init__(self):
            super().__init__()
            self.rows: list[dict] = []
            self.counted = (0, 0)  # the buffer's (successes, tuples) drawn at the last episode end

        def _on_step(self) -> bool:
            buffer = self.model.replay_buffer
            made = getattr(buffer, "last_composition", None)
            for done, info in zip(self.locals["dones"], self.locals["infos"]):
                if done:
                    counted = (getattr(buffer, "drawn_successes", 0), getattr(buffer, "drawn", 0))
                    drawn = counted[1] - self.counted[1]
                    share = (counted[0] - self.counted[0]) / drawn if drawn else float("nan")
                    self.counted = counted
                    row = {"timesteps": self.num_timesteps, "success": int(bool(info["is_success"])),
                           "batch_success": share}
                    if made is not None:
                        row |= {"lam": buffer.lam, "batch_real": made.real,
                                "batch_relabelled": made.relabelled, "batch_rest": made.rest}
                    self.rows.append(row)
            return True

    return EpisodeRecorder()


def train_run(config: SB3Config, variant: str, run: int) -> tuple[pd.DataFrame, int]:
    """One run's rows (variant, run, seed, episode, timesteps, success, cumulative_successes,
    batch_success and, for OYMB, lambda and the last minibatch's real, relabelled and other
    tuples) and its steps."""
    from stable_baselines3.common.env_util import make_vec_env

    buffer_class, buffer_kwargs = buffer(config, variant)
    env = make_vec_env(lambda: make_env(config), config.n_envs)
    try:
        model = algo_class(config.algo)(
            config.policy, env, replay_buffer_class=buffer_class, replay_buffer_kwargs=buffer_kwargs,
            seed=config.seed + run, device="cpu", **config.algo_kwargs)
        model.replay_buffer.model = model
        evaluate = greedy_evaluation(config, run) if config.eval_every else None
        record = episode_recorder()
        diagnosed = diagnostics_recorder(config.diagnostics_every, evaluate, config.eval_every)
        model.learn(total_timesteps=config.timesteps, callback=[record, diagnosed])
    finally:
        env.close()
    rows = pd.DataFrame(record.rows, columns=["timesteps", "success", "batch_success", "lam",
                                              "batch_real", "batch_relabelled", "batch_rest"])
    rows.insert(0, "episode", np.arange(len(rows)))
    rows.insert(0, "seed", config.seed + run)
    rows.insert(0, "run", run)
    rows.insert(0, "variant", variant)
    rows.insert(6, "cumulative_successes", rows.success.cumsum())
    diagnostics = pd.DataFrame([{"variant": variant, "run": run, **r} for r in diagnosed.rows],
                               columns=DIAGNOSTICS)
    return rows, int(model.num_timesteps), diagnostics


def train(config: SB3Config) -> tuple[pd.DataFrame, int, pd.DataFrame]:
    """Every run of the job under each variant, variant after variant: the rows, the environment
    steps taken and the diagnostics (``DIAGNOSTICS``)."""
    runs = [train_run(config, variant, run) for variant in config.variants for run in config.run_indices]
    return (pd.concat([rows for rows, _, _ in runs], ignore_index=True), sum(steps for _, steps, _ in runs),
            pd.concat([d for _, _, d in runs], ignore_index=True))
