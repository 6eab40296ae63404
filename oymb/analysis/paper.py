"""What the paper claims (docs/design.md, "Claims and verdicts"): compared against, never tuned towards.

The verdicts themselves come from ``oymb.analysis.stats.decide``, the one decision rule of every table.
"""

from __future__ import annotations

from typing import NamedTuple

from oymb.core.variants import BASELINE


class Claim(NamedTuple):
    text: str
    """The words a comparison is judged against (the paper's, for its five claims)."""
    kind: str
    """"helps", "non-inferior" or "factor" (``oymb.analysis.stats.KINDS``)."""
    factor: float = 1.0
    """The ratio of final real-goal successes (variant / baseline) the words amount to."""


PAPER_VARIANT = "oymb"
"""The variant the paper's claims are about; they compare it against ``PAPER_BASELINE``."""
PAPER_BASELINE = BASELINE

CLAIMS: dict[str, Claim] = {
    "lunarlander": Claim("nearly twice as often", "factor", 1.8),
    "mountaincar": Claim("at least as well", "non-inferior"),
    "robo-easy": Claim("over twice as often", "factor", 2.0),
    "robo-medium": Claim("at least as well; HER-only diverges", "non-inferior"),
    "robo-hard": Claim("over four times as often; HER-only diverges", "factor", 4.0),
}
"""The paper's claim for each of its five tasks (HER + OYMB against HER after training)."""
CLAIMS["lunarlander-touchdown"] = CLAIMS["lunarlander-gentle"] = CLAIMS["lunarlander"]
"""LunarLander's claim, whichever success definition judges it."""

AT_LEAST_AS_WELL = Claim("at least as well", "non-inferior")
"""A non-inferiority question outside the paper's claims (the study's settings)."""
HELPS = Claim("helps", "helps")
"""A comparison the paper makes no claim about (a new variant against the baseline)."""


def is_paper_claim(task: str, variant: str, baseline: str) -> bool:
    """Whether the paper made a claim about this comparison: its variant against its baseline
    on one of its tasks."""
    return (variant, baseline) == (PAPER_VARIANT, PAPER_BASELINE) and task in CLAIMS


def claim_for(task: str, variant: str, baseline: str, otherwise: Claim = HELPS) -> Claim:
    """The paper's claim where it made one (``is_paper_claim``), else ``otherwise``."""
    return CLAIMS[task] if is_paper_claim(task, variant, baseline) else otherwise
