"""The report's computations: final successes, the bootstrap ratio, N-variant tables."""

import math

import numpy as np
import pandas as pd
import pytest

from oymb.analysis.paper import CLAIMS, HELPS
from oymb.analysis.report import (
    PAPER_FAMILY,
    comparisons,
    final_successes,
    hyperparameter_table,
    in_order,
    lidar_table,
    results_table,
    to_markdown,
)
from oymb.analysis.stats import KINDS, compare, holm, probability_of_improvement, runs_to_settle
from oymb.core.variants import BASELINE, VARIANTS
from oymb.envs.tasks import BITFLIP_TASKS, MULTI_GOAL_TASKS, PAPER_TASKS, TASKS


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


def test_every_task_has_a_claim_of_a_known_kind():
    # robo-multi and BitFlipping are not the paper's
    assert set(CLAIMS) == set(TASKS) - set(MULTI_GOAL_TASKS) - set(BITFLIP_TASKS)
    assert {claim.kind for claim in CLAIMS.values()} <= set(KINDS)


def frame_of(finals: dict[str, list[float]], task: str = "robo-medium") -> pd.DataFrame:
    """A results frame of one task whose runs end (after two episodes) at ``finals``."""
    return pd.DataFrame([
        {"task": task, "variant": v, "run": run, "episode": episode,
         "cumulative_successes": final * (episode + 1) / 2}
        for v, runs in finals.items() for run, final in enumerate(runs) for episode in (0, 1)
    ])


def test_results_table_compares_every_variant_present_against_the_baseline():
    rng = np.random.default_rng(1)
    her = rng.integers(5, 15, 8).astype(float)
    finals = {"oymb-per": her * 1.5, "her": her, "per": her + rng.normal(0, 1, 8), "oymb": her * 3}
    table = results_table(frame_of(finals))
    assert list(table.variant) == ["oymb", "per", "oymb-per"]  # the registry's order
    assert set(table.baseline) == {BASELINE}
    assert list(table.family) == [PAPER_FAMILY, "other", "other"]
    assert list(table.claim) == [CLAIMS["robo-medium"].text, HELPS.text, HELPS.text]
    assert {"p_value", "p_holm", "verdict", "claim_verdict"} <= set(table.columns)
    other = table[table.family == "other"]
    np.testing.assert_allclose(other.p_holm, holm(other.p_value))
    oymb = table.iloc[0]
    assert oymb.ratio == pytest.approx(3.0) and oymb.p_holm == oymb.p_value  # a family of one
    assert (oymb.verdict, oymb.claim_verdict) == ("helps", "reproduced")
    named = results_table(frame_of(finals), pairs=[("oymb", "per"), ("oymb", "her")])
    assert list(zip(named.variant, named.baseline))[-1] == ("oymb", "per")  # named, once
    assert len(named) == 4
    against_per = results_table(frame_of(finals), baseline="per")
    assert list(against_per.variant) == ["her", "oymb", "oymb-per"]
    assert set(against_per.family) == {"other"}  # the paper claims nothing against PER


def test_in_order_and_comparisons_follow_the_registry():
    assert in_order(["zeta", "oymb", "her", "her", "alpha"]) == ["her", "oymb", "alpha", "zeta"]
    assert comparisons(["per", "her", "oymb"]) == [("oymb", "her"), ("per", "her")]
    assert comparisons(["per", "oymb"]) == []  # no baseline, nothing against it
    assert comparisons(["per", "oymb"], pairs=[("oymb", "per"), ("oymb", "her")]) == [("oymb", "per")]


def test_tables_read_the_single_sources():
    table2 = hyperparameter_table()
    assert table2.set_index("task")["lambda"].to_dict() == {t: TASKS[t].lam for t in PAPER_TASKS}
    assert lidar_table().to_dict("list") == {
        "squares_away": ["1", "2", "3", ">=4"], "reading_low": [10, 31, 81, 151],
        "reading_high": [30, 80, 150, 300],
    }
    md = to_markdown(lidar_table())
    assert md.splitlines()[0] == "| squares_away | reading_low | reading_high |"


def test_one_colour_per_registry_variant_and_a_fixed_one_for_others():
    from oymb.analysis import plots

    assert set(plots.VARIANT_COLOURS) == set(VARIANTS)
    assert len(set(plots.VARIANT_COLOURS.values())) == len(VARIANTS)
    assert [plots.label(v) for v in VARIANTS] == [v.label for v in VARIANTS.values()]
    assert plots.colour("no-such-sampler") == plots.colour("no-such-sampler") in plots.PALETTE
    assert plots.colour("no-such-sampler") not in plots.VARIANT_COLOURS.values()
    assert plots.label("no-such-sampler") == "no-such-sampler"


def test_curves_and_forest_show_every_variant_in_its_colour():
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.colors import to_hex

    from oymb.analysis import plots

    finals = {v: [4.0 + i, 6.0 + i, 5.0 + i] for i, v in enumerate(reversed(list(VARIANTS)))}
    ax = plots.cumulative_successes(frame_of(finals), "robo-medium", "curves")
    shown = {t.get_text(): to_hex(h.get_color()) for t, h in zip(ax.get_legend().get_texts(),
                                                                ax.get_legend().legend_handles)}
    assert shown == {v.label: plots.VARIANT_COLOURS[name].lower() for name, v in VARIANTS.items()}
    table = results_table(frame_of(finals)).assign(label=lambda t: t.variant)
    ax = plots.forest(table, "forest")
    labels = [t.get_text() for t in ax.get_legend().get_texts()]
    assert labels == [f"{v.label}, 95% CI" for name, v in VARIANTS.items() if name != BASELINE]
    matplotlib.pyplot.close("all")


def test_study_tables_compare_every_variant_and_named_pair_in_one_family_per_table():
    from oymb.analysis.study_report import study_tables

    her = np.array([8.0, 10, 12, 9, 11])
    finals = {"her": her, "oymb": her * 1.2, "per": her + 1, "oymb-per": her * 0.9}
    cells = {"A-robo-medium": frame_of(finals), "C-robo-medium-lam-0.5": frame_of(finals),
             "C-robo-medium-lam-0.75": frame_of(finals)}
    tables = study_tables(cells, pairs=[("oymb", "per")])
    lam = tables["study_lambda"]
    assert list(zip(lam.variant, lam.baseline)) == [
        ("oymb", "her"), ("per", "her"), ("oymb-per", "her"), ("oymb", "per")] * 2
    assert set(lam.family) == {"study_lambda"} and set(lam.claim) == {"at least as well"}
    np.testing.assert_allclose(lam.p_holm, holm(lam.p_value))  # 8 tests, one family
    verdicts = tables["study_verdicts"]
    assert list(verdicts.claim) == [CLAIMS["robo-medium"].text] + [HELPS.text] * 3
    assert tables["study_future"].empty and tables["study_epsilon_horizon"].empty
