"""The committed second confirmatory study (data/confirm-2, from studies/confirm-2.toml): fixed with
its design section before any of its jobs ran, every cell at its runs and seeds from one clean
commit, the study file's hash and the kernel settings, and every verdict, outcome, plan and cost
the report shows recomputed from the cells, the Holm adjustment and the decision rule by hand."""

import json
from functools import partial

import numpy as np
import pytest
from committed_helpers import (
    DATA,
    ROOT,
    assert_fixed_before_its_data,
    assert_report_shows,
    assert_same_table,
    committed_table,
    git,
)

from oymb.analysis import confirm2, why, why_rule
from oymb.analysis.confirm_report import finals, hypothesis_table
from oymb.analysis.stats import ALPHA, MARGIN, holm
from oymb.experiments.studies import registered_digest
from oymb.experiments.study import cell_paths, check_record, load_hypotheses, load_study

STUDY = ROOT / "studies" / "confirm-2.toml"
OUT = DATA / "confirm-2"


table = partial(committed_table, "confirm_2")
"""data/tables/confirm_2_<stem>.csv"""


@pytest.fixture(scope="module")
def cells():
    return why.study_cells(STUDY, OUT)


@pytest.fixture(scope="module")
def verdicts(cells):
    recomputed = hypothesis_table({name: frame for name, (frame, _) in cells.items()}, load_hypotheses(STUDY),
                                  {name: diagnostics for name, (_, diagnostics) in cells.items()})
    assert_same_table(table("verdicts"), recomputed, "confirm_2_verdicts")
    return recomputed


def test_every_cell_is_committed_at_its_runs_and_seeds_from_one_clean_commit_the_file_and_kernels(cells):
    digest = registered_digest(STUDY)  # the file less its header
    assert [c.name for c in check_record(STUDY, OUT)] == [c.name for c in load_study(STUDY)]
    commits = set()
    for cell in load_study(STUDY):
        _, meta = cell_paths(OUT, cell)
        saved = json.loads(meta.read_text())
        assert saved["study_file"]["sha256"] == digest, cell.name
        assert cell.config.seed == 70000  # a base no other study uses
        assert saved["kernels"]["mode"] == "pinned", cell.name
        frame, _ = cells[cell.name]
        assert set(frame.variant) == set(cell.config.variants), cell.name
        for variant in cell.config.variants:
            assert sorted(frame[frame.variant == variant].run.unique()) == list(range(cell.config.runs)), \
                (cell.name, variant)
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40, cell.name  # a clean tree's (a dirty one's ends in "-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_the_study_file_and_its_design_section_precede_every_data_commit_and_never_changed():
    sessions = json.loads((OUT / "study.json").read_text())["sessions"]
    ran = [session["provenance"]["git_commit"] for session in sessions]
    assert ran and all(len(c) == 40 and not c.endswith("-dirty") for c in ran)
    assert_fixed_before_its_data("studies/confirm-2.toml", "confirm-2", also=tuple(ran))
    fixed = git("log", "--diff-filter=A", "--format=%H", "--", "studies/confirm-2.toml")
    design = git("show", f"{fixed}:docs/design.md")
    section = design[design.index("## Second confirmatory study"):].split("\n## ", 1)[0]
    assert section in (ROOT / "docs" / "design.md").read_text()  # the section as registered, unchanged


def test_every_registered_comparison_is_judged_once_holm_within_its_family(verdicts):
    runs = {cell.name: cell.config.runs for cell in load_study(STUDY)}
    expected = [(h.name, h.family, cell, v, b) for h in load_hypotheses(STUDY)
                for cell in h.cells for v, *_, b in h.compare]
    assert list(verdicts[["hypothesis", "family", "cell", "variant", "baseline"]].itertuples(
        index=False, name=None)) == [(h, f, c, v, "(oymb + her) / 2" if h == "rule-keeps-half" else b)
                                     for h, f, c, v, b in expected]
    assert list(verdicts.runs) == [runs[cell] for _, _, cell, _, _ in expected]
    assert verdicts.family.value_counts().to_dict() == {
        "rule does not hurt": 14, "rule keeps half the gain": 7, "leads": 7, "robotics": 1,
        "secondary: greedy evaluation": 15}
    for _, family in verdicts.groupby("family", sort=False):
        assert family.p_holm.to_numpy() == pytest.approx(holm(family.p_value.to_numpy()))
    claims = {h.name: h.claim for h in load_hypotheses(STUDY)}
    for r in verdicts.itertuples():  # the one decision rule, on Holm's adjusted p
        defined = not np.isnan([r.ratio, r.ratio_ci_low, r.ratio_ci_high]).any()
        significant = defined and r.p_holm < ALPHA
        if claims[r.hypothesis] == "non-inferior":
            expected = ("helps" if significant and r.ratio_ci_low > 1 else
                        "at least as well" if defined and r.ratio_ci_low >= MARGIN else
                        "hurts" if significant and r.ratio_ci_high < 1 else "inconclusive")
        else:
            expected = ("helps" if significant and r.ratio_ci_low > 1 else
                        "hurts" if significant and r.ratio_ci_high < 1 else "inconclusive")
        assert r.verdict == expected, (r.cell, r.variant, r.baseline)


def test_a_keeps_half_ratio_is_the_rule_over_the_midpoint_of_the_box_and_her(cells, verdicts):
    row = verdicts[verdicts.hypothesis == "rule-keeps-half"].iloc[0]
    final = finals(cells[row.cell][0])
    midpoint = (final["oymb"] + final["her"]) / 2
    assert row.ratio == pytest.approx(final["oymb-capped"].mean() / midpoint.mean(), rel=1e-9)


def test_the_outcomes_plan_and_cost_tables_agree_with_the_cells(verdicts):
    outcomes = confirm2.leads_table(verdicts)
    assert_same_table(table("outcomes"), outcomes, "confirm_2_outcomes")
    for r in outcomes.itertuples():
        assert r.outcome == confirm2.outcome(r.hypothesis, r.verdict)
    assert_same_table(table("plan"), confirm2.plan_table(STUDY, ROOT), "confirm_2_plan")
    assert_same_table(table("cost"), why_rule.cost_by_cell(STUDY, OUT), "confirm_2_cost")


def test_report_shows_the_second_studys_tables_verbatim_and_its_forest():
    assert_report_shows(("confirm_2_outcomes",), ("confirm_2_forest",))  # the verdicts with their predictions
