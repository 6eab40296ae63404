"""What the benchmarks share: their command line of timed blocks, a worker process timed one
block at a time, and the seconds a lockstep step takes. Standard library only, so a benchmark
whose own process must load no torch (its workers do) can import it."""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time


def block_parser(description: str, warmup: int = 300, steps: int = 100) -> argparse.ArgumentParser:
    """``--runs`` (per variant: agents = 2 x runs), ``--warmup`` steps, ``--blocks`` and ``--steps``
    per timed block: the settings of every benchmark that alternates timed blocks."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--runs", type=int, default=15, help="runs per variant (agents = 2 x runs)")
    parser.add_argument("--warmup", type=int, default=warmup)
    parser.add_argument("--blocks", type=int, default=7)
    parser.add_argument("--steps", type=int, default=steps, help="steps per timed block")
    return parser


def worker(code: str, env: dict) -> subprocess.Popen:
    """A Python process running ``code``, which times one block each time it reads a line and
    answers with one line of JSON holding its ``seconds``."""
    return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env)


def block(process: subprocess.Popen) -> float:
    """One timed block of a ``worker``: its seconds."""
    process.stdin.write("go\n")
    process.stdin.flush()
    return json.loads(process.stdout.readline())["seconds"]


def seconds_per_step(trainer, count: int) -> float:
    """A lockstep trainer's seconds per step over ``count`` steps."""
    started = time.perf_counter()
    for _ in range(count):
        trainer.step()
    return (time.perf_counter() - started) / count
