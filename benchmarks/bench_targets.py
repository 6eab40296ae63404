"""Step cost of issue 52's target remedies in Stable-Baselines3: ``DoubleDQN`` (Double DQN and
targets clipped to ``return_range(-1, 0, gamma)``, oymb.integrations.sb3_targets) against SB3's
``DQN`` on 15-bit BitFlipping with ``HerReplayBuffer``, the confirmatory study's SB3 settings
(batch 32, two gradient steps per step, "final" goals), on the CPU with one torch thread.

The double target costs one more forward pass of the online network per gradient step. Timed
blocks of the two alternate, each first in turn, after a warm-up past ``learning_starts``; the
ratio is the median of the per-block ratios: this machine's speed drifts by tens of percent
within minutes. Takes about 20 s of CPU time.
Run: python benchmarks/bench_targets.py  (--help for the block count and size)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import DQN, HerReplayBuffer
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.envs import BitFlippingEnv

from oymb.integrations.sb3_targets import DoubleDQN, return_range

N_BITS = 15
GAMMA = 0.99
SETTINGS = dict(learning_rate=5e-4, batch_size=32, buffer_size=100_000, learning_starts=100, gradient_steps=2,
                train_freq=1, exploration_final_eps=0.02, target_update_interval=500, gamma=GAMMA,
                device="cpu", seed=0, replay_buffer_class=HerReplayBuffer,
                replay_buffer_kwargs=dict(goal_selection_strategy="final", n_sampled_goal=4))


def model(algo, **kwargs):
    env = make_vec_env(lambda: BitFlippingEnv(n_bits=N_BITS, continuous=False, max_steps=N_BITS), 1)
    return algo("MultiInputPolicy", env, **SETTINGS, **kwargs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--blocks", type=int, default=10, help="timed blocks of each (default 10)")
    parser.add_argument("--steps", type=int, default=150, help="environment steps per block (default 150)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    runs = {"DQN": model(DQN),
            "DoubleDQN": model(DoubleDQN, double=True, target_clip=return_range(-1, 0, GAMMA))}
    for run in runs.values():
        run.learn(SETTINGS["learning_starts"] + args.steps // 5)  # past learning_starts: every step trains
    rates: dict[str, list[float]] = {name: [] for name in runs}
    for block in range(args.blocks):
        for name in sorted(runs, reverse=bool(block % 2)):  # each first in turn: drift cancels
            run = runs[name]
            start = time.perf_counter()
            run.learn(args.steps, reset_num_timesteps=False)
            rates[name].append(args.steps / (time.perf_counter() - start))
    ratios = np.array(rates["DQN"]) / np.array(rates["DoubleDQN"])
    for name, values in rates.items():
        print(f"{name:>10}: {np.median(values):6.0f} steps/s, median of {args.blocks} blocks of {args.steps}")
    print(f"DoubleDQN (double, clipped) takes {np.median(ratios):.3f}x DQN's time per step "
          f"(median of per-block ratios; range {ratios.min():.3f} to {ratios.max():.3f})")


if __name__ == "__main__":
    main()
