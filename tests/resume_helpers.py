"""What the kill-and-resume tests share: one real training process on robo-medium that writes a
checkpoint every 0.1 s (about 30 before it ends here; the latest kill waits for 10), stopped by
a signal, and the same job run to the end or resumed through the CLI's ``main`` in this process
(a new process would run the same code after importing torch for seconds) at the default
interval, so that a run which writes no checkpoint before it ends is what a resumed one must
equal."""

import contextlib
import io
import json
import subprocess
import sys
import time
from pathlib import Path

from oymb.cli import main

TRAIN_ARGS = ["--task", "robo-medium", "--runs", "2", "--episodes", "15"]
EVERY_TENTH_SECOND = ["--checkpoint-every", "0.1"]
TRAIN = [sys.executable, "-m", "oymb", "train", *TRAIN_ARGS, *EVERY_TENTH_SECOND]
CHECKPOINT = ".robo-medium.checkpoint"


def run_cli(out: Path, *extra: str) -> subprocess.CompletedProcess:
    """``oymb train`` with TRAIN_ARGS into ``out``, in this process: its exit status and output."""
    args = ["train", *TRAIN_ARGS, "--out", str(out), *extra]
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        try:
            code = main(args)
        except SystemExit as e:  # argparse's exit 2 for a refused command
            code = e.code
    return subprocess.CompletedProcess(args, code, stdout.getvalue(), stderr.getvalue())


def checkpoint_files(out: Path) -> int:
    manifest = out / CHECKPOINT / "manifest.json"
    try:
        return len(json.loads(manifest.read_text())["files"])
    except (OSError, ValueError):
        return 0


def running(out: Path, checkpoints: int) -> subprocess.Popen:
    """Training started, once it has written ``checkpoints`` checkpoint files (and so holds the
    folder's lock), still running."""
    proc = subprocess.Popen([*TRAIN, "--out", str(out)], stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while checkpoint_files(out) < checkpoints and proc.poll() is None:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    assert proc.poll() is None, f"training finished before {checkpoints} checkpoint files"
    return proc


def kill_after(out: Path, checkpoints: int, sig: int) -> int:
    """Start training, wait for ``checkpoints`` checkpoint files, send ``sig``; exit status."""
    proc = running(out, checkpoints)
    proc.send_signal(sig)
    return proc.wait(timeout=60)
