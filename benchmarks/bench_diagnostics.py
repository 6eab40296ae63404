"""The cost of the batch diagnostics (oymb/training/instruments.py) in the lockstep step.

Two 30-agent Robo hard jobs (HER and OYMB, 15 runs each) in one process, one with its
diagnostics and one with them replaced by no-ops; after a warm-up, timed blocks alternate between
them (this machine's speed drifts by tens of percent within minutes) and the ratio is the median
of the per-block ratios. Goal: at most 1.05x. Run: make bench  (or python benchmarks/bench_diagnostics.py)
"""

from __future__ import annotations

import time

import numpy as np
import torch
from common import block_parser

from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

GOAL = 1.05


class NoDiagnostics:
    """The diagnostics' hooks, doing nothing."""

    def started(self, *args): ...
    def updated(self, *args): ...
    def rewarded(self, *args): ...
    def finish(self, *args): ...


def trainer(diagnostics: bool, runs: int, warmup: int) -> LockstepTrainer:
    job = LockstepTrainer(TrainConfig("robo-hard", runs=runs))
    if not diagnostics:
        job.diagnostics = NoDiagnostics()
    for _ in range(warmup):
        job.step()
    return job


def main() -> None:
    parser = block_parser(__doc__.splitlines()[0], warmup=200, steps=200)
    args = parser.parse_args()
    torch.set_num_threads(1)
    jobs = {"with": trainer(True, args.runs, args.warmup), "without": trainer(False, args.runs, args.warmup)}
    seconds = {name: [] for name in jobs}
    for _ in range(args.blocks):
        for name, job in jobs.items():
            started = time.perf_counter()
            for _ in range(args.steps):
                job.step()
            seconds[name].append((time.perf_counter() - started) / args.steps)
    ratio = float(np.median(np.array(seconds["with"]) / np.array(seconds["without"])))
    print(f"lockstep step, {2 * args.runs} agents of robo-hard: with diagnostics "
          f"{np.median(seconds['with']) * 1e3:.2f} ms, without {np.median(seconds['without']) * 1e3:.2f} ms")
    print(f"diagnostics cost: {ratio:.3f}x the step (median of {args.blocks} paired blocks); goal at most "
          f"{GOAL}x: {'met' if ratio <= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
