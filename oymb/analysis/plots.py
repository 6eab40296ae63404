"""The report's figures, with one colour and label per variant throughout."""

from __future__ import annotations

import hashlib

import matplotlib.pyplot as plt
import pandas as pd
import seaborn as sns

from oymb.analysis.paper import PAPER_VARIANT
from oymb.analysis.report import in_order
from oymb.core.variants import BASELINE, VARIANTS
from oymb.envs import robo

PALETTE = ("#0072B2", "#D55E00", "#009E73", "#CC79A7", "#E69F00", "#56B4E9", "#F0E442", "#000000",
           "#999999")
"""Okabe and Ito's colour-blind-safe palette (blue, vermillion, green, purple, orange, sky blue,
yellow, black) and grey, so that a variant outside the registry still gets a colour of its own."""
VARIANT_COLOURS = {name: PALETTE[i % len(PALETTE)] for i, name in enumerate(VARIANTS)}
"""Each registry variant's colour in every figure, in the registry's order (HER blue, OYMB
vermillion, ...): the one place a variant's colour is set."""
VARIANT_LABELS = {name: v.label for name, v in VARIANTS.items()}
GOAL_LETTERS = {"easy": "E", "medium": "M", "hard": "H"}


def colour(variant: str) -> str:
    """``VARIANT_COLOURS[variant]``; a variant the registry does not know gets a palette colour
    from a hash of its name (the same on every run), preferring those no registry variant uses."""
    if variant in VARIANT_COLOURS:
        return VARIANT_COLOURS[variant]
    spare = [c for c in PALETTE if c not in VARIANT_COLOURS.values()] or list(PALETTE)
    return spare[int(hashlib.sha256(variant.encode()).hexdigest(), 16) % len(spare)]


def label(variant: str) -> str:
    """The registry's label of ``variant`` (its name, for one the registry does not know)."""
    return VARIANT_LABELS.get(variant, variant)


def cumulative_successes(frame: pd.DataFrame, task: str, title: str, ax=None):
    """Mean cumulative real-goal successes per episode with a one-standard-deviation band, one
    line per variant present (in the registry's order, in its colour)."""
    ax = ax or plt.subplots(figsize=(6, 4))[1]
    data = frame[frame.task == task]
    variants = in_order(data.variant)
    data = data.assign(variant=data.variant.map(label))
    sns.lineplot(
        data=data, x="episode", y="cumulative_successes", hue="variant",
        palette={label(v): colour(v) for v in variants},
        hue_order=[label(v) for v in variants], errorbar="sd", ax=ax,
    )
    runs = data.run.nunique()
    ax.set(title=title, xlabel="episode", ylabel="cumulative real-goal successes")
    ax.legend(title=f"mean ± 1 sd over {runs} runs")
    return ax


def composition(trace: pd.DataFrame, title: str, ax=None):
    """Figure 1: mean share of non-zero rewards per minibatch, min-max band, per variant present."""
    ax = ax or plt.subplots(figsize=(7, 4))[1]
    variants = in_order(trace.variant)
    for variant in variants:
        part = trace[trace.variant == variant].groupby("episode")
        mean, low, high = part["mean"].mean(), part["min"].min(), part["max"].max()
        ax.plot(mean.index, mean.to_numpy(), color=colour(variant), label=f"{label(variant)} (mean)")
        ax.fill_between(mean.index, low.to_numpy(), high.to_numpy(), color=colour(variant), alpha=0.2,
                        label=f"{label(variant)} (min-max)")
    scheduled = [v for v in variants if v in VARIANTS and "lam" in VARIANTS[v].settings]
    if scheduled:  # the schedule of the first variant that follows one (all share it)
        lam = trace[trace.variant == scheduled[0]].groupby("episode").lam.first()
        ax.step(lam.index, lam.to_numpy(), where="post", color="black", ls="--", lw=1,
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


def pair_label(rows: pd.DataFrame) -> str:
    """"HER + OYMB / HER" when every row compares the same pair (the paper's when the rows do not
    say), else "variant / HER" or "variant / baseline"."""
    variants = in_order(rows["variant"]) if "variant" in rows else [PAPER_VARIANT]
    baselines = in_order(rows["baseline"]) if "baseline" in rows else [BASELINE]
    against = label(baselines[0]) if len(baselines) == 1 else "baseline"
    return f"{label(variants[0]) if len(variants) == 1 else 'variant'} / {against}"


def forest(rows: pd.DataFrame, title: str, ax=None):
    """Each comparison's ratio (variant / baseline) with its 95% interval, on a log scale, in the
    compared variant's colour; the paper's claimed ratio, where a row has one (``claim_factor``),
    as a diamond. ``rows`` has ``label``, ``ratio``, ``ratio_ci_low``, ``ratio_ci_high`` and, for
    several variants, ``variant`` (and ``baseline``, when not every row has the same one)."""
    ax = ax or plt.subplots(figsize=(7, 0.32 * len(rows) + 1.2))[1]
    rows = rows.reset_index(drop=True)
    y = pd.Series(range(len(rows))[::-1], index=rows.index)
    variant = rows["variant"] if "variant" in rows else pd.Series(PAPER_VARIANT, index=rows.index)
    for name in in_order(variant):
        part = rows[variant == name]
        ax.errorbar(part.ratio, y[part.index],
                    xerr=[part.ratio - part.ratio_ci_low, part.ratio_ci_high - part.ratio],
                    fmt="o", color=colour(name), ecolor="grey", capsize=2, label=f"{label(name)}, 95% CI")
    if "claim_factor" in rows and rows.claim_factor.notna().any():
        ax.scatter(rows.claim_factor, y, marker="D", color="black", s=18, label="the paper's claim")
    ax.axvline(1.0, color="black", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set(yticks=list(y), yticklabels=rows.label, title=title,
           xlabel=f"final real-goal successes, {pair_label(rows)} (log scale)")
    ax.legend(fontsize=8, loc="lower right")
    return ax


def ratio_by_setting(table: pd.DataFrame, setting: str, title: str, ax=None):
    """Each task's ratio (variant / baseline) with its 95% interval against a setting's value:
    a colour per task; with several compared variants (``variant``), a marker and line style each."""
    ax = ax or plt.subplots(figsize=(6, 4))[1]
    variants = in_order(table["variant"]) if "variant" in table else [None]
    for i, (task, rows) in enumerate(table.groupby("task", sort=False)):
        line = None
        for k, variant in enumerate(variants):
            part = (rows if variant is None else rows[rows.variant == variant]).sort_values(setting)
            if part.empty:
                continue
            marker, ls = "os^Dv<>p"[k % 8], ("-", "--", ":", "-.")[k % 4]
            name = task if len(variants) == 1 else f"{task}, {label(variant)}"
            line = ax.errorbar(part[setting] * (1 + 0.03 * (i - 1)), part.ratio,
                               yerr=[part.ratio - part.ratio_ci_low, part.ratio_ci_high - part.ratio],
                               marker=marker, ls=ls, capsize=3, label=name,
                               color=None if line is None else line.lines[0].get_color())
    ax.axhline(1.0, color="black", lw=0.8, ls="--")
    ax.set(title=title, xlabel=setting, ylabel=f"{pair_label(table)}, 95% CI")
    ax.legend(fontsize=8)
    return ax
