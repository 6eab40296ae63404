"""Jobs: what ``train`` and a study both mean by a job, whatever runs it.

A job is a config and the *runner* that trains it: ``lockstep`` (a ``TrainConfig``, today's
trainer, every variant in lockstep), ``sb3`` (an ``oymb.experiments.sb3_runner.SB3Config``: one
Stable-Baselines3 run per seed) or ``zoo`` (an ``oymb.experiments.zoo_runner.ZooConfig``: one
rl-baselines3-zoo run per seed). A config names its runner (``config.runner``; a
``TrainConfig`` has none and is ``lockstep``). Its *identity* is its config and its runner's
code fingerprint: a saved result is reused only when both match. A runner is one small object
here: how a cell's table becomes its config, the config's part for one variant (an *arm*, with
the settings that variant ignores at their defaults), a job of some of an arm's runs, how much
work a job is, and its training. SB3 is imported only by the ``sb3`` runner, when a study has
SB3 cells.
"""

from __future__ import annotations

import contextlib
import json
import resource
import socket
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd

from oymb.experiments.provenance import code_fingerprint, sources_fingerprint
from oymb.experiments.result_files import csv_bytes
from oymb.training.config import ResolvedConfig, TrainConfig, replace_config, settings

JOB_THREADS = 1
"""Torch threads of a job in a study (one job per CPU)."""


class Lockstep:
    """Today's trainer: a job is some runs of every variant of a ``TrainConfig``, in lockstep."""

    name = "lockstep"
    keys = {s.name for s in settings() if s.study}
    """What a cell may set (every ``TrainConfig`` setting but ``first_run``)."""
    sort = ["variant", "run", "episode"]

    def from_spec(self, spec: dict) -> ResolvedConfig:
        bad = set(spec) - self.keys
        if bad:
            raise ValueError(f"unknown key {sorted(bad)[0]!r}; expected one of {sorted(self.keys)}")
        if "task" not in spec:
            raise ValueError("no task")
        if "variants" in spec:
            if not isinstance(spec["variants"], list):
                raise ValueError(f"variants must be a list, got {spec['variants']!r}")
            spec = {**spec, "variants": tuple(spec["variants"])}
        return TrainConfig(**spec).resolve()

    def from_dict(self, values: dict) -> ResolvedConfig:
        return TrainConfig(**{**values, "variants": tuple(values["variants"])}).resolve()

    def defaults(self, config: ResolvedConfig) -> dict:
        """The settings of ``config``'s task and variants at their defaults."""
        return TrainConfig(config.task, variants=config.variants).resolve().read_settings()

    def arm(self, config: ResolvedConfig, variant: str) -> ResolvedConfig:
        """``variant``'s part of ``config``, from run 0 (HER's runs ignore lambda's schedule)."""
        return replace_config(config.for_variant(variant), first_run=0)

    def job(self, arm: ResolvedConfig, first_run: int, runs: int) -> ResolvedConfig:
        return replace_config(arm, first_run=first_run, runs=runs)

    def label(self, arm: ResolvedConfig) -> str:
        return arm.task

    def chunk(self, chunk_runs: int) -> int:
        return chunk_runs

    def cost(self, config: ResolvedConfig) -> int:
        """The most agent-steps the job can take (every episode to its time limit)."""
        return config.runs * config.episodes * config.spec.episode_length

    def steps(self, frame: pd.DataFrame) -> int:
        return int(frame.steps.sum())

    def train(self, config: ResolvedConfig) -> tuple[pd.DataFrame, int, pd.DataFrame | None]:
        """The job's rows, its agent-steps and its diagnostics (``oymb.training.instruments``)."""
        from oymb.training.trainer import LockstepTrainer

        trainer = LockstepTrainer(config)
        try:
            frame = trainer.run()
        finally:
            trainer.close()
        return frame, self.steps(frame), trainer.diagnostics_frame()

    def fingerprint(self, config) -> str:
        """The trainer's code and that of the job's own variants (``code_fingerprint``)."""
        return code_fingerprint(config.variants)


class SB3:
    """One Stable-Baselines3 run per job (``oymb.experiments.sb3_runner``)."""

    name = "sb3"
    sort = ["variant", "run", "episode"]

    def from_spec(self, spec: dict):
        from oymb.experiments import sb3_runner

        return sb3_runner.from_spec(spec)

    def from_dict(self, values: dict):
        from oymb.experiments import sb3_runner

        return sb3_runner.from_dict(values)

    def defaults(self, config) -> dict:
        """The settings of ``config``'s algorithm, env and variants at their defaults."""
        from dataclasses import fields

        required = {f.name: getattr(config, f.name) for f in fields(config)
                    if f.name in ("algo", "env", "timesteps", "zoo")}
        return type(config)(**required, variants=config.variants).read_settings()

    def arm(self, config, variant: str):
        return replace(config.for_variant(variant), first_run=0)

    def job(self, arm, first_run: int, runs: int):
        return replace(arm, first_run=first_run, runs=runs)

    def label(self, arm) -> str:
        return folder_name(f"{arm.algo}-{arm.env}")

    def chunk(self, chunk_runs: int) -> int:
        return 1

    def cost(self, config) -> int:
        return config.runs * config.timesteps * len(config.variants)

    def steps(self, frame: pd.DataFrame) -> int:
        """The steps up to each run's last finished episode."""
        return int(frame.groupby(["variant", "run"]).timesteps.max().sum())

    def train(self, config) -> tuple[pd.DataFrame, int, pd.DataFrame | None]:
        from oymb.experiments import sb3_runner

        return sb3_runner.train(config)

    def fingerprint(self, config) -> str:
        return sources_fingerprint("experiments.sb3_runner", ("stable-baselines3",), config.variants,
                                   "sb3_buffer")


class Zoo(SB3):
    """One rl-baselines3-zoo run per job, at the zoo's own settings (``oymb.experiments.zoo_runner``)."""

    name = "zoo"
    EVALUATED = ("policy_kwargs", "replay_buffer_kwargs", "normalize", "monitor_kwargs")
    """Entry keys whose string values the zoo evaluates as Python."""
    REFUSED = {"n_timesteps": "set timesteps instead",
               "env_kwargs": "set the cell's env_kwargs, which the evaluation env receives too"}

    def from_spec(self, spec: dict):
        """A zoo cell's config, refusing (one line) what the zoo would take but the run would not
        show: OYMB's settings inside the buffer's arguments (they would override the cell's and its
        identity), keys that duplicate the cell's, values the zoo cannot evaluate, an env id
        outside ``oymb.integrations.zoo.ENTRIES`` and OYMB settings ``OYMBReplayBuffer`` refuses."""
        from oymb.experiments import zoo_runner
        from oymb.integrations.zoo import ENTRIES

        if "env" in spec and spec["env"] not in ENTRIES and not spec.get("entry"):
            raise ValueError(f"env must be one of the ids the zoo's goal entries are mapped to, "
                             f"{sorted(ENTRIES)}, or name the entry it takes (entry = ...); "
                             f"got {spec['env']!r}")
        if spec.get("entry") and spec["entry"] not in ENTRIES:
            raise ValueError(f"entry must be one of {sorted(ENTRIES)}; got {spec['entry']!r}")
        hyperparams = spec.get("hyperparams", {})  # not a table: ZooConfig says so below
        for key, value in hyperparams.items() if isinstance(hyperparams, dict) else ():
            if key in self.REFUSED:
                raise ValueError(f"hyperparams: {key} is not accepted ({self.REFUSED[key]})")
            named = evaluated_keywords(key, value) if key in self.EVALUATED else set()
            inside = sorted(named & set(zoo_runner.OYMB_SETTINGS)) if key == "replay_buffer_kwargs" else []
            if inside:
                raise ValueError(f"hyperparams: replay_buffer_kwargs may not set {inside[0]}; set it on "
                                 "the cell")
        return zoo_runner.from_spec(spec)

    def from_dict(self, values: dict):
        from oymb.experiments import zoo_runner

        return zoo_runner.from_dict(values)

    def label(self, arm) -> str:
        return folder_name(f"zoo-{arm.zoo}-{arm.env}")

    def cost(self, config) -> int:
        """Steps: the cell's, or its entry's ``n_timesteps``."""
        from oymb.integrations.zoo import entry

        steps = config.timesteps or int(entry(config.zoo, config.entry or config.env)["n_timesteps"])
        return config.runs * steps * len(config.variants)

    def steps(self, frame: pd.DataFrame) -> int:
        return int(frame[frame.phase == "train"].groupby(["variant", "run"]).timesteps.max().sum())

    def train(self, config) -> tuple[pd.DataFrame, int, pd.DataFrame | None]:
        from oymb.experiments import zoo_runner

        return (*zoo_runner.train(config), None)

    def fingerprint(self, config) -> str:
        return sources_fingerprint("experiments.zoo_runner", ("stable-baselines3", "sb3-contrib", "rl_zoo3"),
                                   config.variants, "sb3_buffer")


def folder_name(text: str) -> str:
    """``text`` with every character a folder name should not hold replaced by ``_``."""
    return "".join(c if c.isalnum() or c in "._-" else "_" for c in text)


def evaluated_keywords(key: str, value) -> set[str]:
    """The keyword names of a ``dict(...)`` the zoo would evaluate (or of a table), read without
    evaluating it; ``ValueError`` in one line for a string that is not such a call."""
    if isinstance(value, dict):
        return set(value)
    if not isinstance(value, str):
        return set()
    import ast

    try:
        call = ast.parse(value.strip(), mode="eval").body
    except SyntaxError:
        raise ValueError(f"hyperparams: {key} {value!r} is not a Python expression the zoo can "
                         "evaluate") from None
    if isinstance(call, ast.Call) and isinstance(call.func, ast.Name) and call.func.id == "dict":
        return {k.arg for k in call.keywords if k.arg}
    return set()


RUNNERS = {runner.name: runner for runner in (Lockstep(), SB3(), Zoo())}


def runner_of(config) -> Lockstep | SB3 | Zoo:
    return RUNNERS[getattr(config, "runner", "lockstep")]


def identity(config) -> dict:
    """What a saved result or checkpoint must match to be reused (as it reads back from a file):
    the settings its runs read (``read_settings``: not those only other variants read), its
    code (its runner's and its own variants', ``fingerprint``) and the float kernels it ran on
    (``oymb.kernels``)."""
    from oymb.kernels import kernel_settings

    same = {"config": config.read_settings(), "code_fingerprint": runner_of(config).fingerprint(config),
            "kernels": kernel_settings()}
    return json.loads(json.dumps(same, default=list))


def same_job(meta: Path, config) -> bool | None:
    """Whether the JSON ``meta`` records this job (None: there is no ``meta``; False: another
    config or code, or a JSON that cannot be read)."""
    if not Path(meta).exists():
        return None
    try:
        saved = json.loads(Path(meta).read_text())
        same = identity(config)
        return {k: saved.get(k) for k in same} == same
    except (OSError, ValueError, AttributeError):
        return False


IDENTITY_WORDS = {"config": "settings", "code_fingerprint": "training code", "kernels": "float kernels"}
"""How an error names each part of ``identity`` that differs."""


def differences(meta: Path, config) -> str:
    """What of ``identity(config)`` the JSON ``meta`` records otherwise, in words (the float
    kernels with both settings, since a process that imported numpy or torch before ``oymb``
    runs on unpinned ones); "" where it records this job."""
    try:
        saved = json.loads(Path(meta).read_text())
    except (OSError, ValueError):
        return "an unreadable record"
    same = identity(config)
    differing = [k for k in same if saved.get(k) != same[k]]
    words = [IDENTITY_WORDS[k] for k in differing]
    if "kernels" in differing:  # the last of identity's keys
        recorded = (saved.get("kernels") or {}).get("mode", "unrecorded")
        words[-1] += (f" (recorded {recorded}, this process {same['kernels']['mode']}: import oymb "
                      "before numpy, pandas or torch)")
    return ", ".join(words)


@dataclass(frozen=True)
class Job:
    arm: str
    """The folder of the arm whose runs it holds."""
    config: object
    """Its runs: a ``TrainConfig`` or an ``SB3Config`` of one variant."""

    @property
    def name(self) -> str:
        return f"runs-{self.config.first_run:04d}-{self.config.first_run + self.config.runs - 1:04d}"

    @property
    def cost(self) -> int:
        return runner_of(self.config).cost(self.config)


def reset_peak_memory() -> None:
    """Count this process's peak resident memory afresh from here (Linux's ``clear_refs``), so
    a job in a reused Ray worker reports its own peak; elsewhere the peak stays the worker's."""
    try:
        Path("/proc/self/clear_refs").write_text("5")
    except OSError:
        pass


def peak_memory_mib() -> float:
    """This process's peak resident memory since ``reset_peak_memory`` (else since it started)."""
    try:
        status = Path("/proc/self/status").read_text()
    except OSError:  # not Linux: the lifetime peak (bytes on macOS, KiB elsewhere)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        return round(peak / (1024 * 1024 if sys.platform == "darwin" else 1024), 1)
    (line,) = (line for line in status.splitlines() if line.startswith("VmHWM:"))
    return round(int(line.split()[1]) / 1024, 1)


@contextlib.contextmanager
def own_tempdir():
    """The process's temporary directory moved, for the block, to a new folder of its own, removed
    after it with whatever was written there: SB3's logger makes a folder per model under the
    temporary directory (``SB3-<time>``) and never removes it, one a job."""
    before = tempfile.tempdir
    with tempfile.TemporaryDirectory(prefix="oymb-job-") as folder:
        tempfile.tempdir = folder
        try:
            yield Path(folder)
        finally:
            tempfile.tempdir = before


def run_job(values: dict) -> dict:
    """Train the job whose config is ``values`` (a Ray task's body, one torch thread): its CSV
    bytes, where it ran (host, node, CPU), its time, steps and peak memory, its code fingerprint
    and the kernels it ran on."""
    import torch

    from oymb.kernels import cpu, kernel_settings

    runner = RUNNERS[values.get("runner", "lockstep")]
    torch.set_num_threads(JOB_THREADS)
    reset_peak_memory()
    started = time.monotonic()
    config = runner.from_dict(values)
    with own_tempdir():  # nothing a library writes there outlives the job
        frame, steps, diagnostics = runner.train(config)
    import ray

    node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else "local"
    return {"csv": csv_bytes(frame), "diagnostics": None if diagnostics is None else csv_bytes(diagnostics),
            "host": socket.gethostname(), "node": node,
            "wall_time_s": round(time.monotonic() - started, 2), "agent_steps": steps,
            "peak_rss_mib": peak_memory_mib(),
            "code_fingerprint": runner.fingerprint(config), "kernels": kernel_settings(), "cpu": cpu()}
