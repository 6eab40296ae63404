"""The committed why-study (data/why, from studies/why.toml; exploratory): fixed before any of its
results, every cell at its runs and seeds from one clean commit and the study file's hash, with
greedy evaluation, every table the report shows recomputed from the cells, and its figure shown."""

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

from oymb.analysis import why
from oymb.analysis.stats import ALPHA, holm
from oymb.experiments.studies import registered_digest
from oymb.experiments.study import cell_paths, check_record, load_hypotheses, load_study

STUDY = ROOT / "studies" / "why.toml"
SHOWN = ("crossing", "settings", "mountaincar", "ordering", "ordering_by_runner", "cost", "leads")



table = partial(committed_table, "why")
"""data/tables/why_<stem>.csv"""


@pytest.fixture(scope="module")
def cells():
    return why.study_cells(STUDY, DATA / "why")


@pytest.fixture(scope="module")
def verdicts(cells):
    recomputed = why.why_table(cells, load_hypotheses(STUDY))
    assert_same_table(table("verdicts"), recomputed, "why_verdicts")
    return recomputed


def test_every_cell_is_committed_at_its_runs_and_seeds_from_one_clean_commit_and_is_evaluated(cells):
    digest = registered_digest(STUDY)  # the file less its header
    design = load_study(STUDY)
    check_record(STUDY, DATA / "why")  # every cell made from the file as it is, and verified
    commits = set()
    for cell in design:
        _, meta = cell_paths(DATA / "why", cell)
        saved = json.loads(meta.read_text())
        assert saved["study_file"]["sha256"] == digest, cell.name
        assert saved["config"]["seed"] == 50000, cell.name  # a base no other study uses
        assert saved["kernels"]["mode"] == "pinned", cell.name
        frame, diagnostics = cells[cell.name]
        for variant in cell.config.variants:
            mine = frame[frame.variant == variant]
            assert sorted(mine.run.unique()) == list(range(cell.config.runs)), (cell.name, variant)
        for variant in cell.config.variants:  # greedy evaluation beside training, every arm
            assert np.isfinite(why.last_evaluation(diagnostics, variant)), (cell.name, variant)
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40  # a clean tree's (a dirty one's ends in "-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_the_study_file_was_fixed_before_any_result_and_never_changed():
    sessions = json.loads((DATA / "why" / "study.json").read_text())["sessions"]
    ran = [session["provenance"]["git_commit"] for session in sessions]
    assert ran and all(len(c) == 40 and not c.endswith("-dirty") for c in ran)
    assert_fixed_before_its_data("studies/why.toml", "why", also=tuple(ran))


def test_every_registered_comparison_is_judged_once_with_its_runs(verdicts):
    runs = {cell.name: cell.config.runs for cell in load_study(STUDY)}
    expected = [(h.name, h.family, cell, v, b) for h in load_hypotheses(STUDY)
                for cell in h.cells for v, b in h.compare]
    assert list(verdicts[["hypothesis", "family", "cell", "variant", "baseline"]].itertuples(
        index=False, name=None)) == expected
    assert list(verdicts.runs) == [runs[cell] for _, _, cell, _, _ in expected]
    assert verdicts.family.value_counts().to_dict() == {"crossing": 6, "one setting": 7, "mountaincar": 5}
    for _, family in verdicts.groupby("family", sort=False):  # Holm within each family
        assert family.p_holm.to_numpy() == pytest.approx(holm(family.p_value.to_numpy()))
    for r in verdicts.itertuples():  # the one decision rule, on Holm's adjusted p
        defined = not np.isnan([r.ratio, r.ratio_ci_low, r.ratio_ci_high]).any()
        significant = defined and r.p_holm < ALPHA
        assert r.verdict == ("helps" if significant and r.ratio_ci_low > 1 else
                             "hurts" if significant and r.ratio_ci_high < 1 else "inconclusive"), r.cell


def test_the_family_tables_gains_ordering_cost_and_leads_agree_with_the_cells(cells, verdicts):
    design = load_study(STUDY)
    crossing = why.family_table(verdicts, design, cells, "crossing", "X-sb3-bitflip")
    assert_same_table(table("crossing"), crossing, "why_crossing")
    settings = why.family_table(verdicts, design, cells, "one setting", "X-lockstep-bitflip",
                                base="X-lockstep-bitflip")
    assert_same_table(table("settings"), settings, "why_settings")
    mountaincar = why.family_table(verdicts, design, cells, "mountaincar", "M-mountaincar")
    assert_same_table(table("mountaincar"), mountaincar, "why_mountaincar")
    studies = {**why.STUDIES, "why": (STUDY, "why")}
    gains = why.gain_table(why.every_cell(DATA, ROOT, studies), runners=why.every_runner(DATA, ROOT, studies))
    assert_same_table(table("gains"), gains, "why_gains")
    assert set(gains.study) >= {"paper", "confirm", "why"}
    assert_same_table(table("ordering"), why.ordering(gains), "why_ordering")
    assert_same_table(table("ordering_by_runner"), why.ordering_by_runner(gains), "why_ordering_by_runner")
    assert_same_table(table("cost"), why.cost_table(STUDY, DATA / "why", load_hypotheses(STUDY)), "why_cost")
    found = why.leads(verdicts, tests=1)
    assert_same_table(table("leads"), why.leads(verdicts, tests=max(1, len(found))), "why_leads")


def test_report_shows_the_why_tables_verbatim_and_the_gain_figure():
    assert_report_shows(tuple(f"why_{stem}" for stem in SHOWN), ("why_gain",))
