"""Where the pinned lockstep step goes, and the machine's limit for it.

One 30-agent LunarLander job (HER and OYMB, 15 runs each), on the kernels this process runs
(pinned, as every training process: ``import oymb`` first), one torch thread. After a warm-up,
``torch.bmm`` (every matrix product of the networks: the agents' forward pass, the update's
stacked target + online forward pass and its backward pass) and the environment group's step are
timed call by call, and the products' FLOPs counted from their shapes; the rest of the step is
torch and Python glue (sampling, the memory, Adam, the TD error, the records). The step is also
timed with nothing wrapped, in blocks alternating with the wrapped ones.

The limit: the step's FLOPs at this CPU's measured large-GEMM peak (a 2048 x 2048 product, one
thread, in a fresh process on the CPU's own kernels, and here on the pinned ones), plus the
environment's own step time (the bare LunarLander Box2D step, ``env.unwrapped.step`` below the
goal and time-limit wrappers, timed inside the same steps). Printed with the share of the limit
the step reaches.
Run: make bench  (or python benchmarks/bench_step.py --help)
"""

from __future__ import annotations

# isort: off
import oymb  # noqa: F401  (first: it fixes the float kernels before torch and numpy load)

# isort: on
import json
import os
import subprocess
import sys
import time

import numpy as np
import torch
from common import block_parser, seconds_per_step

from oymb.kernels import MODE, PINNED, kernel_settings
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

PEAK = """
import time, torch
torch.set_num_threads(1)
a, b = torch.rand(2048, 2048), torch.rand(2048, 2048)
out = torch.empty(2048, 2048)
torch.mm(a, b, out=out)
best = float("inf")
for _ in range({repeats}):
    started = time.perf_counter()
    torch.mm(a, b, out=out)
    best = min(best, time.perf_counter() - started)
print(2 * 2048 ** 3 / best / 1e9, torch.backends.cpu.get_cpu_capability())
"""


def peak(env: dict, repeats: int = 10) -> tuple[float, str]:
    """GFLOP/s of a large single-threaded product in a fresh process with ``env``, and its capability."""
    done = subprocess.run([sys.executable, "-c", PEAK.format(repeats=repeats)], capture_output=True,
                          text=True, check=True, env=env)
    rate, capability = done.stdout.split()
    return float(rate), capability


class Timed:
    """A callable's wrapper adding up its time (and, given ``flops``, the FLOPs of its calls)."""

    def __init__(self, function, flops=None):
        self.function, self.flops_of = function, flops
        self.seconds, self.calls, self.flops = 0.0, 0, 0

    def __call__(self, *args, **kwargs):
        started = time.perf_counter()
        out = self.function(*args, **kwargs)
        self.seconds += time.perf_counter() - started
        self.calls += 1
        if self.flops_of is not None:
            self.flops += self.flops_of(*args)
        return out

    def reset(self):
        self.seconds, self.calls, self.flops = 0.0, 0, 0


def bmm_flops(a: torch.Tensor, b: torch.Tensor, *rest) -> int:
    batch, rows, inner = a.shape
    return 2 * batch * rows * inner * b.shape[-1]


def main() -> None:
    parser = block_parser(__doc__.splitlines()[0])
    args = parser.parse_args()
    torch.set_num_threads(1)
    settings = kernel_settings()
    agents = 2 * args.runs
    trainer = LockstepTrainer(TrainConfig("lunarlander", runs=args.runs))
    seconds_per_step(trainer, args.warmup)
    plain_bmm, plain_env = torch.bmm, trainer.envs.step
    gemm, env, box2d = Timed(plain_bmm, bmm_flops), Timed(plain_env), Timed(None)
    bare = [e.unwrapped for e in trainer.envs.envs]

    def box2d_step(e):  # the bare env's step, timed into box2d
        def step(action):
            box2d.function = type(e).step.__get__(e)
            return box2d(action)
        return step

    wrapped, plain = [], []
    for _ in range(args.blocks):
        plain.append(seconds_per_step(trainer, args.steps))
        torch.bmm, trainer.envs.step = gemm, env
        for e in bare:
            e.step = box2d_step(e)
        try:
            wrapped.append(seconds_per_step(trainer, args.steps))
        finally:
            torch.bmm, trainer.envs.step = plain_bmm, plain_env
            for e in bare:
                del e.step
    counted = args.blocks * args.steps
    step, timed = float(np.median(plain)), float(np.mean(wrapped))
    gemm_s, env_s, box2d_s = (t.seconds / counted for t in (gemm, env, box2d))
    rest_s = timed - gemm_s - env_s
    flops = gemm.flops / counted
    clean = {k: v for k, v in os.environ.items() if k not in PINNED and k != MODE}
    native_peak, native_capability = peak({**clean, MODE: "native"})
    pinned_peak, _ = peak(os.environ.copy())
    limit = flops / (native_peak * 1e9) + box2d_s
    print(f"step split ({agents}-agent LunarLander, kernels {settings['mode']}, torch "
          f"{torch.backends.cpu.get_cpu_capability()}, one thread): {step * 1e3:.2f} ms a step "
          f"(median of {args.blocks} blocks of {args.steps}); {timed * 1e3:.2f} ms in the timed blocks "
          f"alternating with them:")
    for name, seconds in (("GEMM (torch.bmm)", gemm_s), ("environment (EnvGroup.step)", env_s),
                          ("  of which the bare Box2D step (env.unwrapped.step)", box2d_s),
                          ("the rest (torch and Python glue)", rest_s)):
        print(f"  {name}: {seconds * 1e3:.2f} ms ({seconds / timed:.0%})")
    print(f"  GEMM: {gemm.calls / counted:.0f} calls a step, {flops / 1e6:.1f} MFLOP a step, "
          f"{gemm_s / (gemm.calls / counted) * 1e3:.3f} ms a call, {flops / gemm_s / 1e9:.1f} GFLOP/s")
    print(f"large-GEMM peak, one thread (2048 x 2048): {native_peak:.0f} GFLOP/s native "
          f"({native_capability}), {pinned_peak:.0f} GFLOP/s pinned")
    print(f"the machine's limit for the step: {flops / (native_peak * 1e9) * 1e3:.2f} ms of GEMM at that "
          f"peak + {box2d_s * 1e3:.2f} ms of bare environment = {limit * 1e3:.2f} ms; the step reaches "
          f"{limit / step:.0%} of it ({step / limit:.1f}x the limit)")
    print(json.dumps({"step_ms": step * 1e3, "timed_ms": timed * 1e3, "gemm_ms": gemm_s * 1e3,
                      "env_ms": env_s * 1e3, "box2d_ms": box2d_s * 1e3, "rest_ms": rest_s * 1e3,
                      "gemm_calls": gemm.calls / counted, "mflop": flops / 1e6, "peak_gflops": native_peak,
                      "pinned_peak_gflops": pinned_peak, "limit_ms": limit * 1e3}))


if __name__ == "__main__":
    main()
