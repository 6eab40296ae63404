"""The committed rule study (data/why-rule, from studies/why-rule.toml; exploratory): fixed before
any of its results, every cell at its runs and seeds from one clean commit and the study file's
hash, with greedy evaluation, every table the report shows recomputed from the cells, and its
figure shown."""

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
)

from oymb.analysis import why, why_rule
from oymb.analysis.stats import ALPHA, holm
from oymb.experiments.studies import registered_digest
from oymb.experiments.study import cell_paths, check_record, load_hypotheses, load_study

STUDY = ROOT / "studies" / "why-rule.toml"
OUT = DATA / "why-rule"
SHOWN = ("rule", "cost", "leads")


table = partial(committed_table, "why_rule")
"""data/tables/why_rule_<stem>.csv"""


@pytest.fixture(scope="module")
def cells():
    return why.study_cells(STUDY, OUT)


@pytest.fixture(scope="module")
def verdicts(cells):
    recomputed = why.why_table(cells, load_hypotheses(STUDY))
    assert_same_table(table("verdicts"), recomputed, "why_rule_verdicts")
    return recomputed


def test_every_cell_is_committed_at_its_runs_and_seeds_from_one_clean_commit_and_is_evaluated(cells):
    digest = registered_digest(STUDY)  # the file less its header
    check_record(STUDY, OUT)  # every cell made from the file as it is, and verified
    commits = set()
    for cell in load_study(STUDY):
        _, meta = cell_paths(OUT, cell)
        saved = json.loads(meta.read_text())
        assert saved["study_file"]["sha256"] == digest, cell.name
        assert saved["config"]["seed"] == 60000, cell.name  # a base no other study uses
        assert saved["kernels"]["mode"] == "pinned", cell.name
        frame, diagnostics = cells[cell.name]
        for variant in ("her", "oymb", "oymb-capped"):
            mine = frame[frame.variant == variant]
            assert sorted(mine.run.unique()) == list(range(12)), (cell.name, variant)
            assert np.isfinite(why.last_evaluation(diagnostics, variant)), (cell.name, variant)
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40  # a clean tree's (a dirty one's ends in "-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_the_study_file_was_fixed_before_any_result_and_never_changed():
    sessions = json.loads((OUT / "study.json").read_text())["sessions"]
    ran = [session["provenance"]["git_commit"] for session in sessions]
    assert ran and all(len(c) == 40 and not c.endswith("-dirty") for c in ran)
    assert_fixed_before_its_data("studies/why-rule.toml", "why-rule", also=tuple(ran))


def test_every_registered_comparison_is_judged_once_holm_within_its_family(verdicts):
    expected = [(h.name, h.family, cell, v, b) for h in load_hypotheses(STUDY)
                for cell in h.cells for v, b in h.compare]
    assert list(verdicts[["hypothesis", "family", "cell", "variant", "baseline"]].itertuples(
        index=False, name=None)) == expected
    assert verdicts.family.value_counts().to_dict() == {
        "rule against HER": 9, "rule against OYMB": 9, "OYMB against HER": 9}
    for _, family in verdicts.groupby("family", sort=False):
        assert family.p_holm.to_numpy() == pytest.approx(holm(family.p_value.to_numpy()))
    for r in verdicts.itertuples():  # the one decision rule, on Holm's adjusted p
        defined = not np.isnan([r.ratio, r.ratio_ci_low, r.ratio_ci_high]).any()
        significant = defined and r.p_holm < ALPHA
        assert r.verdict == ("helps" if significant and r.ratio_ci_low > 1 else
                             "hurts" if significant and r.ratio_ci_high < 1 else "inconclusive"), r.cell


def test_the_rule_cost_and_leads_tables_agree_with_the_cells(cells, verdicts):
    rule = why_rule.rule_table(verdicts, load_study(STUDY), cells)
    assert_same_table(table("rule"), rule, "why_rule_rule")
    assert_same_table(table("cost"), why_rule.cost_by_cell(STUDY, OUT), "why_rule_cost")
    assert_same_table(table("leads"), why.leads(verdicts, tests=len(rule)), "why_rule_leads")


def test_report_shows_the_rule_tables_verbatim_and_the_ratio_figure():
    assert_report_shows(tuple(f"why_rule_{stem}" for stem in SHOWN), ("why_rule_ratios",))
