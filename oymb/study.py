"""Studies: cells of tasks x settings x seeds in a TOML file, run as lockstep jobs on Ray.

A study file names its cells (README.md, "Running a study on a cluster", shows one). Every
cell is split into jobs of at most ``chunk_runs`` runs (``first_run`` .. ``first_run + runs -
1``), and each job runs as a Ray task with one CPU and one torch thread. Without an address
Ray starts on this machine, listening on loopback only; with one (``--address`` or
``RAY_ADDRESS``) it joins that cluster. Jobs send their rows back to the driver, which
writes each finished job under ``<out>/<cell>/jobs/`` and, once a cell is complete, its tidy
CSV and JSON in ``<out>/<cell>/``, all atomically; running the same command again skips what
is finished. Ray retries a job whose worker or node dies; a job is deterministic, so the retry
gives the same rows.
"""

from __future__ import annotations

import json
import os
import re
import socket
import time
import tomllib
from dataclasses import dataclass, replace
from pathlib import Path

import pandas as pd
from tqdm.auto import tqdm

from oymb.config import TrainConfig
from oymb.lock import FolderLock
from oymb.provenance import code_fingerprint, provenance
from oymb.result_files import csv_bytes, read_verified_csv, write_result

CELL_KEYS = {"task", "variants", "runs", "episodes", "seed", "lam", "delta", "lam_limit",
             "her_strategy", "her_k", "epsilon_horizon"}
"""What a cell may set; everything else takes the task table's value."""
CELL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
LOCAL_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
"""Environment for an embedded Ray instance: with it Ray binds 127.0.0.1, not the network."""


class StudyError(Exception):
    """A study file or folder that cannot be used; the message names the bad value."""


@dataclass(frozen=True)
class Cell:
    name: str
    config: TrainConfig
    """The cell's whole job, resolved."""


@dataclass(frozen=True)
class Job:
    cell: str
    config: TrainConfig
    """One chunk of the cell's runs."""

    @property
    def name(self) -> str:
        return f"runs-{self.config.first_run:04d}-{self.config.first_run + self.config.runs - 1:04d}"


def load_study(path: Path | str) -> list[Cell]:
    """The cells of study file ``path``; ``StudyError`` (one line) for anything wrong in it."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except OSError as e:
        raise StudyError(f"cannot read study file {path}: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise StudyError(f"{path} is not valid TOML: {e}") from None
    unknown = set(data) - {"cells"}
    if unknown:
        raise StudyError(
            f"{path}: unknown top-level key {sorted(unknown)[0]!r}; expected [cells.NAME] tables"
        )
    cells = data.get("cells")
    if not isinstance(cells, dict) or not cells:
        raise StudyError(f"{path}: no cells; add at least one [cells.NAME] table")
    found = []
    for name, spec in cells.items():
        where = f"{path}: cell {name!r}"
        if not CELL_NAME.match(name):
            raise StudyError(f"{where}: a cell name may hold letters, digits, '.', '_' and '-' only")
        if not isinstance(spec, dict):
            raise StudyError(f"{where} must be a table of settings")
        bad = set(spec) - CELL_KEYS
        if bad:
            raise StudyError(f"{where}: unknown key {sorted(bad)[0]!r}; expected one of {sorted(CELL_KEYS)}")
        if "task" not in spec:
            raise StudyError(f"{where}: no task")
        settings = {**spec}
        if "variants" in settings:
            if not isinstance(settings["variants"], list):
                raise StudyError(f"{where}: variants must be a list, got {settings['variants']!r}")
            settings["variants"] = tuple(settings["variants"])
        try:
            config = TrainConfig(**settings).resolve()
        except (ValueError, TypeError) as e:
            raise StudyError(f"{where}: {e}") from None
        found.append(Cell(name, config))
    return found


def split(cell: Cell, chunk_runs: int) -> list[Job]:
    """The cell's runs in jobs of at most ``chunk_runs`` runs, each seeded as in the whole."""
    config = cell.config
    return [Job(cell.name, replace(config, first_run=first, runs=min(chunk_runs, config.runs - first)))
            for first in range(0, config.runs, chunk_runs)]


def run_job(config: dict) -> dict:
    """Train one job (a Ray task's body): its CSV bytes, where it ran and how long it took."""
    import torch

    from oymb.trainer import LockstepTrainer

    torch.set_num_threads(1)
    started = time.monotonic()
    trainer = LockstepTrainer(TrainConfig(**{**config, "variants": tuple(config["variants"])}))
    try:
        frame = trainer.run()
    finally:
        trainer.close()
    import ray

    node = ray.get_runtime_context().get_node_id() if ray.is_initialized() else "local"
    return {"csv": csv_bytes(frame), "host": socket.gethostname(), "node": node,
            "wall_time_s": round(time.monotonic() - started, 2), "agent_steps": int(frame.steps.sum()),
            "code_fingerprint": code_fingerprint()}


def job_identity(job: Job) -> dict:
    return json.loads(json.dumps({"config": job.config.to_dict(), "code_fingerprint": code_fingerprint()}))


def finished_job(out: Path, job: Job) -> bool:
    """Whether ``job``'s rows are already in ``out`` (same config and training code)."""
    csv, meta = job_paths(out, job)
    if not meta.exists():
        return False
    saved = json.loads(meta.read_text())
    if {k: saved.get(k) for k in ("config", "code_fingerprint")} != job_identity(job):
        raise StudyError(f"{meta} holds a job of another config or training code; use another --out")
    read_verified_csv(csv, meta)
    return True


def job_paths(out: Path, job: Job) -> tuple[Path, Path]:
    folder = out / job.cell / "jobs"
    return folder / f"{job.name}.csv", folder / f"{job.name}.json"


def write_cell(out: Path, cell: Cell, jobs: list[Job]) -> None:
    """The cell's tidy CSV and JSON from its finished jobs."""
    frames, made = [], []
    for job in jobs:
        csv, meta = job_paths(out, job)
        frames.append(read_verified_csv(csv, meta))
        saved = json.loads(meta.read_text())
        made.append({"job": job.name,
                     **{k: saved[k] for k in ("host", "node", "wall_time_s", "agent_steps")}})
    frame = pd.concat(frames).sort_values(["variant", "run", "episode"], kind="stable")
    write_result(out / cell.name / f"{cell.name}.csv", out / cell.name / f"{cell.name}.json",
                 frame.reset_index(drop=True), {
                     "config": cell.config.to_dict(), "code_fingerprint": code_fingerprint(),
                     "provenance": provenance(), "jobs": made,
                     "wall_time_s": round(sum(m["wall_time_s"] for m in made), 1),
                     "agent_steps": int(frame.steps.sum()),
                 })


def connect(address: str | None) -> None:
    """Join the cluster at ``address`` (or ``RAY_ADDRESS``), else start Ray on this machine."""
    import ray

    if ray.is_initialized():
        return
    if address or os.environ.get("RAY_ADDRESS"):
        ray.init(address=address, log_to_driver=False)
    else:
        os.environ.update(LOCAL_ONLY)
        ray.init(include_dashboard=False, log_to_driver=False)


def run_study(path: Path | str, out: Path | str, address: str | None = None, chunk_runs: int = 10,
              progress: bool | None = None) -> dict[str, pd.DataFrame]:
    """Run every unfinished job of the study in ``path`` into ``out``; the cells' results."""
    import ray

    if not isinstance(chunk_runs, int) or chunk_runs <= 0:
        raise StudyError(f"--chunk-runs must be a positive integer, got {chunk_runs!r}")
    cells = load_study(path)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"--out {str(out)!r} is not a writable directory ({e.strerror})") from None
    with FolderLock(out, "study", "running a study"):
        plan = {cell.name: split(cell, chunk_runs) for cell in cells}
        todo = [job for jobs in plan.values() for job in jobs if not finished_job(out, job)]
        total = sum(len(jobs) for jobs in plan.values())
        if todo:
            connect(address)
            remote = ray.remote(num_cpus=1, max_retries=5)(run_job)
            pending = {remote.remote(job.config.to_dict()): job for job in todo}
            steps, started = 0, time.monotonic()
            with tqdm(total=total, initial=total - len(todo), desc="study", unit="job",
                      disable=None if progress is None else not progress) as bar:
                while pending:
                    ready, _ = ray.wait(list(pending), num_returns=1)
                    job = pending.pop(ready[0])
                    result = ray.get(ready[0])
                    (out / job.cell / "jobs").mkdir(parents=True, exist_ok=True)
                    csv, meta = job_paths(out, job)
                    data = result.pop("csv")
                    write_result(csv, meta, data, {**job_identity(job), **result})
                    steps += result["agent_steps"]
                    bar.update(1)
                    rate = round(steps / (time.monotonic() - started))
                    bar.set_postfix(agent_steps_per_s=rate, refresh=False)
        for cell in cells:
            if not (out / cell.name / f"{cell.name}.json").exists():
                write_cell(out, cell, plan[cell.name])
        return {cell.name: read_verified_csv(out / cell.name / f"{cell.name}.csv",
                                             out / cell.name / f"{cell.name}.json") for cell in cells}
