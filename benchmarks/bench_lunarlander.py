"""Agent-steps per second of oymb's lockstep trainer against Stable-Baselines3's DQN + HER.

Both train on the same LunarLander goal env with the same network (64, 32), batch 64, one
update per environment step and HER "final" goals, under the same torch thread setting.
Timed blocks of the two alternate and the ratio is the median of the per-block ratios: this
machine's speed drifts by tens of percent within minutes.
Also states the memory of a paper-scale LunarLander run (30 agents x 1000 episodes).
Run: make bench  (or python benchmarks/bench_lunarlander.py --help)
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np
import torch

from oymb.envs.tasks import get_task, make_goal_env
from oymb.experiments.run import DEFAULT_THREADS
from oymb.training.config import TrainConfig
from oymb.training.trainer import LockstepTrainer

GIB = 2**30
GOAL = 20.0
"""Agent-steps per second of ours at 30 agents over SB3's (issue 51)."""


class Ours:
    """Our lockstep trainer on paper-scale LunarLander agents, timed in blocks of steps."""

    def __init__(self, runs: int, warmup: int, variants: tuple[str, ...] = ("her", "oymb")):
        self.trainer = LockstepTrainer(TrainConfig("lunarlander", runs=runs, variants=variants))
        for _ in range(warmup):
            self.trainer.step()

    @classmethod
    def single(cls, warmup: int) -> Ours:
        return cls(1, warmup, variants=("oymb",))

    def rate(self, steps: int) -> float:
        """Agent-steps per second over the next ``steps`` lockstep steps."""
        done, started = 0, time.perf_counter()
        for _ in range(steps):
            done += int((~self.trainer.finished).sum())
            self.trainer.step()
        return done / (time.perf_counter() - started)


class StableBaselines3:
    """Stable-Baselines3's DQN with its HerReplayBuffer ("final" goals), timed in blocks."""

    def __init__(self, warmup: int):
        from stable_baselines3 import DQN, HerReplayBuffer

        self.model = DQN(
            "MultiInputPolicy", make_goal_env("lunarlander"), policy_kwargs={"net_arch": [64, 32]},
            batch_size=64, train_freq=1, gradient_steps=1, learning_starts=warmup,
            buffer_size=200_000, replay_buffer_class=HerReplayBuffer,
            replay_buffer_kwargs={"goal_selection_strategy": "final", "n_sampled_goal": 1},
            seed=0, verbose=0,
        )
        self.model.learn(warmup + 200)  # HER needs finished episodes before it can sample

    def rate(self, steps: int) -> float:
        started = time.perf_counter()
        self.model.learn(steps, reset_num_timesteps=False)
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
    parser.add_argument("--steps", type=int, default=300, help="lockstep steps per block (ours)")
    parser.add_argument("--sb3-steps", type=int, default=600, help="steps per block (SB3)")
    parser.add_argument("--blocks", type=int, default=5,
                        help="timed blocks of each, alternated (this machine's speed drifts)")
    parser.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                        help=f"torch threads for both (default {DEFAULT_THREADS}, the trainer's)")
    parser.add_argument("--scaling", type=int, nargs="*", default=[1, 10, 30, 60, 120],
                        help="agent counts whose lockstep speed to print (none: skip)")
    parser.add_argument("--scaling-steps", type=int, default=200, help="lockstep steps timed per count")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    np.random.seed(0)
    ours, sb3 = Ours(args.runs, warmup=200), StableBaselines3(warmup=1000)
    pairs = np.array([(ours.rate(args.steps), sb3.rate(args.sb3_steps)) for _ in range(args.blocks)])
    print(f"torch threads: {args.threads}")
    print(f"oymb lockstep trainer ({2 * args.runs} agents): {np.median(pairs[:, 0]):,.0f} agent-steps/s")
    print(f"stable-baselines3 DQN + HerReplayBuffer (1 agent): {np.median(pairs[:, 1]):,.0f} agent-steps/s")
    ratios = pairs[:, 0] / pairs[:, 1]
    blocks = ", ".join(f"{r:.1f}" for r in ratios)
    print(f"per-block ratios (each block of ours next to one of SB3's): {blocks}")
    ratio = float(np.median(ratios))
    print(f"ratio: {ratio:.1f} (median of {args.blocks} paired blocks); goal at least {GOAL:.0f}: "
          f"{'met' if ratio >= GOAL else 'NOT met'}")
    print(memory_statement(ours.trainer))
    print("scaling (agent-steps/s of one lockstep job, to size a study's --chunk-runs; "
          "agents = 2 x runs):")
    for agents in args.scaling:
        trainer = Ours.single(warmup=50) if agents == 1 else Ours(agents // 2, warmup=50)
        print(f"  {agents:4d} agents: {trainer.rate(args.scaling_steps):,.0f} agent-steps/s")


if __name__ == "__main__":
    main()
