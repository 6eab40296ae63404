"""The study's tables (REPORT.md, "Beyond the paper"), computed from a study's cells.

Cells follow the naming of ``studies/beyond.toml``: ``A-<task>`` (the paper's settings),
``B-<task>-horizon-<h>`` (epsilon horizon), ``C-<task>-lam-<lambda>`` (constant lambda) and
``D-<task>-future`` (HER's "future" strategy). Every comparison is a variant of the cell
against the baseline (``oymb.core.variants.BASELINE`` unless named) on the same seeds, plus any
pair the caller names, by final cumulative real-goal successes (``oymb.analysis.report.compared``); each
table is one Holm family, judged by ``oymb.analysis.stats.decide``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from oymb.analysis.paper import AT_LEAST_AS_WELL, HELPS
from oymb.analysis.report import compared, judged
from oymb.core.variants import BASELINE
from oymb.experiments.result_files import read_verified_csv
from oymb.experiments.study import Cell, cell_paths, load_study

NAMES = {
    "A": re.compile(r"^A-(?P<task>[a-z-]+)$"),
    "B": re.compile(r"^B-(?P<task>[a-z-]+)-horizon-(?P<setting>[0-9.]+)$"),
    "C": re.compile(r"^C-(?P<task>[a-z-]+)-lam-(?P<setting>[0-9.]+)$"),
    "D": re.compile(r"^D-(?P<task>[a-z-]+)-future$"),
}


def load_cells(study_file: Path | str, out: Path | str) -> dict[str, pd.DataFrame]:
    """Every cell's rows (each checked against its JSON's SHA-256), by cell name."""
    cells: list[Cell] = load_study(study_file)
    return {cell.name: read_verified_csv(*cell_paths(Path(out), cell)) for cell in cells}


def grouped(cells: dict[str, pd.DataFrame], group: str) -> list[tuple[str, str | None, str]]:
    """(task, setting, cell name) of the group's cells, in the study file's order."""
    found = []
    for name in cells:
        match = NAMES[group].match(name)
        if match:
            found.append((match["task"], match.groupdict().get("setting"), name))
    return found


def verdict_table(cells: dict[str, pd.DataFrame], baseline: str = BASELINE,
                  pairs: Sequence[tuple[str, str]] = ()) -> pd.DataFrame:
    """A: each task at the paper's settings, the paper's variant against the paper's claim
    (any other comparison judged "helps"); one family."""
    return judged([{"cell": name, "task": task, **row}
                   for task, _, name in grouped(cells, "A")
                   for row in compared(cells[name], "study_verdicts", HELPS, baseline, pairs)])


def setting_table(cells: dict[str, pd.DataFrame], group: str, setting: str, baseline: str = BASELINE,
                  pairs: Sequence[tuple[str, str]] = ()) -> pd.DataFrame:
    """B or C: each variant against the baseline at each value of ``setting``, judged "at least
    as well" (non-inferior); the group is one family."""
    family = {"B": "study_epsilon_horizon", "C": "study_lambda"}.get(group, f"study_{group}")
    return judged([{"cell": name, "task": task, setting: float(value), **row}
                   for task, value, name in grouped(cells, group)
                   for row in compared(cells[name], family, AT_LEAST_AS_WELL, baseline, pairs,
                                       paper_claims=False)])


def future_table(cells: dict[str, pd.DataFrame], baseline: str = BASELINE,
                 pairs: Sequence[tuple[str, str]] = ()) -> pd.DataFrame:
    """D against A: each variant's ratio over the baseline under "final" (A's first runs, as
    many as D has) and under "future", per task, judged "at least as well"; one family."""
    rows = []
    for task, _, name in grouped(cells, "D"):
        future = cells[name]
        runs = future.run.nunique()
        for strategy, frame in (("final", cells.get(f"A-{task}")), ("future", future)):
            if frame is None:
                continue
            frame = frame[frame.run < runs]
            rows += [{"cell": name if strategy == "future" else f"A-{task}", "task": task,
                      "her_strategy": strategy, **row}
                     for row in compared(frame, "study_future", AT_LEAST_AS_WELL, baseline, pairs,
                                         paper_claims=False)]
    return judged(rows)


def study_tables(cells: dict[str, pd.DataFrame], baseline: str = BASELINE,
                 pairs: Sequence[tuple[str, str]] = ()) -> dict[str, pd.DataFrame]:
    """Every table of the study, by the stem it is written under in ``tables/``: each variant
    against ``baseline`` and each of ``pairs``, every table one Holm family."""
    return {
        "study_verdicts": verdict_table(cells, baseline, pairs),
        "study_epsilon_horizon": setting_table(cells, "B", "epsilon_horizon", baseline, pairs),
        "study_lambda": setting_table(cells, "C", "lam", baseline, pairs),
        "study_future": future_table(cells, baseline, pairs),
    }


def time_table(study_file: Path | str, out: Path | str,
               cores: tuple[int, ...] = (2, 16, 64, 256)) -> pd.DataFrame:
    """The study's cost from its JSON files: its jobs (each counted once, however many cells
    share it), their summed time and largest peak memory, the wall time of the sessions that
    ran it, and an estimate for N cores (jobs spread evenly, never under the longest job)."""
    jobs = {}
    for cell in load_study(study_file):
        meta = json.loads(cell_paths(Path(out), cell)[1].read_text())
        jobs.update({(job["arm"], job["job"]): job for job in meta["jobs"]})
    log = Path(out) / "study.json"
    sessions = json.loads(log.read_text())["sessions"] if log.exists() else []
    seconds = [job["wall_time_s"] for job in jobs.values()]
    row = {
        "jobs": len(jobs), "agent_steps": sum(job["agent_steps"] for job in jobs.values()),
        "job_hours": sum(seconds) / 3600, "longest_job_hours": max(seconds) / 3600,
        "peak_job_rss_gib": max(job["peak_rss_mib"] for job in jobs.values()) / 1024,
        "sessions": len(sessions), "session_wall_hours": sum(s["wall_time_s"] for s in sessions) / 3600,
    }
    for n in cores:
        row[f"est_hours_{n}_cores"] = max(sum(seconds) / n, max(seconds)) / 3600
    return pd.DataFrame([row])
