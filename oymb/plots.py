"""The report's figures, with one colour and label per variant throughout."""

from __future__ import annotations

import matplotlib.pyplot as plt
import pandas as pd
import seaborn as sns

from oymb import robo

VARIANT_LABELS = {"her": "HER", "oymb": "HER + OYMB"}
VARIANT_COLOURS = {"her": "#1f77b4", "oymb": "#d62728"}
GOAL_LETTERS = {"easy": "E", "medium": "M", "hard": "H"}


def cumulative_successes(frame: pd.DataFrame, task: str, title: str, ax=None):
    """Mean cumulative real-goal successes per episode with a one-standard-deviation band."""
    ax = ax or plt.subplots(figsize=(6, 4))[1]
    data = frame[frame.task == task].assign(variant=lambda f: f.variant.map(VARIANT_LABELS))
    sns.lineplot(
        data=data, x="episode", y="cumulative_successes", hue="variant",
        palette={VARIANT_LABELS[k]: c for k, c in VARIANT_COLOURS.items()},
        hue_order=list(VARIANT_LABELS.values()), errorbar="sd", ax=ax,
    )
    runs = data.run.nunique()
    ax.set(title=title, xlabel="episode", ylabel="cumulative real-goal successes")
    ax.legend(title=f"mean ± 1 sd over {runs} runs")
    return ax


def composition(trace: pd.DataFrame, title: str, ax=None):
    """Figure 1: mean share of non-zero rewards per minibatch, min-max band, per variant."""
    ax = ax or plt.subplots(figsize=(7, 4))[1]
    for variant, label in VARIANT_LABELS.items():
        part = trace[trace.variant == variant].groupby("episode")
        mean, low, high = part["mean"].mean(), part["min"].min(), part["max"].max()
        colour = VARIANT_COLOURS[variant]
        ax.plot(mean.index, mean.to_numpy(), color=colour, label=f"{label} (mean)")
        ax.fill_between(mean.index, low.to_numpy(), high.to_numpy(), color=colour, alpha=0.2,
                        label=f"{label} (min-max)")
    oymb = trace[trace.variant == "oymb"].groupby("episode").lam.first()
    ax.step(oymb.index, oymb.to_numpy(), where="post", color="black", ls="--", lw=1,
            label="OYMB schedule (lambda)")
    ax.set(title=title, xlabel="episode", ylabel="share of non-zero-reward tuples per minibatch")
    ax.legend(fontsize=8)
    return ax


def maze(ax=None):
    """The Robo maze (the paper's missing figure): walls, start and the three goals."""
    ax = ax or plt.subplots(figsize=(5, 5))[1]
    pixels = robo.RoboEnv.CELL_PIXELS
    ax.imshow(robo.draw_maze(goals=robo.GOALS, cell_pixels=pixels))
    for name, (r, c) in robo.GOALS.items():
        ax.text((c + 0.5) * pixels, (r + 0.5) * pixels, GOAL_LETTERS[name], ha="center",
                va="center", color="white", fontsize=14, weight="bold")
    r, c = robo.START
    ax.text((c + 0.5) * pixels, (r + 0.5) * pixels, "S", ha="center", va="center",
            color="white", fontsize=14, weight="bold")
    ax.set(title="Robo maze: start S, goals easy E, medium M, hard H", xticks=[], yticks=[])
    return ax


def forest(rows: pd.DataFrame, title: str, ax=None):
    """Each comparison's ratio (OYMB / HER) with its 95% interval, on a log scale; the paper's
    claimed ratio, where a row has one, as a diamond."""
    ax = ax or plt.subplots(figsize=(7, 0.32 * len(rows) + 1.2))[1]
    y = range(len(rows))[::-1]
    ax.errorbar(rows.ratio, y, xerr=[rows.ratio - rows.ratio_ci_low, rows.ratio_ci_high - rows.ratio],
                fmt="o", color=VARIANT_COLOURS["oymb"], ecolor="grey", capsize=2, label="ratio, 95% CI")
    if "claim_factor" in rows:
        ax.scatter(rows.claim_factor, y, marker="D", color="black", s=18, label="the paper's claim")
    ax.axvline(1.0, color="black", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set(yticks=list(y), yticklabels=rows.label, title=title,
           xlabel="final real-goal successes, HER + OYMB / HER (log scale)")
    ax.legend(fontsize=8, loc="lower right")
    return ax


def ratio_by_setting(table: pd.DataFrame, setting: str, title: str, ax=None):
    """Each task's ratio (OYMB / HER) with its 95% interval against a setting's value."""
    ax = ax or plt.subplots(figsize=(6, 4))[1]
    for i, (task, rows) in enumerate(table.groupby("task", sort=False)):
        rows = rows.sort_values(setting)
        ax.errorbar(rows[setting] * (1 + 0.03 * (i - 1)), rows.ratio,
                    yerr=[rows.ratio - rows.ratio_ci_low, rows.ratio_ci_high - rows.ratio],
                    marker="o", capsize=3, label=task)
    ax.axhline(1.0, color="black", lw=0.8, ls="--")
    ax.set(title=title, xlabel=setting, ylabel="HER + OYMB / HER, 95% CI")
    ax.legend(fontsize=8)
    return ax
