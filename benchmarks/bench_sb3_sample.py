"""Time of one ``sample()`` of Stable-Baselines3's HerReplayBuffer and of OYMBReplayBuffer, on
buffers of 100k and 1M slots, full and (1M) holding only 20,000 transitions.

Both buffers hold the same transitions: 16-bit BitFlipping episodes of 16 steps ("future"
goals, 4 sampled goals), one in ten ending at its goal, added one by one through
``OYMBReplayBuffer.add`` (so its pools are the ones training keeps); the HerReplayBuffer is
handed the same arrays. Batches of 256, lambda 0.25, on the CPU with one torch thread. Timed
blocks of the two alternate and the ratio is the median of the per-block ratios: this
machine's speed drifts by tens of percent within minutes. The fill matters: HerReplayBuffer
finds its stored episodes by scanning every slot, OYMBReplayBuffer keeps its pools as episodes end.
Goal: OYMB within 1.2x of HerReplayBuffer at 1M slots, full and nearly empty. Takes about a minute.
Run: python benchmarks/bench_sb3_sample.py  (--help for the sizes and the block counts)
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from stable_baselines3 import HerReplayBuffer
from stable_baselines3.common.envs import BitFlippingEnv
from stable_baselines3.common.vec_env import DummyVecEnv

from oymb.integrations.sb3 import OYMBReplayBuffer

N_BITS = 16
"""Bits, and steps per episode (so episodes tile the buffer exactly: no partial episode)."""
GOAL_RATE = 0.1
BATCH = 256
GOAL = 1.2


def filled(size: int, stored: int | None = None, seed: int = 0) -> tuple[HerReplayBuffer, OYMBReplayBuffer]:
    """A HerReplayBuffer and an OYMBReplayBuffer of ``size`` slots holding the same ``stored``
    transitions (default: every slot)."""
    env = DummyVecEnv([lambda: BitFlippingEnv(n_bits=N_BITS, max_steps=N_BITS)])
    oymb = OYMBReplayBuffer(size, env.observation_space, env.action_space, env, device="cpu", lam=0.25,
                            goal_selection_strategy="future", n_sampled_goal=4)
    rng = np.random.default_rng(seed)
    goal = np.ones((1, N_BITS), np.int8)
    for _ in range((size if stored is None else stored) // N_BITS):
        states = np.empty((N_BITS + 1, N_BITS), np.int8)
        states[0] = rng.integers(0, 2, N_BITS)
        flips = rng.integers(0, N_BITS, N_BITS)
        for t, bit in enumerate(flips):
            states[t + 1] = states[t]
            states[t + 1, bit] ^= 1
        if rng.random() < GOAL_RATE:
            states[-1] = goal
        reached = bool((states[-1] == goal).all())
        for t in range(N_BITS):
            last = t == N_BITS - 1
            success = last and reached  # (an earlier visit to the goal does not end the episode here)
            now, after = states[t : t + 1], states[t + 1 : t + 2]
            oymb.add({"observation": now, "achieved_goal": now, "desired_goal": goal},
                     {"observation": after, "achieved_goal": after, "desired_goal": goal},
                     flips[t : t + 1], np.array([0.0 if success else -1.0]), np.array([last]),
                     [{"is_success": success}])
    her = HerReplayBuffer.__new__(HerReplayBuffer)
    her.__dict__.update(oymb.__dict__)  # the same stored arrays, sampled by SB3's own code
    return her, oymb


def per_sample(buffer: HerReplayBuffer, samples: int) -> float:
    """Seconds per ``sample(BATCH)`` over ``samples`` draws."""
    started = time.perf_counter()
    for _ in range(samples):
        buffer.sample(BATCH)
    return (time.perf_counter() - started) / samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[100_000, 1_000_000, 1_000_000],
                        help="slots of each buffer")
    parser.add_argument("--stored", type=int, nargs="+", default=[0, 20_000, 0],
                        help="transitions each holds (0: full)")
    parser.add_argument("--blocks", type=int, default=7, help="alternating timed blocks per buffer")
    parser.add_argument("--samples", type=int, default=40, help="sample() calls per block")
    args = parser.parse_args()
    torch.set_num_threads(1)
    ratio_at = {}
    for size, stored in zip(args.sizes, args.stored):
        started = time.perf_counter()
        her, oymb = filled(size, stored or None)
        real, relabelled = oymb.pool_sizes()
        name = f"{size:,} slots, {stored or size:,} stored"
        print(f"{name}: filled in {time.perf_counter() - started:.0f} s "
              f"({real:,} real successes, {relabelled:,} relabelled successes)", flush=True)
        per_sample(her, 5), per_sample(oymb, 5)  # warm up
        times = {"her": [], "oymb": []}
        for _ in range(args.blocks):
            times["her"].append(per_sample(her, args.samples))
            times["oymb"].append(per_sample(oymb, args.samples))
        ratio_at[size, stored] = float(np.median(np.array(times["oymb"]) / np.array(times["her"])))
        print(f"{name}: sample({BATCH}) HerReplayBuffer {np.median(times['her']) * 1e3:.2f} ms, "
              f"OYMBReplayBuffer {np.median(times['oymb']) * 1e3:.2f} ms "
              f"(composition {oymb.last_composition.real}/{oymb.last_composition.relabelled}/"
              f"{oymb.last_composition.rest})", flush=True)
        print(f"{name}: ratio OYMB/HER {ratio_at[size, stored]:.2f} "
              f"(median of {args.blocks} paired blocks)", flush=True)
        del her, oymb
    largest = [ratio for (size, _), ratio in ratio_at.items() if size == max(args.sizes)]
    verdict = "met" if all(ratio <= GOAL for ratio in largest) else "NOT met"
    print(f"goal OYMB within {GOAL}x of HerReplayBuffer at {max(args.sizes):,} slots at every fill: "
          f"{verdict} ({', '.join(f'{ratio:.2f}x' for ratio in largest)})")


if __name__ == "__main__":
    main()
