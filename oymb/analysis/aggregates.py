"""Aggregates over the cells of a family, as Agarwal et al. (2021) recommend for reporting RL
across tasks: the interquartile mean (IQM) of per-run scores with a stratified bootstrap interval,
and performance profiles (docs/design.md, "Statistics").

A run's score is its training success rate: its real-goal successes over its episodes (for a
Stable-Baselines3 cell, the episodes within the step budget), so cells of different lengths and
tasks share one scale, [0, 1]. Computed with scipy.stats, since rliable does not import beside
this project's pins.
"""

from __future__ import annotations

import numpy as np
import pandas as pd
from scipy import stats

from oymb.experiments.study import Hypothesis

RESAMPLES = 2000
"""Bootstrap resamples for an IQM's interval (rliable's default)."""
TAUS = np.linspace(0.0, 1.0, 201)
"""The thresholds a performance profile is drawn at."""


def run_scores(frame: pd.DataFrame) -> pd.DataFrame:
    """One row per variant and run of a cell: its successes, episodes and score (their ratio)."""
    if "phase" in frame:  # a zoo cell: its training episodes, not its evaluations
        frame = frame[frame.phase == "train"]
    ordered = frame.sort_values("episode", kind="stable").groupby(["variant", "run"], sort=False)
    runs = ordered.agg(successes=("cumulative_successes", "last"), episodes=("episode", "size")).reset_index()
    runs["score"] = runs.successes / runs.episodes
    return runs


def family_scores(cells: dict[str, pd.DataFrame], hypotheses: list[Hypothesis]) -> pd.DataFrame:
    """Every run of every variant a family compares, in each of its cells: one row per family,
    cell, variant and run."""
    parts = []
    for h in hypotheses:
        compared = {v for pair in h.compare for v in pair}
        for name in h.cells:
            runs = run_scores(cells[name])
            parts.append(runs[runs.variant.isin(compared)].assign(family=h.family, cell=name))
    columns = ["family", "cell", "variant", "run", "successes", "episodes", "score"]
    return pd.concat(parts, ignore_index=True)[columns]


def _iqm(*samples, axis=-1):
    return stats.trim_mean(np.concatenate(samples, axis=axis), 0.25, axis=axis)


def stratified_iqm(samples: list[np.ndarray], seed: int = 0) -> tuple[float, float, float]:
    """The IQM of the runs of every cell together, with a 95% percentile interval from a
    bootstrap that resamples each cell's runs on their own (stratified by cell)."""
    samples = [np.asarray(s, float) for s in samples]
    point = float(_iqm(*samples))
    if sum(len(s) for s in samples) < 2 or all(np.ptp(s) == 0 for s in samples):
        return point, point, point
    varied = [s for s in samples if len(s) > 1]
    fixed = np.concatenate([s for s in samples if len(s) == 1] or [np.empty(0)])

    def resampled(*cells, axis=-1):  # a cell of one run resamples to itself
        shape = cells[0].shape[:-1] + fixed.shape
        return _iqm(*cells, np.broadcast_to(fixed, shape), axis=axis)

    result = stats.bootstrap(varied, resampled, paired=False, vectorized=True, method="percentile",
                             n_resamples=RESAMPLES, confidence_level=0.95, random_state=seed)
    low, high = result.confidence_interval
    return point, float(low), float(high)


def aggregate_table(scores: pd.DataFrame) -> pd.DataFrame:
    """Per family and variant: cells, runs, the IQM of the runs' scores with its stratified
    interval, and their mean."""
    rows = []
    for (family, variant), part in scores.groupby(["family", "variant"], sort=False):
        by_cell = [p.score.to_numpy() for _, p in part.groupby("cell", sort=False)]
        iqm, low, high = stratified_iqm(by_cell)
        rows.append({"family": family, "variant": variant, "cells": len(by_cell), "runs": len(part),
                     "iqm": iqm, "iqm_ci_low": low, "iqm_ci_high": high, "mean": float(part.score.mean())})
    return pd.DataFrame(rows)


def profiles(scores: pd.DataFrame, taus: np.ndarray = TAUS) -> pd.DataFrame:
    """Performance profiles: per family, variant and threshold tau, the share of runs whose score
    exceeds tau, averaged over the family's cells (each cell counts equally)."""
    rows = []
    for (family, variant), part in scores.groupby(["family", "variant"], sort=False):
        shares = np.mean([[np.mean(p.score.to_numpy() > t) for t in taus]
                          for _, p in part.groupby("cell", sort=False)], axis=0)
        rows += [{"family": family, "variant": variant, "tau": float(t), "share": float(s)}
                 for t, s in zip(taus, shares)]
    return pd.DataFrame(rows)
