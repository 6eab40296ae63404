"""Paired comparisons of a variant against a baseline with scipy.stats, and the decision rule
that turns a family of them into verdicts (docs/design.md, "Statistics").

Run i of both variants shares its seed, so the ratio's interval resamples runs in pairs.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy import stats

RESAMPLES = 10_000
CONFIDENCE = 0.95
POWER = 0.8
"""The chance of settling a claim that ``runs_to_settle`` sizes for."""
ALPHA = 0.05
"""The level a family's Holm-adjusted p must fall below for "helps" or "hurts"."""
MARGIN = 0.9
"""The non-inferiority margin: "at least as well" needs the ratio's 95% lower bound at least
this (a loss of at most 10%; docs/design.md, "Statistics", gives the reason)."""
KINDS = ("helps", "non-inferior", "factor")
"""What a claim can say: the variant does better; it does at least as well (within ``MARGIN``);
it does ``factor`` times as well (factor > 1)."""


@dataclass(frozen=True)
class Comparison:
    runs: int
    baseline_mean: float
    variant_mean: float
    ratio: float
    """mean(variant) / mean(baseline); NaN when the baseline's mean is 0."""
    ratio_low: float
    ratio_high: float
    """95% paired BCa bootstrap interval of the ratio (NaN where undefined)."""
    p_value: float
    """Two-sided paired permutation test of mean(variant) - mean(baseline), unadjusted."""
    improvement: float
    """Probability of improvement: the chance a variant run beats a baseline run, ties counting half."""
    improvement_low: float
    improvement_high: float
    """Its 95% percentile bootstrap interval (runs resampled within each variant)."""

    @property
    def her_mean(self) -> float:
        """The baseline's mean, by its name in ``compare(oymb, her)``."""
        return self.baseline_mean

    @property
    def oymb_mean(self) -> float:
        """The variant's mean, by its name in ``compare(oymb, her)``."""
        return self.variant_mean


def _ratio(variant, baseline, axis=-1):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(variant, axis=axis) / np.mean(baseline, axis=axis)


def _difference(variant, baseline, axis=-1):
    return np.mean(variant, axis=axis) - np.mean(baseline, axis=axis)


def probability_of_improvement(variant, baseline, axis=-1) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 for a variant run X and a baseline run Y (Agarwal et al. 2021)."""
    x, y = np.expand_dims(np.asarray(variant), -1), np.expand_dims(np.asarray(baseline), -2)
    x, y = np.moveaxis(x, axis - 1 if axis < 0 else axis, -2), np.moveaxis(y, axis, -1)
    return np.mean((x > y) + 0.5 * (x == y), axis=(-2, -1))


def _interval(samples: tuple, statistic, paired: bool, method: str, seed: int) -> tuple[float, float]:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # degenerate samples warn and give NaN: reported as NaN
        result = stats.bootstrap(samples, statistic, paired=paired, vectorized=True, method=method,
                                 n_resamples=RESAMPLES, confidence_level=CONFIDENCE, random_state=seed)
    low, high = result.confidence_interval
    return float(low), float(high)


def compare(variant, baseline, seed: int = 0) -> Comparison:
    """A variant's runs against the baseline's, paired by run (equal lengths, same order);
    ``compare(oymb, her)`` is OYMB against HER."""
    variant, baseline = np.asarray(variant, float), np.asarray(baseline, float)
    if variant.shape != baseline.shape or variant.ndim != 1 or len(variant) < 2:
        raise ValueError(f"need two paired 1-D samples of at least 2 runs, got {variant.shape} "
                         f"and {baseline.shape}")
    ratio = float(_ratio(variant, baseline)) if baseline.mean() > 0 else math.nan
    low, high = (math.nan, math.nan) if math.isnan(ratio) else _interval(
        (variant, baseline), _ratio, paired=True, method="BCa", seed=seed)
    if not (math.isfinite(low) and math.isfinite(high)):
        low = high = math.nan
    if np.array_equal(variant, baseline):  # every resample's ratio is 1: the interval is that point
        low = high = ratio
        p_value = 1.0
    else:
        p_value = float(stats.permutation_test((variant, baseline), _difference, permutation_type="samples",
                                               vectorized=True, n_resamples=RESAMPLES,
                                               random_state=seed).pvalue)
    improvement = float(probability_of_improvement(variant, baseline))
    i_low, i_high = _interval((variant, baseline), probability_of_improvement, paired=False,
                              method="percentile", seed=seed)
    return Comparison(len(variant), float(baseline.mean()), float(variant.mean()), ratio, low, high,
                      p_value, improvement, i_low, i_high)


def holm(p_values) -> np.ndarray:
    """Holm's step-down adjustment of one family's p-values, in their given order.

    With the m p-values sorted ascending, p_(1) <= ... <= p_(m), the adjusted p_(i) is
    max over j <= i of min(1, (m - j + 1) p_(j)): the smallest is multiplied by m, the next by
    m - 1, and so on, never decreasing along the order.
    """
    p = np.asarray(p_values, float)
    if p.ndim != 1 or np.isnan(p).any():
        raise ValueError(f"need a 1-D family of p-values without NaN, got {p!r}")
    order = np.argsort(p, kind="stable")
    scaled = np.minimum(1.0, (len(p) - np.arange(len(p))) * p[order])
    adjusted = np.empty_like(p)
    adjusted[order] = np.maximum.accumulate(scaled)
    return adjusted


class Claimed(Protocol):
    """What ``decide`` reads of a claim (``oymb.analysis.paper.Claim`` is one)."""

    kind: str
    factor: float


@dataclass(frozen=True)
class Decision:
    p_holm: float
    """The comparison's permutation p, Holm-adjusted within its family."""
    verdict: str
    """"helps", "hurts", "at least as well" (non-inferior claims only) or "inconclusive"."""
    claim_verdict: str
    """Whether the claim holds: "reproduced", "not reproduced" or "inconclusive"."""
    threshold: float
    """The ratio the claim is judged against: 1 ("helps"), ``MARGIN`` ("non-inferior") or its factor."""


def threshold(claim: Claimed) -> float:
    """The ratio a claim says the variant reaches: see ``Decision.threshold``."""
    if claim.kind not in KINDS:
        raise ValueError(f"unknown claim kind {claim.kind!r}; expected one of: {', '.join(KINDS)}")
    return {"helps": 1.0, "non-inferior": MARGIN}.get(claim.kind, claim.factor)


def decide(family: Sequence[tuple[Comparison, Claimed]]) -> list[Decision]:
    """The decision rule, for one family of comparisons (each with the claim it is judged against).

    The permutation p-values are Holm-adjusted within the family. Then, for each comparison:

    - ``verdict`` is "helps" when the adjusted p < ``ALPHA`` and the 95% lower bound of the
      ratio is above 1; for a non-inferior claim, else "at least as well" when the lower bound
      is at least ``MARGIN``; else "hurts" when the adjusted p < ``ALPHA`` and the upper bound
      is below 1; else (and whenever the ratio or its interval is undefined) "inconclusive".
    - ``claim_verdict``: a non-inferior claim is reproduced when the verdict is "helps" or "at
      least as well", not reproduced when it is "hurts"; a "helps" claim is reproduced when the
      verdict is "helps"; a factor claim is reproduced when the verdict is "helps" and the lower
      bound reaches the factor. A "helps" or factor claim is not reproduced when the upper bound
      falls short of its threshold (1 or the factor). Everything else is inconclusive.
    """
    adjusted = holm([c.p_value for c, _ in family]) if family else np.array([])
    decisions = []
    for (c, claim), p_holm in zip(family, adjusted):
        bar = threshold(claim)
        defined = not any(map(math.isnan, (c.ratio, c.ratio_low, c.ratio_high)))
        significant = defined and p_holm < ALPHA
        if significant and c.ratio_low > 1:
            verdict = "helps"
        elif defined and claim.kind == "non-inferior" and c.ratio_low >= MARGIN:
            verdict = "at least as well"
        elif significant and c.ratio_high < 1:
            verdict = "hurts"
        else:
            verdict = "inconclusive"
        if claim.kind == "non-inferior":
            holds = verdict in ("helps", "at least as well")
            fails = verdict == "hurts"
        else:
            holds = verdict == "helps" and c.ratio_low >= bar
            fails = defined and c.ratio_high < bar
        claim_verdict = "reproduced" if holds else "not reproduced" if fails else "inconclusive"
        decisions.append(Decision(float(p_holm), verdict, claim_verdict, bar))
    return decisions


def runs_to_settle(variant, baseline, factor: float) -> float:
    """Paired runs for a 95% interval to settle "the variant reaches ``factor`` x the baseline"
    with 80% power.

    From the measured spread of d = variant - factor x baseline per pair (normal approximation):
    n = ((z_0.975 + z_0.8) sd(d) / mean(d))^2. Infinite when the mean of d is 0 (the data sit
    on the claim's boundary).
    """
    d = np.asarray(variant, float) - factor * np.asarray(baseline, float)
    if d.mean() == 0:
        return math.inf
    z = stats.norm.ppf(1 - (1 - CONFIDENCE) / 2) + stats.norm.ppf(POWER)
    return float(math.ceil((z * d.std(ddof=1) / abs(d.mean())) ** 2))
