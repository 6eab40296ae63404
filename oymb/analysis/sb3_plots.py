"""The Stable-Baselines3 comparison's figure: cumulative real-goal successes against environment
steps, every seed counted at every step (REPORT.md, "OYMB in Stable-Baselines3").

Against episode number, a run that succeeds ends its episodes sooner and so has more of them:
the late part of a per-episode mean is over the few seeds that got there. Against environment
steps every seed has a value at every step of the budget: the successes of its episodes that
ended by then (a step function: between episode ends, and after its last finished episode, a
seed keeps its count).
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

# the SB3 variants are the two buffers; the colours are oymb.analysis.plots' (HER blue, OYMB red), kept
# here so that the SB3 notebook, which retrains, does not depend on the paper figures' module
VARIANT_LABELS = {"her": "HerReplayBuffer", "oymb": "OYMBReplayBuffer"}
VARIANT_COLOURS = {"her": "#1f77b4", "oymb": "#d62728"}
COLUMNS = ("variant", "seed", "timesteps", "success")


def step_grid(budget: int, every: int = 1) -> np.ndarray:
    """Steps 0, every, 2 every, ... and the budget itself."""
    if budget < 0 or every < 1:
        raise ValueError(f"need budget >= 0 and every >= 1, got {budget} and {every}")
    return np.unique(np.r_[np.arange(0, budget + 1, every), budget])


def successes_by_step(frame: pd.DataFrame, budget: int, every: int = 1) -> pd.DataFrame:
    """Each run's cumulative successes at each step of ``step_grid(budget, every)``.

    ``frame`` has one row per finished episode: ``variant``, ``seed``, ``timesteps`` (the
    environment steps taken when the episode ended) and ``success`` (0 or 1). The value at step
    t counts the successful episodes that ended at or before t. Returns a frame indexed by
    ``step`` with one column per (variant, seed).
    """
    missing = [c for c in COLUMNS if c not in frame]
    if missing:
        raise ValueError(f"episode frame lacks {', '.join(missing)} (re-run notebooks/sb3.ipynb)")
    grid = step_grid(budget, every)
    columns = {}
    for key, run in frame.groupby(["variant", "seed"], sort=True):
        run = run.sort_values("timesteps", kind="stable")
        ends = run["timesteps"].to_numpy()
        counts = np.r_[0, np.cumsum(run["success"].to_numpy(dtype=np.int64))]
        columns[key] = counts[np.searchsorted(ends, grid, side="right")]
    out = pd.DataFrame(columns, index=pd.Index(grid, name="step"))
    out.columns.names = ["variant", "seed"]
    return out


def mean_band(values: np.ndarray, confidence: float = 0.95, resamples: int = 1000,
              seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The mean over seeds (axis 1) at every step, with a percentile bootstrap interval of it
    (seeds resampled with replacement, the same resamples at every step; fixed seed, so the
    figure is the same on every run)."""
    values = np.asarray(values, dtype=float)
    picks = np.random.default_rng(seed).integers(0, values.shape[1], (resamples, values.shape[1]))
    means = np.stack([values[:, p].mean(axis=1) for p in picks])
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail], axis=0)
    return values.mean(axis=1), low, high


def cumulative_by_step(frame: pd.DataFrame, budget: int, title: str, every: int = 10,
                       confidence: float = 0.95, ax=None):
    """Each variant's mean cumulative real-goal successes against environment steps, over every
    seed at every step, with a bootstrap band of the mean; one thin line per seed."""
    ax = ax or plt.subplots(figsize=(7, 4))[1]
    table = successes_by_step(frame, budget, every)
    steps = table.index.to_numpy()
    for variant in [v for v in VARIANT_LABELS if v in table.columns.get_level_values("variant")]:
        values = table[variant].to_numpy()
        mean, low, high = mean_band(values, confidence)
        colour, seeds = VARIANT_COLOURS[variant], values.shape[1]
        ax.plot(steps, values, color=colour, lw=0.5, alpha=0.25)
        ax.plot(steps, mean, color=colour, lw=2, label=f"{VARIANT_LABELS[variant]} (mean of {seeds} seeds)")
        ax.fill_between(steps, low, high, color=colour, alpha=0.2,
                        label=f"{VARIANT_LABELS[variant]} ({confidence:.0%} bootstrap interval of the mean)")
    ax.set(title=title, xlabel="environment steps", ylabel="cumulative real-goal successes",
           xlim=(0, budget))
    ax.legend(fontsize=8)
    return ax
