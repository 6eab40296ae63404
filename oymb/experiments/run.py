"""A lockstep training job with files: results, checkpoints, resume, one writer, signals.

Its identity (config and code fingerprint: when saved results or a checkpoint are reused) is
the jobs layer's, ``oymb.experiments.jobs``, which a study's jobs share.

``train(config, out)`` writes ``<out>/<task>.csv.gz`` (the rows, gzip-compressed) and
``<out>/<task>.json`` when, and only when, every run has finished. While it trains it
checkpoints into ``<out>/.<task>.checkpoint/`` every ``checkpoint_every`` seconds and on
SIGINT/SIGTERM; calling it again with the same config and ``out`` resumes
from the last verified checkpoint, bit for bit (README.md, "Resuming").
"""

from __future__ import annotations

import json
import os
import signal
import sys
import threading
import time
from contextlib import closing, contextmanager
from pathlib import Path
from typing import TYPE_CHECKING

import pandas as pd
from tqdm.auto import tqdm

from oymb.experiments.checkpoint import CheckpointError, Checkpoints
from oymb.experiments.jobs import differences, identity, peak_memory_mib, same_job
from oymb.experiments.lock import FolderLock, LockedError
from oymb.experiments.provenance import git_commit, provenance
from oymb.experiments.result_files import (
    ResultError,
    read_verified_csv,
    sha256_bytes,
    verified_csv,
    write_result,
)
from oymb.training.config import TrainConfig

if TYPE_CHECKING:
    from oymb.training.trainer import LockstepTrainer  # imported where a job trains, with torch

DEFAULT_THREADS = 1
"""Torch intra-op threads for training: one is fastest on a 2-vCPU machine and lets
``make -j2`` train two tasks at once (REPORT.md, "Time and memory on this machine")."""


class JobError(Exception):
    """A job that cannot start or continue; the message says why and what to do."""


class Interrupted(Exception):
    """Training stopped by a signal after saving a checkpoint."""

    def __init__(self, signum: int):
        super().__init__(f"stopped by {signal.Signals(signum).name}; checkpoint saved")
        self.signum = signum


def result_paths(out: Path, task: str) -> tuple[Path, Path]:
    return out / f"{task}.csv.gz", out / f"{task}.json"


def compress_plain_result(out: Path, task: str) -> bool:
    """Rewrite results saved as a plain ``<task>.csv`` (as this trainer once wrote them) as
    ``<task>.csv.gz``: the same rows, byte for byte once decompressed, and the same JSON but for the
    SHA-256 it records, with ``compressed`` saying from what and by which commit (the plain file's
    SHA-256, and ``git_commit``). Returns whether it rewrote one.

    Only a CSV that matches its JSON is rewritten: one that does not, with no compressed file
    beside it, is a ``ResultError`` (damaged: ``--replace-stale`` retrains it). A failed write is a
    ``JobError`` (it is not the results' fault, so nothing retrains). The plain file goes last, and
    a plain file left beside the compressed result it became is removed the next time."""
    plain, meta = out / f"{task}.csv", out / f"{task}.json"
    csv = result_paths(out, task)[0]
    if not plain.exists():
        return False
    try:
        verified_csv(plain, meta)
    except ResultError:
        if not csv.exists():
            raise
        saved = json.loads(meta.read_text())
        if saved.get("compressed", {}).get("csv_sha256_plain") == sha256_bytes(plain.read_bytes()):
            plain.unlink()  # the compressed result's own plain file, left by a stop before its removal
        return False
    saved = json.loads(meta.read_text())
    payload = {k: v for k, v in saved.items() if k != "csv_sha256"}
    compressed = {"csv_sha256_plain": saved["csv_sha256"], "git_commit": git_commit()}
    try:
        write_result(csv, meta, plain.read_bytes(), {**payload, "compressed": compressed})
    except ResultError as e:
        raise JobError(f"{e}; the plain results in {plain} are kept") from None
    plain.unlink()
    return True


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

    Results there from another config or code version, or a CSV that no longer matches its
    JSON, are an error unless ``replace_stale`` (then they stay until new results replace them).
    """
    csv, meta = result_paths(out, config.task)
    same = same_job(meta, config)
    if same is None:
        return None
    if same:
        try:
            if compress_plain_result(out, config.task):
                say(f"{config.task}: compressed its plain results in {out} to {csv.name}")
            return read_verified_csv(csv, meta)
        except ResultError as e:
            if not replace_stale:
                raise JobError(f"{e}, or pass --replace-stale") from None
            say(f"{config.task}: {e.args[0].split(';')[0]}: training it again (--replace-stale)")
            return None
    if not replace_stale:
        raise JobError(
            f"{meta} holds results of other {differences(meta, config)}; "
            "use another --out, remove those files or pass --replace-stale"
        )
    say(f"{config.task}: {meta} holds results of other {differences(meta, config)}: "
        "replacing them (--replace-stale)")
    return None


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


def say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def status_line(trainer: LockstepTrainer, elapsed: float) -> str:
    return (f"{trainer.config.task}: {len(trainer.rows)}/{trainer.total_episodes} episodes, "
            f"{int(trainer.successes.sum())} successes, {elapsed / 60:.1f} min")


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
    ``DEFAULT_THREADS``). ``replace_stale``: results or a checkpoint in ``out`` from another
    config or code version, or damaged beyond use, are replaced, not refused.

    Raises ``JobError`` (one line: a bad ``out``, another trainer on the same job, a stale or
    damaged checkpoint, a failed write), ``Interrupted`` and ``DivergenceError``.
    """
    config = config.resolve()
    out = Path(out)
    check_out_dir(out)
    try:
        with FolderLock(out, config.task, f"training {config.task}"):
            return _train_locked(config, out, checkpoint_every, progress, log_every, replace_stale, threads)
    except (LockedError, CheckpointError, ResultError) as e:
        raise JobError(str(e)) from None


def _train_locked(config, out, checkpoint_every, progress, log_every, replace_stale, threads) -> pd.DataFrame:
    done = finished_results(config, out, replace_stale)
    if done is not None:
        if progress is not True:
            say(f"{config.task}: reused the results in {out} (same config and code)")
        return done
    import torch  # only now: a refused command or reused results answer without loading torch

    from oymb.training.trainer import LockstepTrainer

    torch.set_num_threads(threads or DEFAULT_THREADS)
    trainer = LockstepTrainer(config)
    checkpoints = Checkpoints(out, config.task, identity(config))
    if checkpoints.restore(trainer, replace_stale, say=say):
        say(f"{config.task}: resuming from {checkpoints.dir} "
            f"({len(trainer.rows)}/{trainer.total_episodes} episodes done)")
    started = last_save = last_log = time.monotonic()
    bar = tqdm(total=trainer.total_episodes, initial=len(trainer.rows), desc=config.task,
               unit="episode", disable=None if progress is None else not progress)

    def elapsed() -> float:
        return checkpoints.elapsed + time.monotonic() - started

    with bar, deferred_signals() as caught, closing(trainer):

        def after_step(rows: list[dict]) -> None:
            nonlocal last_save, last_log
            if rows:
                bar.update(len(rows))
                bar.set_postfix(successes=int(trainer.successes.sum()), refresh=False)
            now = time.monotonic()
            if bar.disable and now - last_log >= log_every:
                say(status_line(trainer, elapsed()))
                last_log = now
            if caught or now - last_save >= checkpoint_every:
                checkpoints.save(trainer, elapsed())
                last_save = now
            if caught:
                raise Interrupted(caught[0])

        results = trainer.run(after_step)
        if bar.disable:
            say(status_line(trainer, elapsed()))
    csv, meta = result_paths(out, config.task)
    write_result(csv, meta, results, {
        **identity(config),
        "provenance": provenance(),
        "wall_time_s": round(elapsed(), 1),
        "peak_memory_mib": peak_memory_mib(),
        "agents": len(trainer.agents),
        "agent_steps": int(results["steps"].sum()),
    }, trainer.diagnostics_frame())
    checkpoints.remove()
    return read_verified_csv(csv, meta)
