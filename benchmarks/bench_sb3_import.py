"""What ``import oymb.integrations.sb3`` does to a user's own Stable-Baselines3 training.

A user's process, started without any of oymb's kernel settings in its environment, trains SB3's
DQN with its own HerReplayBuffer (net_arch 256 x 256, batch 256, "future" goals, 15-bit
BitFlippingEnv, one torch thread), in two processes: one with ``import oymb.integrations.sb3``
before it loads anything (as a user who wants ``OYMBReplayBuffer`` beside it writes), one without.
After a warm-up, timed blocks of ``learn`` alternate between them (this machine's speed drifts by
tens of percent within minutes) and the ratio is the median of the per-block ratios. Each prints
torch's CPU capability and the MKL_CBWR the process holds. Goal (issue 51, item 3): the import
leaves the process's kernels as they were, so its training runs within 1.05x of its speed without.
Run: make bench  (or python benchmarks/bench_sb3_import.py --help)
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from common import block, worker  # noqa: E402  (standard library only)

from oymb.kernels import MODE, PINNED  # noqa: E402  (standard library only: loads no torch, no numpy)

GOAL = 1.05
USER = """
{first}
import json, os, sys, time
import torch
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.envs import BitFlippingEnv
torch.set_num_threads(1)
model = DQN("MultiInputPolicy", BitFlippingEnv(n_bits=15, continuous=False, max_steps=15),
            policy_kwargs={{"net_arch": [256, 256]}}, batch_size=256, learning_starts=100,
            replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs={{"goal_selection_strategy": "future", "n_sampled_goal": 4}},
            seed=0, verbose=0)
model.learn({warmup})
print(json.dumps({{"capability": torch.backends.cpu.get_cpu_capability(),
                  "MKL_CBWR": os.environ.get("MKL_CBWR")}}), flush=True)
for line in sys.stdin:
    started = time.perf_counter()
    model.learn({steps}, reset_num_timesteps=False)
    print(json.dumps({{"seconds": time.perf_counter() - started}}), flush=True)
"""


def user(first: str, args, env: dict) -> subprocess.Popen:
    return worker(USER.format(first=first, steps=args.steps, warmup=args.warmup), env)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1500, help="training steps a timed block")
    parser.add_argument("--warmup", type=int, default=300, help="training steps before timing")
    parser.add_argument("--blocks", type=int, default=5, help="alternating timed blocks of each")
    args = parser.parse_args()
    env = {k: v for k, v in os.environ.items() if k not in PINNED and k != MODE}  # a user's shell
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(ROOT), env.get("PYTHONPATH")]))
    cases = {"without": "", "with": "import oymb.integrations.sb3  # noqa"}
    users = {name: user(first, args, env) for name, first in cases.items()}
    facts = {name: json.loads(process.stdout.readline()) for name, process in users.items()}
    seconds = {name: [] for name in users}
    for _ in range(args.blocks):
        for name, process in users.items():
            seconds[name].append(block(process))
    for process in users.values():
        process.stdin.close()
        process.wait()
    for name, found in facts.items():
        print(f"SB3 DQN + HerReplayBuffer, {args.steps} steps a block, {name} import oymb.integrations.sb3: "
              f"{np.median(seconds[name]):.2f} s (torch {found['capability']}, MKL_CBWR={found['MKL_CBWR']})")
    ratios = np.array(seconds["with"]) / np.array(seconds["without"])
    ratio = float(np.median(ratios))
    print(f"per-block ratios: {', '.join(f'{r:.2f}' for r in ratios)}")
    print(f"with / without the import: {ratio:.2f} (median of {args.blocks} paired blocks); goal at most "
          f"{GOAL}: {'met' if ratio <= GOAL else 'NOT met'}")


if __name__ == "__main__":
    main()
