"""Tables of the report, computed from the results files (never typed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from oymb import robo
from oymb.paper import CLAIMS, verdict
from oymb.result_files import atomic_write_text, read_verified_csv, write_csv
from oymb.tasks import PAPER_TASKS, TASKS

BOOTSTRAP_SAMPLES = 10_000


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


def ratio_with_ci(her: np.ndarray, oymb: np.ndarray, seed: int = 0) -> tuple[float, float, float]:
    """mean(oymb) / mean(her) and its 95% percentile-bootstrap interval over paired runs.

    Runs are paired (run i has the same seed under both variants), so runs are resampled
    together. Resamples with a zero HER mean are dropped; an undefined ratio is NaN.
    """
    her, oymb = np.asarray(her, float), np.asarray(oymb, float)
    ratio = oymb.mean() / her.mean() if her.mean() > 0 else float("nan")
    picks = np.random.default_rng(seed).integers(0, len(her), (BOOTSTRAP_SAMPLES, len(her)))
    her_means, oymb_means = her[picks].mean(axis=1), oymb[picks].mean(axis=1)
    ok = her_means > 0
    if not ok.any():
        return ratio, float("nan"), float("nan")
    low, high = np.percentile(oymb_means[ok] / her_means[ok], [2.5, 97.5])
    return float(ratio), float(low), float(high)


def results_table(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per task: final successes per variant, their ratio with CI, the paper's claim."""
    finals = final_successes(frame)
    rows = []
    for task in [t for t in TASKS if t in set(finals.task)]:
        by = finals[finals.task == task].pivot(index="run", columns="variant", values="final")
        ratio, low, high = ratio_with_ci(by["her"].to_numpy(), by["oymb"].to_numpy())
        claim = CLAIMS[task]
        rows.append({
            "task": task,
            "runs": len(by),
            "episodes": int(frame[frame.task == task].episode.max()) + 1,
            "her_final_mean": by["her"].mean(),
            "oymb_final_mean": by["oymb"].mean(),
            "ratio": ratio,
            "ratio_ci_low": low,
            "ratio_ci_high": high,
            "paper_claim": claim.text,
            "verdict": verdict(claim, ratio, low, high),
        })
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
