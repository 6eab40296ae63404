"""What the paper claims (docs/design.md, "Claims and verdicts"): compared against, never tuned towards."""

from __future__ import annotations

import math
from typing import NamedTuple


class Claim(NamedTuple):
    text: str
    """The paper's words for HER+OYMB against HER after training."""
    factor: float
    """The ratio of final real-goal successes (OYMB / HER) the words amount to."""
    at_least: bool
    """True for "at least as well": a tie reproduces it; else the ratio must reach ``factor``."""


CLAIMS: dict[str, Claim] = {
    "lunarlander": Claim("nearly twice as often", 1.8, False),
    "mountaincar": Claim("at least as well", 1.0, True),
    "robo-easy": Claim("over twice as often", 2.0, False),
    "robo-medium": Claim("at least as well", 1.0, True),
    "robo-hard": Claim("over four times as often; HER-only diverges", 4.0, False),
}
"""The paper's claim for each of its five tasks."""
CLAIMS["lunarlander-touchdown"] = CLAIMS["lunarlander-gentle"] = CLAIMS["lunarlander"]
"""LunarLander's claim, whichever success definition judges it."""


def verdict(claim: Claim, ratio: float, low: float, high: float) -> str:
    """``reproduced``, ``not reproduced`` or ``inconclusive`` from a ratio and its 95% CI.

    A factor claim is reproduced when the whole interval reaches the factor and not
    reproduced when the whole interval falls short. "At least as well" is not reproduced when
    the whole interval lies below 1 (OYMB significantly worse), and reproduced when the ratio
    itself is at least 1. Everything else, and an undefined ratio, is inconclusive.
    """
    if any(map(math.isnan, (ratio, low, high))):
        return "inconclusive"
    if high < claim.factor:
        return "not reproduced"
    if (claim.at_least and ratio >= claim.factor) or low >= claim.factor:
        return "reproduced"
    return "inconclusive"
