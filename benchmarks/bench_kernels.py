"""Lockstep step time with the float kernels pinned against torch's and numpy's native dispatch.

Which kernels torch, MKL, oneDNN and numpy pick is fixed when each library loads, so the two
settings run in two processes, each a 30-agent LunarLander job (HER and OYMB, 15 runs): after a
warm-up, timed blocks alternate between them (this machine's speed drifts by tens of percent
within minutes) and the ratio is the median of the per-block ratios. The pinned settings are the
ones docs/design.md, "Reproducibility", proposes for identical bytes on every x86-64 CPU with AVX2:
ATen's AVX2 kernels, MKL's COMPATIBLE branch (the one Intel documents as identical on Intel and
other x86 CPUs), oneDNN at most AVX2 and numpy without its AVX-512 paths.
Run: make bench  (or python benchmarks/bench_kernels.py --help)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numpy as np

PINNED = {"ATEN_CPU_CAPABILITY": "avx2", "MKL_CBWR": "COMPATIBLE", "ONEDNN_MAX_CPU_ISA": "AVX2",
          "NPY_DISABLE_CPU_FEATURES": "X86_V4 AVX512_ICL AVX512_SPR"}
WORKER = """
import json, sys, time
import torch
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer
torch.set_num_threads(1)
trainer = LockstepTrainer(TrainConfig("lunarlander", runs={runs}))
for _ in range({warmup}):
    trainer.step()
print(json.dumps({{"capability": torch.backends.cpu.get_cpu_capability()}}), flush=True)
for line in sys.stdin:
    started = time.perf_counter()
    for _ in range({steps}):
        trainer.step()
    print(json.dumps({{"seconds": (time.perf_counter() - started) / {steps}}}), flush=True)
"""


def worker(env: dict, args) -> subprocess.Popen:
    code = WORKER.format(runs=args.runs, warmup=args.warmup, steps=args.steps)
    return subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                            text=True, env=env)


def block(process: subprocess.Popen) -> float:
    process.stdin.write("go\n")
    process.stdin.flush()
    return json.loads(process.stdout.readline())["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="runs per variant (agents = 2 x runs)")
    parser.add_argument("--warmup", type=int, default=300)
    parser.add_argument("--blocks", type=int, default=7)
    parser.add_argument("--steps", type=int, default=100, help="steps per timed block")
    args = parser.parse_args()
    native = {k: v for k, v in os.environ.items() if k not in PINNED}
    workers = {"native": worker(native, args), "pinned": worker({**native, **PINNED}, args)}
    for name, process in workers.items():
        print(f"{name}: torch's CPU capability {json.loads(process.stdout.readline())['capability']}")
    times = {name: [] for name in workers}
    for _ in range(args.blocks):
        for name, process in workers.items():
            times[name].append(block(process))
    for process in workers.values():
        process.stdin.close()
        process.wait()
    ratio = float(np.median(np.array(times["pinned"]) / np.array(times["native"])))
    native, pinned = (np.median(times[name]) * 1e3 for name in ("native", "pinned"))
    print(f"kernels: native {native:.2f} ms per step, pinned {pinned:.2f} ms "
          f"(pinned / native ratio: {ratio:.2f}; goal: at most 1.15)")


if __name__ == "__main__":
    main()
