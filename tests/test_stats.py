"""The decision rule (docs/design.md, "Statistics"): Holm's adjustment and every verdict branch."""

import math

import numpy as np
import pytest

from oymb.analysis.paper import AT_LEAST_AS_WELL, CLAIMS, HELPS, Claim
from oymb.analysis.stats import ALPHA, MARGIN, Comparison, decide, holm, threshold

NAN = math.nan


def test_holm_against_a_hand_computed_family():
    # sorted: 0.01 x 4 = 0.04; 0.02 x 3 = 0.06; 0.03 x 2 = 0.06; 0.5 x 1 = 0.5 (each at least the last)
    np.testing.assert_allclose(holm([0.03, 0.5, 0.01, 0.02]), [0.06, 0.5, 0.04, 0.06])
    # a later product smaller than an earlier one is raised to it (the step-down's monotonicity)
    np.testing.assert_allclose(holm([0.01, 0.04, 0.045]), [0.03, 0.08, 0.08])
    np.testing.assert_allclose(holm([0.2, 0.6]), [0.4, 0.6])
    np.testing.assert_allclose(holm([0.7, 0.9]), [1.0, 1.0])  # capped at 1
    assert holm([0.04]).tolist() == [0.04]  # a family of one is not adjusted
    with pytest.raises(ValueError):
        holm([0.1, NAN])


def comparison(ratio: float, low: float, high: float, p: float) -> Comparison:
    return Comparison(10, 10.0, 10.0 * ratio, ratio, low, high, p, 0.5, 0.4, 0.6)


def one(claim: Claim, ratio: float, low: float, high: float, p: float = 0.001):
    (d,) = decide([(comparison(ratio, low, high, p), claim)])
    return d.verdict, d.claim_verdict


TWICE = Claim("over twice as often", "factor", 2.0)


def test_each_branch_of_the_rule():
    assert one(HELPS, 1.5, 1.2, 1.9) == ("helps", "reproduced")
    assert one(HELPS, 1.5, 1.2, 1.9, p=0.2) == ("inconclusive", "inconclusive")  # not significant
    assert one(HELPS, 1.3, 0.98, 1.7) == ("inconclusive", "inconclusive")  # bound not above 1
    assert one(HELPS, 0.6, 0.4, 0.8) == ("hurts", "not reproduced")
    assert one(HELPS, 0.6, 0.4, 0.8, p=0.2) == ("inconclusive", "not reproduced")  # no gain in the interval
    assert one(AT_LEAST_AS_WELL, 1.0, MARGIN, 1.1, p=0.9) == ("at least as well", "reproduced")
    assert one(AT_LEAST_AS_WELL, 1.15, 0.80, 1.66, p=0.6) == ("inconclusive", "inconclusive")  # robo-medium
    assert one(AT_LEAST_AS_WELL, 1.5, 1.2, 1.9) == ("helps", "reproduced")
    assert one(AT_LEAST_AS_WELL, 0.6, 0.4, 0.8) == ("hurts", "not reproduced")
    assert one(AT_LEAST_AS_WELL, 0.6, 0.4, 0.8, p=0.06) == ("inconclusive", "inconclusive")
    assert one(AT_LEAST_AS_WELL, 0.95, 0.92, 0.98) == ("at least as well", "reproduced")  # inside the margin
    assert one(TWICE, 2.5, 2.1, 3.0) == ("helps", "reproduced")
    assert one(TWICE, 2.5, 2.1, 3.0, p=0.3) == ("inconclusive", "inconclusive")
    assert one(TWICE, 1.6, 1.2, 1.9) == ("helps", "not reproduced")  # helps, but short of twice
    assert one(TWICE, 2.2, 1.5, 3.0) == ("helps", "inconclusive")
    assert one(TWICE, 1.0, 0.99, 1.03, p=1.0) == ("inconclusive", "not reproduced")
    for claim in (HELPS, AT_LEAST_AS_WELL, TWICE):
        assert one(claim, NAN, NAN, NAN) == ("inconclusive", "inconclusive")
    assert [threshold(c) for c in (HELPS, AT_LEAST_AS_WELL, TWICE, CLAIMS["robo-hard"])] == [1, MARGIN, 2, 4]
    with pytest.raises(ValueError):
        threshold(Claim("bigger", "larger"))


def test_the_family_shares_the_adjustment():
    # alone, p = 0.02 helps; beside four others it is 0.02 x 5 = 0.1 and no longer does
    strong = comparison(1.5, 1.2, 1.9, 0.02)
    assert decide([(strong, HELPS)])[0].verdict == "helps"
    family = [(strong, HELPS)] + [(comparison(1.0, 0.8, 1.2, 0.5), HELPS)] * 4
    decisions = decide(family)
    assert decisions[0].p_holm == pytest.approx(0.1) and decisions[0].p_holm >= ALPHA
    assert [d.verdict for d in decisions] == ["inconclusive"] * 5
    assert decide([]) == []


def test_power_and_runs_agree_and_fix_the_replications_counts():
    from oymb.analysis.power import power, runs_for

    assert runs_for(0.49, 0.05 / 3) == 44 and power(0.49, 44, 0.05 / 3) >= 0.8 > power(0.49, 43, 0.05 / 3)
    assert power(0.49, 20, 0.05 / 3) == pytest.approx(0.42, abs=0.01)  # why Robo hard got 44 runs
    assert power(0.0, 1000, 0.05) == pytest.approx(0.025)  # no effect: one tail's alpha
    # the paired t-test's own power (the noncentral t), below the approximation's at few runs
    assert power(0.0, 12, 0.05, exact=True) == pytest.approx(0.025)  # no effect: its direction's tail
    t_power = power(1.0, 12, 0.05 / 3, exact=True)
    assert t_power == pytest.approx(0.73, abs=0.01) and t_power < power(1.0, 12, 0.05 / 3)
    n = runs_for(1.0, 0.05 / 3, exact=True)
    assert n == 14 and power(1.0, n, 0.05 / 3, exact=True) >= 0.8 > power(1.0, n - 1, 0.05 / 3, exact=True)


def test_a_planned_run_count_is_one_the_permutation_test_can_pass():
    from oymb.analysis.power import permutation_floor, runs_for
    from oymb.analysis.stats import compare

    assert permutation_floor(0.05) == 6 and permutation_floor(0.05 / 6) == 8  # 2 / 2^n below alpha
    assert runs_for(3.0, 0.05 / 2, exact=True) >= permutation_floor(0.05 / 2)  # a huge effect's floor
    for n, alpha in ((5, 0.05), (6, 0.05)):  # every pair gains: the smallest p there is
        p = compare(np.arange(n) + 10.0, np.arange(n, dtype=float)).p_value
        assert (p < alpha) == (n >= permutation_floor(alpha)), (n, p)
