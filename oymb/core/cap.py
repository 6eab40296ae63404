"""The rule for lambda that the why-study's data suggest (docs/design.md, "A rule for lambda"):
OYMB's guaranteed share at most ``CAP`` times the share of successful tuples that HER's own
uniform draw holds, so that the box adds successes where HER already finds some and stays out
where successes are rare. Numpy only: both runners' capped variants (``oymb-capped``) call it."""

from __future__ import annotations

import numpy as np

CAP = 2.0
"""The guaranteed share's cap, in units of HER's own success share: where OYMB helped (SB3's DQN
on BitFlipping) its batches held 1.4 to 3 times HER's share of successes; on MountainCar, where
it hurt at every dose, 23 times."""


def capped(lam, her_share):
    """``min(lam, CAP x her_share)``, elementwise: the guaranteed share a capped box draws at."""
    return np.minimum(np.asarray(lam, float), CAP * np.asarray(her_share, float))
