"""A rule for lambda (docs/design.md, "A rule for lambda"): each cell of ``studies/why-rule.toml``
with the capped box beside HER and the paper's box, read from the study's judged comparisons
(``oymb.analysis.why.why_table``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

from oymb.analysis.confirm_report import finals as run_finals
from oymb.analysis.stats import CONFIDENCE, RESAMPLES
from oymb.analysis.why import Cells, agent_and_task, cell_facts, last_evaluation
from oymb.experiments.study import Cell, arm_variant, cell_paths, load_study

RULE, BOX, BASELINE = "oymb-capped", "oymb", "her"
COMPARISONS = {"rule_vs_her": (RULE, BASELINE), "box_vs_her": (BOX, BASELINE), "rule_vs_box": (RULE, BOX)}
"""The three comparisons each cell makes, by the name of their columns' prefix."""


def gain_kept(rule: np.ndarray, box: np.ndarray, baseline: np.ndarray,
              seed: int = 0) -> tuple[float, float, float]:
    """The share of the box's gain over the baseline that the rule keeps, (mean rule - mean
    baseline) / (mean box - mean baseline), on paired runs, with a paired BCa interval
    (``scipy.stats.bootstrap``); NaN where the box's mean is not above the baseline's, and
    NaN bounds where every resample gives the same value."""
    def kept(r, b, h, axis=-1):
        gain = np.mean(b, axis=axis) - np.mean(h, axis=axis)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(gain > 0, (np.mean(r, axis=axis) - np.mean(h, axis=axis)) / gain, np.nan)

    point = float(kept(rule, box, baseline))
    if not np.isfinite(point):
        return np.nan, np.nan, np.nan
    with np.errstate(all="ignore"):
        found = stats.bootstrap((rule, box, baseline), kept, paired=True, vectorized=True, method="BCa",
                                confidence_level=CONFIDENCE, n_resamples=RESAMPLES,
                                random_state=np.random.default_rng(seed))
    low, high = found.confidence_interval
    return point, float(low), float(high)


def rule_table(verdicts: pd.DataFrame, design: list[Cell], cells: Cells) -> pd.DataFrame:
    """One row per cell: its agent and task, each arm's mean final successes, the three
    comparisons' ratios with their intervals and verdicts (from ``verdicts``, Holm within each
    family), the share of the box's gain the rule keeps, each arm's last greedy evaluation success
    and its minibatches' mean share of successful tuples."""
    described = {cell.name: agent_and_task(cell) for cell in design}
    rows = []
    for name in dict.fromkeys(verdicts.cell):
        frame, diagnostics = cells[name]
        paired = run_finals(frame)[[BASELINE, BOX, RULE]].dropna()
        agent, task = described[name]
        row = {"cell": name, "agent": agent, "task": task, "runs": len(paired),
               **{f"{v}_final_mean": paired[v].mean() for v in (BASELINE, BOX, RULE)}}
        for prefix, (variant, baseline) in COMPARISONS.items():
            found = verdicts[(verdicts.cell == name) & (verdicts.variant == variant)
                             & (verdicts.baseline == baseline)]
            judged = found.iloc[0] if len(found) else None
            for column in ("ratio", "ratio_ci_low", "ratio_ci_high", "verdict"):
                row[f"{prefix}_{column}"] = judged[column] if judged is not None else np.nan
        kept = gain_kept(*(paired[v].to_numpy(float) for v in (RULE, BOX, BASELINE)))
        row.update(gain_kept=kept[0], gain_kept_low=kept[1], gain_kept_high=kept[2])
        row.update({f"{v}_eval": last_evaluation(diagnostics, v) for v in (BASELINE, BOX, RULE)})
        shares = {v: cell_facts(frame, None, v, BASELINE) for v in (BOX, RULE)}
        row[f"{BASELINE}_batch_share"] = shares[BOX]["her_batch_share"]
        row.update({f"{v}_batch_share": shares[v]["her_batch_share"] + shares[v]["extra_share"]
                    for v in (BOX, RULE)})
        rows.append(row)
    return pd.DataFrame(rows)


def cost_by_cell(study_file: Path | str, out: Path | str) -> pd.DataFrame:
    """Job-hours of each cell's arms, by variant, from its JSON, with a total row. A study's
    families may judge the same cells, so the cost is counted per cell, not per family; a job two
    cells share (an arm with the same settings) counts in the first that lists it."""
    rows, seen = [], set()
    for cell in load_study(study_file):
        jobs = json.loads(cell_paths(Path(out), cell)[1].read_text())["jobs"]
        fresh = [job for job in jobs if (job["arm"], job["job"]) not in seen]
        seen.update((job["arm"], job["job"]) for job in jobs)
        hours = {v: 0.0 for v in cell.config.variants}
        for job in fresh:
            hours[arm_variant(job["arm"], cell.config.variants)] += job["wall_time_s"] / 3600
        rows.append({"cell": cell.name, "runs": cell.config.runs, "jobs": len(fresh),
                     **{f"{v}_job_hours": h for v, h in hours.items()}, "job_hours": sum(hours.values())})
    table = pd.DataFrame(rows)
    total = {"cell": "all", "runs": int(table.runs.sum()), "jobs": int(table.jobs.sum()),
             **{c: float(table[c].sum()) for c in table.columns if c.endswith("job_hours")}}
    return pd.concat([table, pd.DataFrame([total])], ignore_index=True)
