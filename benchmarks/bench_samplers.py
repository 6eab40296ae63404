"""Lockstep step time of the prioritised variants against HER's, on LunarLander at 30 agents.

Each variant trains its own 30-agent job (paper-scale LunarLander: a 2M-slot memory per agent,
so the sum trees are 21 levels deep); timed blocks of the jobs alternate and each ratio is the
median of the per-block ratios to HER's step time, since this machine's speed drifts by tens of
percent within minutes. Goal (docs/design.md, "Prioritised replay"): at most 1.3x.
Run: make bench  (or python benchmarks/bench_samplers.py --help)
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from common import seconds_per_step

from oymb.experiments.run import DEFAULT_THREADS
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

GOAL = 1.3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=30)
    parser.add_argument("--warmup", type=int, default=300, help="steps before timing")
    parser.add_argument("--blocks", type=int, default=7)
    parser.add_argument("--steps", type=int, default=100, help="steps per timed block")
    args = parser.parse_args()
    torch.set_num_threads(DEFAULT_THREADS)
    variants = ("her", "per", "oymb-per")
    jobs = {v: LockstepTrainer(TrainConfig("lunarlander", runs=args.agents, variants=(v,))) for v in variants}
    for trainer in jobs.values():
        seconds_per_step(trainer, args.warmup)
    times = {v: [] for v in variants}
    for _ in range(args.blocks):
        for v, trainer in jobs.items():
            times[v].append(seconds_per_step(trainer, args.steps))
    her = np.array(times["her"])
    print(f"lockstep step at {args.agents} agents, LunarLander: her {np.median(her) * 1e3:.1f} ms")
    for v in variants[1:]:
        ratio = np.median(np.array(times[v]) / her)
        print(f"{v}: {np.median(times[v]) * 1e3:.1f} ms, ratio: {ratio:.2f} (median of {args.blocks} paired "
              f"blocks); goal at most {GOAL}: {'met' if ratio <= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
