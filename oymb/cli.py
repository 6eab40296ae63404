"""Command line: ``python -m oymb train --task NAME ...`` (defaults from the task table)."""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path

from oymb.core.variants import VARIANTS
from oymb.envs.tasks import TASKS
from oymb.experiments.run import DEFAULT_THREADS, Interrupted, JobError, train
from oymb.training.config import Setting, TrainConfig, settings
from oymb.training.divergence import DivergenceError


class Formatter(argparse.HelpFormatter):
    """Help text wrapped at spaces only, so names like robo-medium stay whole."""

    def _split_lines(self, text, width):
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text, width, indent):
        return textwrap.fill(" ".join(text.split()), width, initial_indent=indent,
                             subsequent_indent=indent, break_on_hyphens=False)


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line on stderr and exit status 2."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, formatter_class=Formatter, **kwargs)

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message}\n")


def whole_number(minimum: int, words: str):
    """An argparse type: an integer of at least ``minimum``, refused in one line as not ``words``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} must be a {words} integer")
        return value
    return parse


positive_int = whole_number(1, "positive")
non_negative_int = whole_number(0, "non-negative")


def number(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def variant_names(text: str) -> list[str]:
    """A comma-separated list of variants (``--variants her,per`` or ``--variants her per``)."""
    names = [name for name in text.split(",") if name]
    for name in names:
        if name not in VARIANTS:
            raise argparse.ArgumentTypeError(
                f"unknown variant {name!r}; expected one of: {', '.join(VARIANTS)}")
    return names


def widths(text: str) -> tuple[int, ...]:
    """Comma-separated positive integers: layer widths."""
    return tuple(positive_int(w) for w in text.split(","))


PARSERS = {"positive": positive_int, "count": non_negative_int, "number": number, "choice": str,
           "names": variant_names, "widths": widths}
"""How each kind of setting (``oymb.training.config.setting``) is read from the command line."""


def add_setting(parser: argparse.ArgumentParser, setting: Setting) -> None:
    """The flag of one ``TrainConfig`` field, with its docstring as help."""
    shown = ",".join(setting.default) if isinstance(setting.default, tuple) else setting.default
    helptext = setting.help + ("" if setting.default is None else f" (default {shown})")
    options = {"type": PARSERS[setting.kind], "help": helptext.replace("%", "%%")}
    if setting.kind == "choice":
        options |= {"choices": setting.choices, "metavar": "{" + ",".join(setting.choices) + "}"}
    if setting.kind == "names":
        options |= {"nargs": "+", "metavar": "NAME"}
    if setting.name == "task":
        options |= {"required": True, "metavar": "NAME",
                    "help": f"{setting.help} One of: {', '.join(setting.choices)}."}
    parser.add_argument(setting.flag, **options)


def config_from(args: argparse.Namespace) -> TrainConfig:
    """The ``TrainConfig`` the flags describe; flags left out keep the field's default."""
    given = {s.name: getattr(args, s.name) for s in settings() if getattr(args, s.name) is not None}
    if "variants" in given:
        given["variants"] = tuple(name for names in given["variants"] for name in names)
    return TrainConfig(**given)


def build_parser() -> Parser:
    parser = Parser(prog="oymb", description="OYMB: HER with the Or-Your-Money-Back sampler.")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    tasks = ", ".join(
        f"{t.name} ({t.runs} runs x {t.episodes} episodes)" for t in TASKS.values()
    )
    p = commands.add_parser(
        "train",
        help="train HER and its samplers on one task",
        description=f"Train every run of a task under each variant ({', '.join(VARIANTS)}), "
        f"in lockstep on the same seeds. Tasks: {tasks}. "
        "Flags left out take the task table's (paper-scale) values. Re-running the same "
        "command with the same --out resumes from its last checkpoint.",
    )
    for setting in settings():
        add_setting(p, setting)
    p.add_argument("--threads", type=positive_int, default=DEFAULT_THREADS,
                   help=f"torch threads (default {DEFAULT_THREADS})")
    p.add_argument("--checkpoint-every", type=number, default=120.0, metavar="SECONDS")
    p.add_argument("--out", type=Path, default=Path("results"), help="output folder")
    p.add_argument("--replace-stale", action="store_true",
                   help="replace results or a checkpoint in --out from another config or code")
    s = commands.add_parser(
        "study", help="run a study file's cells of tasks x settings x seeds on Ray",
        description="Run every cell of a study file (TOML) as jobs on Ray: lockstep jobs, or one "
        "Stable-Baselines3 run per job for a cell with runner = \"sb3\"; on this machine by default, "
        "on a cluster with --address. Re-running the same command skips finished jobs.",
    )
    s.add_argument("file", type=Path, help="the study file, e.g. studies/smoke.toml")
    s.add_argument("--out", type=Path, default=Path("study"), help="output folder (default study/)")
    s.add_argument("--address", help="a Ray cluster to join (default: RAY_ADDRESS, else start Ray here)")
    s.add_argument("--chunk-runs", type=positive_int, default=10,
                   help="runs per lockstep job (default 10; an SB3 job is one run)")
    s.add_argument("--list", action="store_true",
                   help="print the study's cells, grids expanded and defaults written in, as a study "
                   "file, and exit (trains nothing)")
    s.add_argument("--record", action="store_true",
                   help="--out is the study's registered record (a confirmatory study's results, made "
                   "by the code of its day): check that every cell is there, from this study file, "
                   "as its JSON says, and train nothing")
    s.add_argument("--set", action="append", metavar="KEY=VALUE", dest="overrides",
                   help="a setting for every cell, replacing the file's (VALUE in TOML syntax, e.g. "
                   "--set timesteps=300): to try a big study file on a small budget; repeatable")
    li = commands.add_parser(
        "studies", help="list the studies: make target, kind, record, file",
        description="Every study file in --folder with a [study] header, as a Markdown table: the make "
        "target that trains it and renders its notebook, its kind (confirmatory, exploratory, pilot), "
        "its record (data folder), its file and how many earlier cells it retests.")
    li.add_argument("--folder", type=Path, default=Path("studies"),
                    help="the study files' folder (default studies/)")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command == "study":
        return study(parser, args)
    if args.command == "studies":
        from oymb.experiments.studies import StudyHeaderError, listing

        try:
            print(listing(args.folder), end="")
        except StudyHeaderError as e:
            parser.error(str(e))
        return 0
    try:
        config = config_from(args).resolve()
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
    from oymb.experiments.lock import LockedError
    from oymb.experiments.result_files import ResultError
    from oymb.experiments.study import StudyError, listing, load_study, parse_overrides, run_study

    try:
        overrides = parse_overrides(args.overrides)
        cells = load_study(args.file, overrides)  # a bad file is refused before anything starts
        if args.list:
            print(listing(cells), end="")
            return 0
        run_study(args.file, args.out, address=args.address, chunk_runs=args.chunk_runs,
                  overrides=overrides, record=args.record)
    except (StudyError, LockedError, ResultError) as e:
        parser.error(str(e))
    return 0
