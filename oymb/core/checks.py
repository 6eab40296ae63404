"""Checks of setting values shared by both runners' configs: one wording for every bad value."""

from __future__ import annotations

LOSSES = ("squared", "huber")
"""The lockstep DQN's TD losses: the paper's squared error, or the Huber (smooth L1) loss of
Stable-Baselines3's DQN."""


def check_counts(settings, positive: tuple[str, ...], non_negative: tuple[str, ...]) -> None:
    """Raise ``ValueError`` naming the first of ``settings``' fields ``positive`` that is not a
    positive integer, or of ``non_negative`` that is not a non-negative integer."""
    for names, least, kind in ((positive, 1, "a positive"), (non_negative, 0, "a non-negative")):
        for name in names:
            value = getattr(settings, name)
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ValueError(f"{name} must be {kind} integer, got {value!r}")
