"""The study's tables (REPORT.md, "Beyond the paper"), computed from a study's cells.

Cells follow the naming of ``studies/beyond.toml``: ``A-<task>`` (the paper's settings),
``B-<task>-horizon-<h>`` (epsilon horizon), ``C-<task>-lam-<lambda>`` (constant lambda) and
``D-<task>-future`` (HER's "future" strategy). Every comparison is OYMB against HER on the same
seeds, by final cumulative real-goal successes (``oymb.report.comparison_row``).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pandas as pd

from oymb.paper import CLAIMS, Claim
from oymb.report import comparison_row, final_successes, paired_finals
from oymb.result_files import read_verified_csv
from oymb.study import Cell, cell_paths, load_study

NAMES = {
    "A": re.compile(r"^A-(?P<task>[a-z-]+)$"),
    "B": re.compile(r"^B-(?P<task>[a-z-]+)-horizon-(?P<setting>[0-9.]+)$"),
    "C": re.compile(r"^C-(?P<task>[a-z-]+)-lam-(?P<setting>[0-9.]+)$"),
    "D": re.compile(r"^D-(?P<task>[a-z-]+)-future$"),
}
AT_LEAST_AS_WELL = Claim("at least as well", 1.0, True)
"""What a comparison outside the paper's five claims is judged against."""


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


def compared(frame: pd.DataFrame, claim: Claim) -> dict:
    finals = final_successes(frame)
    by = paired_finals(finals, frame.task.iloc[0])
    return comparison_row(by["oymb"].to_numpy(), by["her"].to_numpy(), claim)


def verdict_table(cells: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """A: each task at the paper's settings against the paper's claim."""
    return pd.DataFrame([{"cell": name, "task": task, **compared(cells[name], CLAIMS[task])}
                         for task, _, name in grouped(cells, "A")])


def setting_table(cells: dict[str, pd.DataFrame], group: str, setting: str) -> pd.DataFrame:
    """B or C: OYMB against HER at each value of ``setting`` (judged "at least as well")."""
    rows = [{"cell": name, "task": task, setting: float(value), **compared(cells[name], AT_LEAST_AS_WELL)}
            for task, value, name in grouped(cells, group)]
    return pd.DataFrame(rows)


def future_table(cells: dict[str, pd.DataFrame]) -> pd.DataFrame:
    """D against A: OYMB's ratio over HER under "final" (A's first runs, as many as D has) and
    under "future", per task."""
    rows = []
    for task, _, name in grouped(cells, "D"):
        future = cells[name]
        runs = future.run.nunique()
        for strategy, frame in (("final", cells.get(f"A-{task}")), ("future", future)):
            if frame is None:
                continue
            frame = frame[frame.run < runs]
            rows.append({"cell": name if strategy == "future" else f"A-{task}", "task": task,
                         "her_strategy": strategy, **compared(frame, AT_LEAST_AS_WELL)})
    return pd.DataFrame(rows)


def study_tables(cells: dict[str, pd.DataFrame]) -> dict[str, pd.DataFrame]:
    """Every table of the study, by the stem it is written under in ``tables/``."""
    return {
        "study_verdicts": verdict_table(cells),
        "study_epsilon_horizon": setting_table(cells, "B", "epsilon_horizon"),
        "study_lambda": setting_table(cells, "C", "lam"),
        "study_future": future_table(cells),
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
