"""Lockstep step time with the float kernels pinned against torch's and numpy's native dispatch.

Which kernels torch, MKL, oneDNN and numpy pick is fixed when each library loads, so the two
settings run in two processes, each a 30-agent LunarLander job (HER and OYMB, 15 runs): after a
warm-up, timed blocks alternate between them (this machine's speed drifts by tens of percent
within minutes) and the ratio is the median of the per-block ratios. The pinned worker runs with
oymb/kernels.py's settings (ATen's AVX2 kernels, MKL's COMPATIBLE branch, oneDNN at most AVX2,
numpy without its AVX-512 paths); the native one with ``OYMB_KERNELS=native`` and none of them, so
``import oymb`` leaves the libraries' own choice.

Each worker prints torch's CPU capability and the MKL branch in force. The branch is measured, not
read from the environment (torch links MKL statically and does not export ``mkl_cbwr_get``): a
fixed batched product's bytes are compared with those of two reference processes run with
``MKL_CBWR=COMPATIBLE`` and ``MKL_CBWR=AUTO``. The benchmark fails (exit 1) when a worker does not
run what it is named for: the pinned one not on AVX2 and COMPATIBLE, or the native one on
COMPATIBLE, or on AVX2 where the CPU has AVX-512. Goal: pinned at most 1.10x native.
Run: make bench  (or python benchmarks/bench_kernels.py --help)
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from common import block, block_parser, worker  # noqa: E402  (standard library only)

from oymb.kernels import MODE, PINNED  # noqa: E402  (standard library only: loads no torch, no numpy)

GOAL = 1.10
SIGNATURE = """
import hashlib, torch
g = torch.Generator().manual_seed(0)
a, b = torch.rand(60, 64, 72, generator=g), torch.rand(60, 72, 64, generator=g)
gemm = hashlib.sha256(torch.bmm(a, b).numpy().tobytes()).hexdigest()[:16]
"""
"""Sets ``gemm``: the hash of a fixed batched product's bytes, which follow MKL's branch (in a worker,
after it has imported the trainer, as training runs)."""
PROBE = SIGNATURE + "print(gemm)"
WORKER = """
import json, os, sys, time
from oymb.kernels import kernel_settings
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer
""" + SIGNATURE + """
torch.set_num_threads(1)
print(json.dumps({{"capability": torch.backends.cpu.get_cpu_capability(), "gemm": gemm,
                  "settings": kernel_settings()}}), flush=True)
trainer = LockstepTrainer(TrainConfig("lunarlander", runs={runs}))
for _ in range({warmup}):
    trainer.step()
print("ready", flush=True)
for line in sys.stdin:
    started = time.perf_counter()
    for _ in range({steps}):
        trainer.step()
    print(json.dumps({{"seconds": (time.perf_counter() - started) / {steps}}}), flush=True)
"""


def environments() -> dict[str, dict]:
    """The pinned and the native worker's environments (this process's, less every kernel setting)."""
    clean = {k: v for k, v in os.environ.items() if k not in PINNED and k != MODE}
    clean["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), clean.get("PYTHONPATH")]))
    return {"native": {**clean, MODE: "native"}, "pinned": {**clean, MODE: "pinned", **PINNED}}


def avx512() -> bool:
    """Whether this CPU has AVX-512 (its foundation flag)."""
    try:
        return "avx512f" in Path("/proc/cpuinfo").read_text().split()
    except OSError:
        return False


def mkl_branches(env: dict) -> dict[str, str]:
    """The fixed product's hash under each reference branch, from a fresh process each."""
    found = {}
    for branch in ("COMPATIBLE", "AUTO"):
        done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, check=True,
                              env={**env, "MKL_CBWR": branch})
        found[done.stdout.strip()] = branch
    return found


def kernels_worker(env: dict, args) -> subprocess.Popen:
    return worker(WORKER.format(runs=args.runs, warmup=args.warmup, steps=args.steps), env)


def problems(facts: dict[str, dict], has_avx512: bool) -> list[str]:
    """What makes a worker other than its name: each a line (none: both run what they say)."""
    pinned, native = facts["pinned"], facts["native"]
    found = []
    if pinned["capability"] != "AVX2":
        found.append(f"the pinned worker runs torch's {pinned['capability']} kernels, not AVX2")
    if pinned["mkl"] != "COMPATIBLE":
        found.append(f"the pinned worker runs MKL's {pinned['mkl']} branch, not COMPATIBLE")
    if native["mkl"] == "COMPATIBLE":
        found.append("the native worker runs MKL's COMPATIBLE branch (the pinned one)")
    if has_avx512 and native["capability"] == pinned["capability"]:
        found.append(f"the native worker reports the pinned capability {native['capability']} "
                     "on a CPU with AVX-512")
    return found


def main() -> None:
    parser = block_parser(__doc__.splitlines()[0])
    args = parser.parse_args()
    envs = environments()
    branches = mkl_branches(envs["native"])
    if len(branches) < 2:
        print("MKL: COMPATIBLE and AUTO give the same bytes on this CPU (the branch is not measurable)")
    has_avx512 = avx512()
    workers = {name: kernels_worker(env, args) for name, env in envs.items()}
    facts = {}
    for name, process in workers.items():
        found = json.loads(process.stdout.readline())
        found["mkl"] = branches.get(found["gemm"], f"unknown (bytes {found['gemm']})")
        facts[name] = found
        mkl_cbwr = found["settings"].get("MKL_CBWR")
        print(f"{name}: torch's CPU capability {found['capability']}; MKL branch in force "
              f"{found['mkl']} (measured; MKL_CBWR={mkl_cbwr}); kernels mode {found['settings']['mode']}")
    wrong = problems(facts, has_avx512)
    for process in workers.values():
        if wrong:
            process.kill()
        else:
            assert process.stdout.readline().strip() == "ready"
    if wrong:
        sys.exit("kernels benchmark FAILED: " + "; ".join(wrong))
    times = {name: [] for name in workers}
    for _ in range(args.blocks):
        for name, process in workers.items():
            times[name].append(block(process))
    for process in workers.values():
        process.stdin.close()
        process.wait()
    ratios = np.array(times["pinned"]) / np.array(times["native"])
    ratio = float(np.median(ratios))
    native, pinned = (np.median(times[name]) * 1e3 for name in ("native", "pinned"))
    print(f"kernels ({2 * args.runs}-agent LunarLander step, CPU {'with' if has_avx512 else 'without'} "
          f"AVX-512): native {native:.2f} ms per step, pinned {pinned:.2f} ms")
    print(f"per-block ratios: {', '.join(f'{r:.2f}' for r in ratios)}")
    print(f"pinned / native ratio: {ratio:.2f} (median of {args.blocks} paired blocks); goal at most "
          f"{GOAL}: {'met' if ratio <= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
