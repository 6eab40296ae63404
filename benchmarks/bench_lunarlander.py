"""Agent-steps per second of oymb's lockstep trainer against Stable-Baselines3's DQN + HER.

Both train on the same LunarLander goal env with the same network (64, 32), batch 64, one
update per environment step and HER "final" goals, under the same torch thread setting.
Also states the memory of a paper-scale LunarLander run (30 agents x 1000 episodes).
Run: make bench  (or python benchmarks/bench_lunarlander.py --help)
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch

from oymb.tasks import get_task, make_goal_env
from oymb.trainer import LockstepTrainer, TrainConfig

GIB = 2**30


def ours(runs: int, steps: int, warmup: int) -> tuple[float, LockstepTrainer]:
    trainer = LockstepTrainer(TrainConfig("lunarlander", runs=runs))
    for _ in range(warmup):
        trainer.step()
    done = 0
    started = time.perf_counter()
    for _ in range(steps):
        done += int((~trainer.finished).sum())
        trainer.step()
    return done / (time.perf_counter() - started), trainer


def stable_baselines3(steps: int, warmup: int) -> float:
    from stable_baselines3 import DQN, HerReplayBuffer

    env = make_goal_env("lunarlander")
    model = DQN(
        "MultiInputPolicy", env, policy_kwargs={"net_arch": [64, 32]}, batch_size=64,
        train_freq=1, gradient_steps=1, learning_starts=warmup, buffer_size=200_000,
        replay_buffer_class=HerReplayBuffer,
        replay_buffer_kwargs={"goal_selection_strategy": "final", "n_sampled_goal": 1},
        seed=0, verbose=0,
    )
    model.learn(warmup + 200)  # HER needs finished episodes before it can sample
    started = time.perf_counter()
    model.learn(steps, reset_num_timesteps=False)
    return steps / (time.perf_counter() - started)


def memory_statement(trainer: LockstepTrainer) -> str:
    task = get_task("lunarlander")
    agents = 2 * task.runs
    slots = 2 * task.episodes * task.episode_length  # every step stored twice (real + "final")
    bound = agents * slots * trainer.memory.bytes_per_slot
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    used = int(trainer.memory.size.sum()) * trainer.memory.bytes_per_slot
    return (
        f"memory, paper-scale lunarlander ({agents} agents x {task.episodes} episodes): "
        f"at most {bound / GIB:.2f} GiB of replay arrays ({trainer.memory.bytes_per_slot} B per "
        f"slot, {slots:,} slots per agent if every episode ran {task.episode_length} steps) "
        f"+ the process baseline; measured here: peak RSS {rss / GIB:.2f} GiB with "
        f"{used / GIB:.3f} GiB of replay filled"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=15, help="runs per variant (agents = 2x)")
    parser.add_argument("--steps", type=int, default=1500, help="timed lockstep steps (ours)")
    parser.add_argument("--sb3-steps", type=int, default=3000, help="timed steps (SB3)")
    parser.add_argument("--threads", type=int, default=2,
                        help="torch threads for both (default 2, the trainer's default)")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    np.random.seed(0)
    our_rate, trainer = ours(args.runs, args.steps, warmup=200)
    sb3_rate = stable_baselines3(args.sb3_steps, warmup=1000)
    print(f"torch threads: {args.threads}")
    print(f"oymb lockstep trainer ({2 * args.runs} agents): {our_rate:,.0f} agent-steps/s")
    print(f"stable-baselines3 DQN + HerReplayBuffer (1 agent): {sb3_rate:,.0f} agent-steps/s")
    print(f"ratio: {our_rate / sb3_rate:.1f}")
    print(memory_statement(trainer))


if __name__ == "__main__":
    main()
