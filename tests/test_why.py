"""The why-study's analysis (oymb/analysis/why.py): a cell's gain and candidates read from its
rows and diagnostics, and the ordering of gains by each candidate."""

import numpy as np
import pandas as pd
import pytest

from oymb.analysis.why import PREDICTORS, cell_facts, gain_table, ordering, pilot_table


def cell(her_finals, oymb_finals, her_share=0.1, oymb_share=0.3, episodes=4):
    rows = []
    for variant, finals, share in (("her", her_finals, her_share), ("oymb", oymb_finals, oymb_share)):
        for run, final in enumerate(finals):
            successes = np.zeros(episodes, int)
            successes[:final] = 1  # final successes in the first episodes
            rows += [{"variant": variant, "run": run, "episode": e, "success": int(successes[e]),
                      "cumulative_successes": int(successes[: e + 1].sum()), "nonzero_fraction": share}
                     for e in range(episodes)]
    return pd.DataFrame(rows)


def test_a_cells_gain_is_the_ratio_of_mean_finals_and_its_shares_are_read_per_arm():
    facts = cell_facts(cell([1, 3], [2, 4]))
    assert facts["runs"] == 2 and facts["her_final_mean"] == 2 and facts["oymb_final_mean"] == 3
    assert facts["gain"] == pytest.approx(1.5)
    assert facts["her_success_rate"] == pytest.approx(4 / 8)
    assert facts["her_batch_share"] == pytest.approx(0.1) and facts["extra_share"] == pytest.approx(0.2)
    assert np.isnan(facts["reuse"]) and np.isnan(facts["overestimation"])  # no diagnostics


def test_diagnostics_give_reuse_and_overestimation_against_hers():
    diagnostics = pd.DataFrame({
        "variant": ["her", "her", "oymb", "oymb"], "real_reuse_mean": [np.nan, np.nan, 10.0, 30.0],
        "relabelled_reuse_mean": [np.nan, np.nan, 20.0, 5.0], "q_start": [1.0, 1.0, 3.0, 5.0],
        "discounted_return": [0.5, 0.5, 0.0, 0.0]})
    facts = cell_facts(cell([1, 3], [2, 4]), diagnostics)
    assert facts["reuse"] == pytest.approx((20 + 30) / 2)  # the larger pool's, per period
    assert facts["overestimation"] == pytest.approx(4.0 - 0.5)


def test_a_candidate_that_orders_every_gain_comes_first_with_rho_one():
    cells = {("s", f"c{i}"): (cell([2, 2], [k, k], her_share=0.1, oymb_share=0.1 + 0.1 * k), None)
             for i, k in enumerate([1, 2, 3, 4])}
    table = gain_table(cells)
    assert list(table.gain) == pytest.approx([0.5, 1.0, 1.5, 2.0])
    ranked = ordering(table)
    assert set(ranked.predictor) == set(PREDICTORS)
    assert ranked.predictor[0] == "extra_share" and ranked.spearman_rho[0] == pytest.approx(1.0)
    assert ranked.set_index("predictor").cells["reuse"] == 0  # never measured: no rho
    assert np.isnan(ranked.set_index("predictor").spearman_rho["reuse"])


def test_a_cell_without_both_arms_or_whose_her_never_succeeds_has_no_gain():
    lone = cell([1, 1], [1, 1]).query("variant == 'her'")
    table = gain_table({("s", "lone"): (lone, None), ("s", "floor"): (cell([0, 0], [1, 2]), None)})
    assert list(table.cell) == ["floor"] and np.isnan(table.gain[0])


def test_the_pilot_table_says_who_learned_and_what_a_run_cost():
    frame = cell([0, 0], [1, 3])
    diagnostics = pd.DataFrame({"variant": ["oymb"] * 4, "run": [0, 0, 1, 1],
                                "eval_success": [0.0, 0.5, np.nan, 1.0]})
    jobs = {"c": [{"arm": "robo-hard-her-0a1b2c3d4e", "wall_time_s": 10.0},
                  {"arm": "robo-hard-oymb-0a1b2c3d4e", "wall_time_s": 30.0},
                  {"arm": "robo-hard-oymb-real-0a1b2c3d4e", "wall_time_s": 99.0}]}  # another variant's
    table = pilot_table({"c": (frame, diagnostics)}, jobs).set_index("variant")
    assert table.runs_learning.to_dict() == {"her": 0, "oymb": 2}
    assert table.final_mean["oymb"] == 2 and table.last_eval_success["oymb"] == pytest.approx(0.75)
    assert np.isnan(table.last_eval_success["her"])
    assert table.seconds_per_run.to_dict() == {"her": 5.0, "oymb": 15.0}
