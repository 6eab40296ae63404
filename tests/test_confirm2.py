"""The second confirmatory study's plan and outcomes (oymb.analysis.confirm2)."""

import numpy as np
import pandas as pd
import pytest
from study_helpers import ROOT

from oymb.analysis import confirm2
from oymb.analysis.power import power, runs_for
from oymb.experiments.study import load_hypotheses


def test_every_hypothesis_has_its_prediction():
    assert {h.name for h in load_hypotheses(ROOT / confirm2.STUDY)} == set(confirm2.PREDICTED)


def test_a_verdict_confirms_contradicts_or_neither():
    assert confirm2.outcome("lead-mountaincar-real", "hurts") == "confirmed"
    assert confirm2.outcome("lead-mountaincar-real", "helps") == "contradicted"
    assert confirm2.outcome("lead-mountaincar-real", "inconclusive") == "not confirmed"
    assert confirm2.outcome("rule-no-harm", "helps") == "confirmed"  # better than HER is at least as well
    assert confirm2.outcome("rule-no-harm", "hurts") == "contradicted"


def test_outcomes_sit_beside_the_verdicts_and_their_earlier_cell():
    verdicts = pd.DataFrame([{"hypothesis": "lead-lockstep-robo", "family": "leads", "cell": "L-robo-medium",
                              "variant": "oymb", "baseline": "her", "ratio": 1.2, "ratio_ci_low": 0.9,
                              "ratio_ci_high": 1.6, "p_holm": 0.3, "verdict": "inconclusive"}])
    (row,) = confirm2.leads_table(verdicts).itertuples()
    assert (row.planned_from, row.predicted, row.outcome) == ("why/X-lockstep-robo", "helps", "not confirmed")


def test_the_plan_powers_a_one_sided_claim_only_in_its_direction():
    rng = np.random.default_rng(0)
    better = rng.normal(1.0, 1.0, 12)
    found = confirm2.planned(better, 20, 0.01, "helps")
    d = better.mean() / better.std(ddof=1)
    assert (found["effect_d"], found["power"], found["runs_for_80%"]) == pytest.approx(
        (d, power(d, 20, 0.01, exact=True), runs_for(d, 0.01, exact=True)))
    assert confirm2.planned(-better, 20, 0.01, "hurts")["power"] == pytest.approx(found["power"])
    worse = confirm2.planned(-better, 20, 0.01, "non-inferior")
    assert (worse["power"], worse["runs_for_80%"]) == (0.0, np.inf)  # below the margin: no power
    same = confirm2.planned(np.full(12, 3.0), 20, 0.01, "non-inferior")  # alike run for run
    assert (same["power"], same["runs_for_80%"]) == (1.0, 2)


def test_the_metric_a_comparison_is_planned_by_turns_steps_into_speed():
    values = pd.DataFrame({"her": [5000.0, 6000.0], "oymb": [4000.0, 5000.0]})
    arms = ("oymb", "oymb", "her")
    speed = confirm2.differences(values, "helps", "steps_to_eval_success", arms, "oymb", "her")
    assert list(speed) == [1000, 1000]
    assert list(confirm2.differences(values, "non-inferior", "final_successes", arms, "oymb", "her")) == [
        pytest.approx(4000 - 0.9 * 5000), pytest.approx(5000 - 0.9 * 6000)]
    half = confirm2.differences(values, "keeps-half", "final_successes", arms, "oymb-capped", "her")
    assert list(half) == [pytest.approx(4000 - 4500), pytest.approx(5000 - 5500)]


def test_the_plan_reads_every_comparison_from_committed_cells_and_fits_the_budget():
    """Every primary comparison has an earlier effect to plan from; the study's measured-ahead
    cost stays within the 8 job-hours the study was given."""
    plan = confirm2.plan_table()
    comparisons = sum(len(h.cells) * len(h.compare) for h in load_hypotheses(ROOT / confirm2.STUDY))
    assert len(plan) == comparisons
    primary = plan[~plan.family.str.startswith("secondary")]
    assert primary.effect_d.notna().all() and (primary.earlier_runs >= 5).all()
    assert confirm2.cost_table().set_index("cell").loc["all", "job_hours"] < 8
