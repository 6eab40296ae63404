"""A training job with files: results, checkpoints, resume, signals (what the CLI and notebooks call).

``train(config, out)`` writes ``<out>/<task>.csv`` and ``<out>/<task>.json`` when, and only when,
every run has finished. While it trains it checkpoints into ``<out>/.<task>.checkpoint/`` every
``checkpoint_every`` seconds and on SIGINT/SIGTERM; calling it again with the same config and
``out`` resumes from the last checkpoint, bit for bit.
"""

from __future__ import annotations

import json
import os
import pickle
import resource
import shutil
import signal
import sys
import threading
import time
from contextlib import closing, contextmanager
from pathlib import Path

import numpy as np
import pandas as pd
import torch
from tqdm.auto import tqdm

from oymb.results import atomic_write_bytes, code_fingerprint, provenance, write_csv, write_json
from oymb.trainer import LockstepTrainer, TrainConfig

DEFAULT_THREADS = 1
"""Torch intra-op threads for training. One: on this project's 2-vCPU machine, two threads
made a 30-agent LunarLander step about 15% slower (the update's matrices are small and the
second thread's spin-waits slow the Python around it), were no faster on the other tasks,
and one thread per run lets ``make -j2`` train two tasks at once."""


class JobError(Exception):
    """A job that cannot start or continue; the message says why and what to do."""


class Interrupted(Exception):
    """Training stopped by a signal after saving a checkpoint."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}; checkpoint saved")
        self.signum = signum


def result_paths(out: Path, task: str) -> tuple[Path, Path]:
    return out / f"{task}.csv", out / f"{task}.json"


def identity(config: TrainConfig) -> dict:
    """What a checkpoint or result must match to be reused."""
    same = {"config": config.to_dict(), "code_fingerprint": code_fingerprint()}
    return json.loads(json.dumps(same))  # as it reads back from a file


def check_out_dir(out: Path) -> None:
    """Create ``out`` if needed and make sure files can be written in it."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        probe = out / f".write-test-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
    except OSError as e:
        raise JobError(f"--out {str(out)!r} is not a writable directory ({e.strerror})") from None


def finished_results(config: TrainConfig, out: Path, replace_stale: bool) -> pd.DataFrame | None:
    """The results already in ``out`` for exactly this job, or None if there are none.

    Results there from another config or code version are an error unless ``replace_stale``
    (then they stay until the new results replace them).
    """
    csv, meta = result_paths(out, config.task)
    if not meta.exists():
        return None
    saved = json.loads(meta.read_text())
    same = {k: saved.get(k) for k in ("config", "code_fingerprint")} == identity(config)
    if same and csv.exists():
        return pd.read_csv(csv)
    if not replace_stale:
        raise JobError(
            f"{meta} holds results of a different config or code version; "
            "use another --out, remove those files or pass --replace-stale"
        )
    return None


class Checkpoints:
    """Checkpoints of one job: a manifest and the state files it lists, oldest first.

    The first state file holds everything; later ones hold only the memory rows added since
    (while the ring has not wrapped), so a checkpoint costs little even late in a long run.
    """

    def __init__(self, out: Path, config: TrainConfig):
        self.dir = out / f".{config.task}.checkpoint"
        self.manifest = self.dir / "manifest.json"
        self.identity = identity(config)
        self.files: list[str] = []
        self.saved_sizes: np.ndarray | None = None
        self.elapsed = 0.0

    def restore(self, trainer: LockstepTrainer, replace_stale: bool) -> bool:
        """Load the saved state into ``trainer``; False if there is none (or, with
        ``replace_stale``, only one from another config or code version, which is removed)."""
        if not self.manifest.exists():
            return False
        manifest = json.loads(self.manifest.read_text())
        if manifest["identity"] != self.identity and replace_stale:
            self.remove()
            return False
        if manifest["identity"] != self.identity:
            raise JobError(
                f"checkpoint {self.dir} was made by a different config or code version; "
                "use the same command and code to resume, or pass --replace-stale to start afresh"
            )
        states = [pickle.loads((self.dir / f).read_bytes()) for f in manifest["files"]]
        trainer.load_state_dicts([s["trainer"] for s in states])
        self.files = manifest["files"]
        self.saved_sizes = trainer.memory.size.copy()
        self.elapsed = states[-1]["elapsed"]
        return True

    def save(self, trainer: LockstepTrainer, elapsed: float) -> None:
        self.dir.mkdir(exist_ok=True)
        state = {"trainer": trainer.state_dict(self.saved_sizes), "elapsed": elapsed}
        full = not state["trainer"]["memory"]["start"].any()
        name = f"state-{len(self.files) if not full else 0:05d}-{time.time_ns()}.pkl"
        atomic_write_bytes(self.dir / name, pickle.dumps(state, protocol=5))
        old, self.files = self.files, ([name] if full else [*self.files, name])
        manifest = {"identity": self.identity, "files": self.files}
        atomic_write_bytes(self.manifest, json.dumps(manifest, indent=1).encode())
        for stale in set(old) - set(self.files):
            (self.dir / stale).unlink(missing_ok=True)
        self.saved_sizes = trainer.memory.size.copy()

    def remove(self) -> None:
        shutil.rmtree(self.dir, ignore_errors=True)


@contextmanager
def deferred_signals():
    """Turn SIGINT/SIGTERM into a flag the training loop checks between steps."""
    caught: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield caught
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in previous:
        signal.signal(s, lambda signum, frame: caught.append(signum))
    try:
        yield caught
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def log_status(trainer: LockstepTrainer, elapsed: float) -> None:
    done = len(trainer.rows)
    print(
        f"{trainer.config.task}: {done}/{trainer.total_episodes} episodes, "
        f"{int(trainer.successes.sum())} successes, {elapsed / 60:.1f} min",
        file=sys.stderr,
        flush=True,
    )


def train(
    config: TrainConfig,
    out: Path | str,
    *,
    checkpoint_every: float = 120.0,
    progress: bool | None = None,
    threads: int | None = None,
    log_every: float = 60.0,
    replace_stale: bool = False,
) -> pd.DataFrame:
    """Train ``config`` into ``out``, resuming from a checkpoint there; returns the results.

    ``progress``: show a progress bar (None: only on a terminal); without one, a status line
    goes to stderr every ``log_every`` seconds and when training ends (or a line saying the
    results in ``out`` were reused). ``threads``: torch's intra-op threads (None:
    ``DEFAULT_THREADS``). ``replace_stale``: results
    or a checkpoint in ``out`` from another config or code version are replaced, not refused.
    """
    config = config.resolve()
    torch.set_num_threads(threads or DEFAULT_THREADS)
    out = Path(out)
    check_out_dir(out)
    done = finished_results(config, out, replace_stale)
    if done is not None:
        if progress is not True:
            print(f"{config.task}: reused the results in {out} (same config and code)", file=sys.stderr)
        return done
    trainer = LockstepTrainer(config)
    checkpoints = Checkpoints(out, config)
    checkpoints.restore(trainer, replace_stale)
    started = last_save = last_log = time.monotonic()
    bar = tqdm(
        total=trainer.total_episodes,
        initial=len(trainer.rows),
        desc=config.task,
        unit="episode",
        disable=None if progress is None else not progress,
    )
    with bar, deferred_signals() as caught, closing(trainer):
        while not trainer.finished.all():
            rows = trainer.step()
            if rows:
                bar.update(len(rows))
                bar.set_postfix(successes=int(trainer.successes.sum()), refresh=False)
            now = time.monotonic()
            if bar.disable and now - last_log >= log_every:
                log_status(trainer, now - started + checkpoints.elapsed)
                last_log = now
            if caught or now - last_save >= checkpoint_every:
                checkpoints.save(trainer, checkpoints.elapsed + now - started)
                last_save = now
            if caught:
                raise Interrupted(caught[0])
        if bar.disable:
            log_status(trainer, time.monotonic() - started + checkpoints.elapsed)
    results = trainer.results()
    csv, meta = result_paths(out, config.task)
    write_csv(csv, results)
    write_json(meta, {
        **identity(config),
        "provenance": provenance(),
        "wall_time_s": round(checkpoints.elapsed + time.monotonic() - started, 1),
        "peak_memory_mib": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "agents": len(trainer.agents),
        "agent_steps": int(results["steps"].sum()),
    })
    checkpoints.remove()
    return pd.read_csv(csv)
