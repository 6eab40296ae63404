"""The rule study's analysis (``oymb.analysis.why_rule``): the share of OYMB's gain a rule keeps."""

import numpy as np
import pytest

from oymb.analysis.why_rule import gain_kept


def test_the_gain_kept_is_the_rules_gain_over_the_boxs_with_a_paired_interval():
    rng = np.random.default_rng(0)
    her = rng.poisson(10, 20).astype(float)
    box = her + 10 + rng.normal(0, 2, 20)
    rule = her + 5 + rng.normal(0, 2, 20)
    point, low, high = gain_kept(rule, box, her)
    assert point == pytest.approx((rule.mean() - her.mean()) / (box.mean() - her.mean()))
    assert low < point < high and 0.3 < low and high < 0.7
    assert gain_kept(her, her, her) == pytest.approx((np.nan,) * 3, nan_ok=True)  # no gain to keep
    assert np.isnan(gain_kept(rule, her - 1, her)[0])  # the box lost: nothing kept
