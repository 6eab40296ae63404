"""Paired comparisons of OYMB against HER with scipy.stats (docs/design.md, "Statistics").

Run i of both variants shares its seed, so the ratio's interval resamples runs in pairs.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats

RESAMPLES = 10_000
CONFIDENCE = 0.95
POWER = 0.8
"""The chance of settling a claim that ``runs_to_settle`` sizes for."""


@dataclass(frozen=True)
class Comparison:
    runs: int
    her_mean: float
    oymb_mean: float
    ratio: float
    """mean(OYMB) / mean(HER); NaN when HER's mean is 0."""
    ratio_low: float
    ratio_high: float
    """95% paired BCa bootstrap interval of the ratio (NaN where undefined)."""
    p_value: float
    """Two-sided paired permutation test of mean(OYMB) - mean(HER)."""
    improvement: float
    """Probability of improvement: the chance an OYMB run beats a HER run, ties counting half."""
    improvement_low: float
    improvement_high: float
    """Its 95% percentile bootstrap interval (runs resampled within each variant)."""


def _ratio(oymb, her, axis=-1):
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.mean(oymb, axis=axis) / np.mean(her, axis=axis)


def _difference(oymb, her, axis=-1):
    return np.mean(oymb, axis=axis) - np.mean(her, axis=axis)


def probability_of_improvement(oymb, her, axis=-1) -> np.ndarray:
    """P(X > Y) + P(X = Y) / 2 for an OYMB run X and a HER run Y (Agarwal et al. 2021)."""
    x, y = np.expand_dims(np.asarray(oymb), -1), np.expand_dims(np.asarray(her), -2)
    x, y = np.moveaxis(x, axis - 1 if axis < 0 else axis, -2), np.moveaxis(y, axis, -1)
    return np.mean((x > y) + 0.5 * (x == y), axis=(-2, -1))


def _interval(samples: tuple, statistic, paired: bool, method: str, seed: int) -> tuple[float, float]:
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")  # degenerate samples warn and give NaN: reported as NaN
        result = stats.bootstrap(samples, statistic, paired=paired, vectorized=True, method=method,
                                 n_resamples=RESAMPLES, confidence_level=CONFIDENCE, random_state=seed)
    low, high = result.confidence_interval
    return float(low), float(high)


def compare(oymb, her, seed: int = 0) -> Comparison:
    """OYMB's runs against HER's, paired by run (equal lengths, same order)."""
    oymb, her = np.asarray(oymb, float), np.asarray(her, float)
    if oymb.shape != her.shape or oymb.ndim != 1 or len(oymb) < 2:
        raise ValueError(f"need two paired 1-D samples of at least 2 runs, got {oymb.shape} and {her.shape}")
    ratio = float(_ratio(oymb, her)) if her.mean() > 0 else math.nan
    low, high = (math.nan, math.nan) if math.isnan(ratio) else _interval(
        (oymb, her), _ratio, paired=True, method="BCa", seed=seed)
    if not (math.isfinite(low) and math.isfinite(high)):
        low = high = math.nan
    if np.array_equal(oymb, her):
        p_value = 1.0
    else:
        p_value = float(stats.permutation_test((oymb, her), _difference, permutation_type="samples",
                                               vectorized=True, n_resamples=RESAMPLES,
                                               random_state=seed).pvalue)
    improvement = float(probability_of_improvement(oymb, her))
    i_low, i_high = _interval((oymb, her), probability_of_improvement, paired=False, method="percentile",
                              seed=seed)
    return Comparison(len(oymb), float(her.mean()), float(oymb.mean()), ratio, low, high, p_value,
                      improvement, i_low, i_high)


def runs_to_settle(oymb, her, factor: float) -> float:
    """Paired runs for a 95% interval to settle "OYMB reaches ``factor`` x HER" with 80% power.

    From the measured spread of d = OYMB - factor x HER per pair (normal approximation):
    n = ((z_0.975 + z_0.8) sd(d) / mean(d))^2. Infinite when the mean of d is 0 (the data sit
    on the claim's boundary).
    """
    d = np.asarray(oymb, float) - factor * np.asarray(her, float)
    if d.mean() == 0:
        return math.inf
    z = stats.norm.ppf(1 - (1 - CONFIDENCE) / 2) + stats.norm.ppf(POWER)
    return float(math.ceil((z * d.std(ddof=1) / abs(d.mean())) ** 2))
