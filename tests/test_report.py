"""The report's computations: final successes, the bootstrap ratio and the verdict rule."""

import math

import numpy as np
import pandas as pd
import pytest

from oymb.paper import CLAIMS, Claim, verdict
from oymb.report import final_successes, hyperparameter_table, lidar_table, to_markdown
from oymb.stats import compare, probability_of_improvement, runs_to_settle
from oymb.tasks import PAPER_TASKS, TASKS


def test_final_successes_take_each_runs_last_episode():
    frame = pd.DataFrame({
        "task": "t", "variant": ["her"] * 3 + ["oymb"] * 3, "run": 0,
        "episode": [0, 1, 2] * 2, "cumulative_successes": [0, 1, 1, 1, 2, 3],
    })
    assert final_successes(frame).final.tolist() == [1, 3]


def test_ratio_interval_permutation_test_and_probability_of_improvement():
    her, oymb = np.array([10, 12, 8, 10, 11, 9]), np.array([20, 25, 15, 20, 23, 17])
    c = compare(oymb, her)
    assert c.ratio == pytest.approx(2.0)
    assert c.ratio_low <= c.ratio <= c.ratio_high and c.ratio_high - c.ratio_low < 0.3  # tightly paired
    assert c.p_value == pytest.approx(2 / 2**6)  # exact: only all-flipped pairs are as extreme
    assert c.improvement == 1.0
    same = compare(her, her)
    assert (same.ratio, same.p_value, same.improvement) == (1.0, 1.0, 0.5)
    assert math.isnan(compare(np.ones(3), np.zeros(3)).ratio)
    assert probability_of_improvement([1, 2, 3], [2, 2, 2]) == pytest.approx(0.5)


def test_runs_to_settle_grow_with_the_spread_and_shrink_with_the_gap():
    rng = np.random.default_rng(0)
    her = rng.normal(10, 1, 20)
    tight, loose = her * 1.2 + rng.normal(0, 0.5, 20), her * 1.2 + rng.normal(0, 3, 20)
    assert runs_to_settle(tight, her, 1.0) < runs_to_settle(loose, her, 1.0)
    assert runs_to_settle(tight, her, 1.0) < runs_to_settle(tight, her, 1.15)
    assert runs_to_settle(her, her, 1.0) == math.inf


def test_verdict_rule():
    twice = Claim("over twice as often", 2.0, False)
    assert verdict(twice, 2.5, 2.1, 3.0) == "reproduced"
    assert verdict(twice, 2.5, 1.5, 3.0) == "inconclusive"
    assert verdict(twice, 1.2, 0.9, 1.6) == "not reproduced"
    tie = Claim("at least as well", 1.0, True)
    assert verdict(tie, 1.0, 0.8, 1.3) == "reproduced"
    assert verdict(tie, 0.9, 0.7, 1.1) == "inconclusive"
    assert verdict(tie, 0.5, 0.3, 0.8) == "not reproduced"
    assert verdict(twice, float("nan"), float("nan"), float("nan")) == "inconclusive"
    assert set(CLAIMS) == set(TASKS)


def test_tables_read_the_single_sources():
    table3 = hyperparameter_table()
    assert table3.set_index("task")["lambda"].to_dict() == {t: TASKS[t].lam for t in PAPER_TASKS}
    assert lidar_table().to_dict("list") == {
        "squares_away": ["1", "2", "3", ">=4"], "reading_low": [10, 31, 81, 151],
        "reading_high": [30, 80, 150, 300],
    }
    md = to_markdown(lidar_table())
    assert md.splitlines()[0] == "| squares_away | reading_low | reading_high |"
