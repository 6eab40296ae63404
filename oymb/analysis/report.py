"""Tables of the report, computed from the results files (never typed).

Every comparison is a variant against a baseline (``oymb.core.variants.BASELINE`` unless named) on
the same seeds, by final cumulative real-goal successes; a table's comparisons are judged in
families by ``oymb.analysis.stats.decide`` (docs/design.md, "Statistics").
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.analysis.paper import HELPS, Claim, claim_for, is_paper_claim
from oymb.analysis.stats import compare, decide, runs_to_settle, threshold
from oymb.core.variants import BASELINE, VARIANTS
from oymb.envs import robo
from oymb.envs.tasks import PAPER_TASKS, TASKS
from oymb.experiments.result_files import atomic_write_text, read_verified_csv, write_csv

PAPER_FAMILY = "paper claims"
"""The Holm family of the paper-scale table's five claims (its other comparisons are "other")."""


def load_results(results_dir: Path | str, tasks=PAPER_TASKS) -> pd.DataFrame:
    """The tasks' per-episode results in one frame, each CSV checked against the SHA-256 its
    JSON records (``ResultError`` for one that was edited or damaged)."""
    folder = Path(results_dir)
    return pd.concat([read_verified_csv(folder / f"{t}.csv.gz", folder / f"{t}.json") for t in tasks],
                     ignore_index=True)


def in_order(variants: Iterable[str]) -> list[str]:
    """The distinct variant names in ``variants``, in the registry's order (names it does not
    know after them, sorted)."""
    present = set(variants)
    return [v for v in VARIANTS if v in present] + sorted(present - set(VARIANTS))


def comparisons(variants: Iterable[str], baseline: str = BASELINE,
                pairs: Sequence[tuple[str, str]] = ()) -> list[tuple[str, str]]:
    """(variant, baseline) pairs to compare: every variant present against ``baseline`` (if it
    is present), in the registry's order, then each of ``pairs`` whose two variants are present
    and that is not already listed."""
    present = in_order(variants)
    found = [(v, baseline) for v in present if v != baseline] if baseline in present else []
    found += [tuple(p) for p in pairs if set(p) <= set(present) and tuple(p) not in found]
    return found


def final_successes(frame: pd.DataFrame) -> pd.DataFrame:
    """Cumulative real-goal successes at each run's last episode: task, variant, run, final."""
    last = frame.sort_values("episode").groupby(["task", "variant", "run"]).tail(1)
    return last.rename(columns={"cumulative_successes": "final"})[
        ["task", "variant", "run", "final"]
    ].sort_values(["task", "variant", "run"]).reset_index(drop=True)


def paired_finals(finals: pd.DataFrame, task: str) -> pd.DataFrame:
    """Final successes of ``task`` with one row per run and a column per variant."""
    return finals[finals.task == task].pivot(index="run", columns="variant", values="final")


def comparison_row(variant_runs: np.ndarray, baseline_runs: np.ndarray, claim: Claim,
                   variant: str, baseline: str = BASELINE, family: str = "") -> dict:
    """The statistics of one comparison, before its family is judged (``judged``): the ratio
    with its paired BCa interval, the permutation test's raw p, the probability of improvement,
    the claim it is judged against, and the paired runs that would settle it."""
    c = compare(variant_runs, baseline_runs)
    return {
        "variant": variant, "baseline": baseline, "runs": c.runs,
        "baseline_final_mean": c.baseline_mean, "variant_final_mean": c.variant_mean,
        "ratio": c.ratio, "ratio_ci_low": c.ratio_low, "ratio_ci_high": c.ratio_high,
        "p_value": c.p_value, "p_holm": math.nan, "p_improvement": c.improvement,
        "p_improvement_low": c.improvement_low, "p_improvement_high": c.improvement_high,
        "claim": claim.text, "family": family, "verdict": "", "claim_verdict": "",
        "runs_to_settle": runs_to_settle(variant_runs, baseline_runs, threshold(claim)),
        "_comparison": c, "_claim": claim,
    }


def judged(rows: list[dict]) -> pd.DataFrame:
    """``comparison_row``s as a table, each family judged by ``oymb.analysis.stats.decide``: the
    Holm-adjusted p, the verdict, the claim's verdict, and the runs to settle only where the
    claim's verdict is inconclusive."""
    rows = [dict(r) for r in rows]
    for family in dict.fromkeys(r["family"] for r in rows):
        members = [r for r in rows if r["family"] == family]
        for r, d in zip(members, decide([(r["_comparison"], r["_claim"]) for r in members])):
            r.update(p_holm=d.p_holm, verdict=d.verdict, claim_verdict=d.claim_verdict)
            if d.claim_verdict != "inconclusive":
                r["runs_to_settle"] = math.nan
    return pd.DataFrame([{k: v for k, v in r.items() if not k.startswith("_")} for r in rows])


def compared(frame: pd.DataFrame, family: str, otherwise: Claim, baseline: str = BASELINE,
             pairs: Sequence[tuple[str, str]] = (), paper_claims: bool = True) -> list[dict]:
    """The comparison rows of one task's frame, all in ``family``: each variant present against
    ``baseline``, then each of ``pairs``; judged against the paper's claim where it made one
    (unless ``paper_claims`` is false), else against ``otherwise``."""
    task = frame.task.iloc[0]
    by = paired_finals(final_successes(frame), task)
    rows = []
    for variant, against in comparisons(by.columns, baseline, pairs):
        both = by[[variant, against]].dropna()
        claim = claim_for(task, variant, against, otherwise) if paper_claims else otherwise
        rows.append(comparison_row(both[variant].to_numpy(), both[against].to_numpy(), claim,
                                   variant, against, family))
    return rows


def results_table(frame: pd.DataFrame, baseline: str = BASELINE,
                  pairs: Sequence[tuple[str, str]] = ()) -> pd.DataFrame:
    """One row per task and comparison (each variant present against ``baseline``, then
    ``pairs``): final successes, their comparison, the claim and the verdicts. The paper's five
    claims are one Holm family; every other comparison (the paper makes no claim about it;
    judged "helps") is the family "other"."""
    rows = []
    for task in [t for t in TASKS if t in set(frame.task)]:
        part = frame[frame.task == task]
        episodes = int(part.episode.max()) + 1
        for row in compared(part, "other", HELPS, baseline, pairs):
            if is_paper_claim(task, row["variant"], row["baseline"]):
                row["family"] = PAPER_FAMILY
            rows.append({"task": task, "episodes": episodes, **row})
    return judged(rows)


def hyperparameter_table() -> pd.DataFrame:
    """Paper Table 2 (OYMB's settings per task) with the episode and DQN settings beside it."""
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
