"""Tables of the report, computed from the results files (never typed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd

from oymb import robo
from oymb.paper import CLAIMS, Claim, verdict
from oymb.result_files import atomic_write_text, read_verified_csv, write_csv
from oymb.stats import compare, runs_to_settle
from oymb.tasks import PAPER_TASKS, TASKS


def load_results(results_dir: Path | str, tasks=PAPER_TASKS) -> pd.DataFrame:
    """The tasks' per-episode results in one frame, each CSV checked against the SHA-256 its
    JSON records (``ResultError`` for one that was edited or damaged)."""
    folder = Path(results_dir)
    return pd.concat([read_verified_csv(folder / f"{t}.csv", folder / f"{t}.json") for t in tasks],
                     ignore_index=True)


def final_successes(frame: pd.DataFrame) -> pd.DataFrame:
    """Cumulative real-goal successes at each run's last episode: task, variant, run, final."""
    last = frame.sort_values("episode").groupby(["task", "variant", "run"]).tail(1)
    return last.rename(columns={"cumulative_successes": "final"})[
        ["task", "variant", "run", "final"]
    ].sort_values(["task", "variant", "run"]).reset_index(drop=True)


def paired_finals(finals: pd.DataFrame, task: str) -> pd.DataFrame:
    """Final successes of ``task`` with one row per run and a column per variant."""
    return finals[finals.task == task].pivot(index="run", columns="variant", values="final")


def comparison_row(oymb: np.ndarray, her: np.ndarray, claim: Claim) -> dict:
    """The statistics of one comparison against a claim: the ratio with its paired BCa interval,
    the permutation test's p, the probability of improvement, the verdict and, while it is
    inconclusive, the paired runs that would settle it."""
    c = compare(oymb, her)
    judged = verdict(claim, c.ratio, c.ratio_low, c.ratio_high)
    return {
        "runs": c.runs, "her_final_mean": c.her_mean, "oymb_final_mean": c.oymb_mean,
        "ratio": c.ratio, "ratio_ci_low": c.ratio_low, "ratio_ci_high": c.ratio_high,
        "p_value": c.p_value, "p_improvement": c.improvement,
        "p_improvement_low": c.improvement_low, "p_improvement_high": c.improvement_high,
        "paper_claim": claim.text, "verdict": judged,
        "runs_to_settle": runs_to_settle(oymb, her, claim.factor) if judged == "inconclusive" else math.nan,
    }


def results_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per task: final successes per variant, their comparison, the paper's claim."""
    finals = final_successes(frame)
    rows = []
    for task in [t for t in TASKS if t in set(finals.task)]:
        by = paired_finals(finals, task)
        row = comparison_row(by["oymb"].to_numpy(), by["her"].to_numpy(), CLAIMS[task])
        rows.append({"task": task, "episodes": int(frame[frame.task == task].episode.max()) + 1, **row})
    return pd.DataFrame(rows)


def hyperparameter_table() -> pd.DataFrame:
    """Paper Table 3 (OYMB's settings per task) with the episode and DQN settings beside it."""
    return pd.DataFrame([
        {
            "task": t.name, "lambda": t.lam, "delta_lambda": t.delta, "lambda_min_max": t.lam_limit,
            "episode_length": t.episode_length, "episodes": t.episodes, "runs": t.runs,
            "hidden": "x".join(map(str, t.dqn.hidden)), "batch_size": t.dqn.batch_size,
            "learning_rate": t.dqn.learning_rate, "gamma": t.dqn.gamma,
            "epsilon": f"{t.dqn.epsilon_start} -> {t.dqn.epsilon_end}",
        }
        for t in map(TASKS.get, PAPER_TASKS)
    ])


def lidar_table() -> pd.DataFrame:
    """Paper Table 1, from the environment's own LIDAR table."""
    last = len(robo.LIDAR_TABLE) - 1
    return pd.DataFrame([
        {"squares_away": f">={k}" if i == last else str(k), "reading_low": lo, "reading_high": hi}
        for i, (k, lo, hi) in enumerate(robo.LIDAR_TABLE)
    ])


def to_markdown(frame: pd.DataFrame, digits: int = 3) -> str:
    """A GitHub-flavoured Markdown table."""
    def cell(v) -> str:
        return f"{v:.{digits}g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(frame.columns) + " |", "|" + "---|" * len(frame.columns)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in frame.itertuples(index=False)]
    return "\n".join(lines) + "\n"


def write_table(frame: pd.DataFrame, stem: Path) -> None:
    """``stem``.csv and ``stem``.md, written atomically."""
    write_csv(stem.with_suffix(".csv"), frame)
    atomic_write_text(stem.with_suffix(".md"), to_markdown(frame))
