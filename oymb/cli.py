"""Command line: ``python -m oymb train --task NAME ...`` (defaults from the task table)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from oymb.config import VARIANTS, TrainConfig
from oymb.divergence import DivergenceError
from oymb.run import DEFAULT_THREADS, Interrupted, JobError, train
from oymb.tasks import TASKS


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive integer")
    return value


def non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a non-negative integer")
    return value


def number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def build_parser() -> Parser:
    parser = Parser(prog="oymb", description="OYMB: HER with the Or-Your-Money-Back sampler.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    tasks = ", ".join(
        f"{t.name} ({t.runs} runs x {t.episodes} episodes)" for t in TASKS.values()
    )
    p = commands.add_parser(
        "train",
        help="train HER and HER+OYMB on one task",
        description=f"Train every run of a task under HER and HER+OYMB. Tasks: {tasks}. "
        "Flags left out take the task table's (paper-scale) values. Re-running the same "
        "command with the same --out resumes from its last checkpoint.",
    )
    p.add_argument("--task", required=True, choices=list(TASKS), metavar="NAME",
                   help=f"one of: {', '.join(TASKS)}")
    p.add_argument("--runs", type=positive_int, help="runs per variant")
    p.add_argument("--episodes", type=positive_int, help="episodes per run")
    p.add_argument("--seed", type=non_negative_int, default=0, help="root seed (default 0)")
    p.add_argument("--lam", type=number, help="OYMB's initial lambda, in [0, 1]")
    p.add_argument("--delta", type=number, help="OYMB's per-episode factor on lambda, > 0")
    p.add_argument("--lam-limit", type=number, help="OYMB's floor (delta < 1) or cap (delta > 1)")
    p.add_argument("--variants", nargs="+", choices=VARIANTS, default=list(VARIANTS))
    p.add_argument("--her-strategy", choices=("final", "future"), default="final")
    p.add_argument("--her-k", type=positive_int, default=4, help="goals per step for 'future'")
    p.add_argument("--epsilon-horizon", type=number, default=1.0, metavar="FRACTION",
                   help="fraction of the episodes over which epsilon anneals to 0.01 (default 1)")
    p.add_argument("--first-run", type=non_negative_int, default=0,
                   help="index of the first run: trains runs FIRST .. FIRST + RUNS - 1 (default 0)")
    p.add_argument("--capacity", type=positive_int, help="memory slots per agent")
    p.add_argument("--batch-size", type=positive_int, help="minibatch size (default 64)")
    p.add_argument("--threads", type=positive_int, default=DEFAULT_THREADS,
                   help=f"torch threads (default {DEFAULT_THREADS})")
    p.add_argument("--checkpoint-every", type=number, default=120.0, metavar="SECONDS")
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    p.add_argument("--replace-stale", action="store_true",
                   help="replace results or a checkpoint in --out from another config or code")
    s = commands.add_parser(
        "study", help="run a study file's cells of tasks x settings x seeds on Ray",
        description="Run every cell of a study file (TOML) as lockstep jobs on Ray: on this machine "
        "by default, on a cluster with --address. Re-running the same command skips finished jobs.",
    )
    s.add_argument("file", type=Path, help="the study file, e.g. studies/smoke.toml")
    s.add_argument("--out", type=Path, default=Path("study"), help="output folder (default study/)")
    s.add_argument("--address", help="a Ray cluster to join (default: RAY_ADDRESS, else start Ray here)")
    s.add_argument("--chunk-runs", type=positive_int, default=10, help="runs per job (default 10)")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "study":
        return study(parser, args)
    config = TrainConfig(
        task=args.task, runs=args.runs, episodes=args.episodes, seed=args.seed, lam=args.lam,
        delta=args.delta, lam_limit=args.lam_limit, variants=tuple(args.variants),
        her_strategy=args.her_strategy, her_k=args.her_k, capacity=args.capacity,
        batch_size=args.batch_size, epsilon_horizon=args.epsilon_horizon, first_run=args.first_run,
    )
    try:
        config = config.resolve()
        if args.checkpoint_every <= 0:
            raise ValueError(f"--checkpoint-every must be > 0 seconds, got {args.checkpoint_every}")
        train(config, args.out, checkpoint_every=args.checkpoint_every, threads=args.threads,
              replace_stale=args.replace_stale)
    except (ValueError, JobError) as e:
        parser.error(str(e))
    except DivergenceError as e:
        print(f"oymb: diverged: {e}; the last good checkpoint is kept", file=sys.stderr)
        return 1
    except Interrupted as e:
        print(f"oymb: {e}; run the same command again to resume", file=sys.stderr)
        return 128 + e.signum
    return 0


def study(parser: Parser, args: argparse.Namespace) -> int:
    from oymb.lock import LockedError
    from oymb.result_files import ResultError
    from oymb.study import StudyError, load_study, run_study

    try:
        load_study(args.file)  # a bad file is refused before anything starts
        run_study(args.file, args.out, address=args.address, chunk_runs=args.chunk_runs)
    except (StudyError, LockedError, ResultError) as e:
        parser.error(str(e))
    return 0
