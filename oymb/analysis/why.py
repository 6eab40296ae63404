"""When and why OYMB helps (docs/design.md, "When and why: the pilot"): each cell's gain, the
quantities that might order it, and how well each does, across the cells of every study.

A cell's gain is OYMB's mean final successes over HER's on its paired runs (the ratio the study
tables judge). The candidates are read from HER's arm, which a user can measure before trying
OYMB (its real-goal success rate, its minibatches' success share), and from OYMB's arm (the
extra success share it gives) and diagnostics where the cell has them (its reuse of pooled tuples,
per episode in lockstep and per ``diagnostics_every`` steps in Stable-Baselines3, so not comparable
across runners; its over-estimation against HER's, lockstep only). How well each orders the gains
is Spearman's rank correlation (``scipy.stats.spearmanr``) over the cells that have it.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd
from scipy import stats

from oymb.analysis.confirm_report import finals as run_finals

PREDICTORS = {
    "her_success_rate": "HER's real-goal successes per episode",
    "her_batch_share": "HER's share of successful tuples in a minibatch",
    "extra_share": "OYMB's share of successful tuples in a minibatch minus HER's",
    "reuse": "OYMB's draws per pooled tuple per diagnostics period (the larger pool's mean)",
    "overestimation": "OYMB's mean Q(s0) - discounted return, minus HER's",
}
"""Every quantity ``cell_facts`` reads, in the words of the figure's axes."""

BATCH_SHARE = ("nonzero_fraction", "batch_success")
"""The successful share of a minibatch: the lockstep runner's column, then Stable-Baselines3's."""


def _share(frame: pd.DataFrame) -> float:
    column = next((c for c in BATCH_SHARE if c in frame.columns), None)
    return float(frame[column].mean()) if column else np.nan


def cell_facts(frame: pd.DataFrame, diagnostics: pd.DataFrame | None = None,
               variant: str = "oymb", baseline: str = "her") -> dict:
    """One cell's gain and candidates, from its rows (and its diagnostics, where it has them)."""
    paired = run_finals(frame)[[baseline, variant]].dropna()
    runs = paired.index
    base, treated = paired[baseline].to_numpy(float), paired[variant].to_numpy(float)
    her, oymb = frame[frame.variant == baseline], frame[frame.variant == variant]
    facts = {
        "runs": len(runs),
        "her_final_mean": base.mean(),
        "oymb_final_mean": treated.mean(),
        "gain": treated.mean() / base.mean() if base.mean() > 0 else np.nan,
        "her_success_rate": float(her.success.mean()),
        "her_batch_share": _share(her),
        "extra_share": _share(oymb) - _share(her),
        "reuse": np.nan,
        "overestimation": np.nan,
    }
    if diagnostics is not None and len(diagnostics):
        mine = diagnostics[diagnostics.variant == variant]
        reuse = mine[["real_reuse_mean", "relabelled_reuse_mean"]].max(axis=1)
        facts["reuse"] = float(reuse.mean()) if reuse.notna().any() else np.nan
        if "q_start" in diagnostics.columns:
            gap = (diagnostics.q_start - diagnostics.discounted_return).groupby(diagnostics.variant).mean()
            facts["overestimation"] = float(gap.get(variant, np.nan) - gap.get(baseline, np.nan))
    return facts


def gain_table(cells: dict[tuple[str, str], tuple[pd.DataFrame, pd.DataFrame | None]],
               variant: str = "oymb", baseline: str = "her") -> pd.DataFrame:
    """``cell_facts`` of every (study, cell) that has both arms, one row each."""
    rows = []
    for (study, cell), (frame, diagnostics) in cells.items():
        if {variant, baseline} <= set(frame.variant.unique()):
            rows.append({"study": study, "cell": cell,
                         **cell_facts(frame, diagnostics, variant, baseline)})
    return pd.DataFrame(rows)


def ordering(table: pd.DataFrame) -> pd.DataFrame:
    """For each candidate: over the cells with a gain and a value, Spearman's rho between the
    candidate and the log gain, its p-value and the number of cells; best first."""
    rows = []
    for name, meaning in PREDICTORS.items():
        known = table[np.isfinite(table.gain) & (table.gain > 0) & np.isfinite(table[name])]
        ranked = len(known) >= 3 and known[name].nunique() > 1 and known.gain.nunique() > 1
        rho, p = stats.spearmanr(known[name], np.log(known.gain)) if ranked else (np.nan, np.nan)
        rows.append({"predictor": name, "meaning": meaning, "cells": len(known),
                     "spearman_rho": float(rho), "p_value": float(p)})
    found = pd.DataFrame(rows)
    return found.sort_values("spearman_rho", key=np.abs, ascending=False, na_position="last",
                             kind="stable").reset_index(drop=True)


def pilot_table(cells: dict[str, tuple[pd.DataFrame, pd.DataFrame | None]], jobs: dict[str, list[dict]],
                rate: float = 0.0) -> pd.DataFrame:
    """The pilot's question per cell and variant: did it learn something, and what does a run
    cost? Runs; mean final training successes; runs with any training success; the mean of each
    run's last greedy evaluation success (NaN without evaluation); job-seconds per run (``jobs``:
    each cell's JSON ``jobs`` records, a job's wall time spread over the runs it trained)."""
    rows = []
    for name, (frame, diagnostics) in cells.items():
        finals = run_finals(frame)
        for variant in frame.variant.unique():
            mine = finals[variant].dropna()
            last_eval = np.nan
            if diagnostics is not None and "eval_success" in diagnostics.columns:
                evaluated = diagnostics[(diagnostics.variant == variant) & diagnostics.eval_success.notna()]
                if len(evaluated):
                    last_eval = float(evaluated.groupby("run").eval_success.last().mean())
            arm = re.compile(rf"-{re.escape(variant)}-[0-9a-f]+$")  # an arm's folder: ...-<variant>-<hash>
            times = [j["wall_time_s"] for j in jobs.get(name, []) if arm.search(j["arm"])]
            rows.append({"cell": name, "variant": variant, "runs": len(mine),
                         "final_mean": float(mine.mean()), "runs_learning": int((mine > rate).sum()),
                         "last_eval_success": last_eval,
                         "seconds_per_run": sum(times) / len(mine) if times else np.nan})
    return pd.DataFrame(rows)
