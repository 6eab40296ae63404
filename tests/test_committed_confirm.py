"""The committed confirmatory study (data/confirm, from studies/confirm.toml): registered before
any of its results, every cell at its runs and seeds from one clean commit and the study file's
hash, and every table the report shows recomputed from the cells, the Holm adjustment and the
decision rule by hand."""

import json
from functools import partial

import numpy as np
import pandas as pd
import pytest
from committed_helpers import (
    DATA,
    ROOT,
    assert_fixed_before_its_data,
    assert_report_shows,
    assert_same_table,
    committed_table,
)
from scipy import stats

from oymb.analysis import aggregates, confirm_report
from oymb.analysis.stats import ALPHA
from oymb.analysis.study_report import load_cells
from oymb.experiments.result_files import read_verified_csv
from oymb.experiments.studies import registered_digest
from oymb.experiments.study import cell_paths, check_record, load_hypotheses, load_study

STUDY = ROOT / "studies" / "confirm.toml"
TABLES = ("verdicts", "aggregates", "learning", "difficulty", "batches", "goals", "fetch_steps")
FIGURES = ("forest", "pairs", "profiles", "difficulty", "rivals", "goals")



@pytest.fixture(scope="module")
def cells():
    return load_cells(STUDY, DATA / "confirm")


@pytest.fixture(scope="module")
def verdicts():
    return pd.read_csv(DATA / "tables" / "confirm_verdicts.csv")


table = partial(committed_table, "confirm")
"""data/tables/confirm_<stem>.csv"""


def test_every_cell_is_committed_at_its_runs_and_seeds_from_one_clean_commit_and_the_file():
    digest = registered_digest(STUDY)  # the file less its header
    commits = set()
    assert [c.name for c in check_record(STUDY, DATA / "confirm")] == [c.name for c in load_study(STUDY)]
    for cell in load_study(STUDY):
        csv, meta = cell_paths(DATA / "confirm", cell)
        saved = json.loads(meta.read_text())
        assert saved["study_file"]["sha256"] == digest, cell.name
        assert cell.config.seed == 10000  # fresh seeds: every earlier result starts at 0
        frame = read_verified_csv(csv, meta)  # its CSV or Parquet file, as its JSON says
        assert set(frame.variant) == set(cell.config.variants), cell.name
        assert sorted(frame.run.unique()) == list(range(cell.config.runs)), cell.name
        commit = saved["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_the_study_file_was_registered_before_any_result_and_never_changed():
    assert_fixed_before_its_data("studies/confirm.toml", "confirm")


def test_verdicts_agree_with_the_committed_cells(cells, verdicts):
    recomputed = confirm_report.hypothesis_table(cells, load_hypotheses(STUDY))
    assert_same_table(verdicts, recomputed, "confirm_verdicts")


def test_every_registered_comparison_is_in_the_table_once_with_its_runs(verdicts):
    runs = {cell.name: cell.config.runs for cell in load_study(STUDY)}
    expected = [(h.name, h.family, cell, v, b) for h in load_hypotheses(STUDY)
                for cell in h.cells for v, b in h.compare]
    assert list(verdicts[["hypothesis", "family", "cell", "variant", "baseline"]].itertuples(
        index=False, name=None)) == expected
    assert list(verdicts.runs) == [runs[cell] for _, _, cell, _, _ in expected]
    assert len(expected) == 33


def test_holm_and_the_decision_rule_by_hand(verdicts):
    for family, part in verdicts.groupby("family"):
        p = part.p_value.to_numpy()
        m = len(p)
        adjusted = np.empty(m)
        running = 0.0
        for rank, i in enumerate(np.argsort(p, kind="stable")):
            running = max(running, min(1.0, (m - rank) * p[i]))
            adjusted[i] = running
        # the CSV keeps 10 significant digits
        np.testing.assert_allclose(part.p_holm, adjusted, rtol=1e-9, err_msg=family)
    for r in verdicts.itertuples():
        defined = not np.isnan([r.ratio, r.ratio_ci_low, r.ratio_ci_high]).any()
        significant = defined and r.p_holm < ALPHA
        expected = ("helps" if significant and r.ratio_ci_low > 1 else
                    "hurts" if significant and r.ratio_ci_high < 1 else "inconclusive")
        assert r.verdict == expected, (r.cell, r.variant, r.baseline)


def test_a_permutation_p_and_a_ratio_straight_from_scipy(cells, verdicts):
    row = verdicts.iloc[0]
    by = confirm_report.finals(cells[row.cell])
    variant, baseline = by[row.variant].to_numpy(float), by[row.baseline].to_numpy(float)
    assert row.ratio == pytest.approx(variant.mean() / baseline.mean(), rel=1e-9)
    p = stats.permutation_test((variant, baseline), lambda x, y, axis: x.mean(axis) - y.mean(axis),
                               permutation_type="samples", vectorized=True, n_resamples=10_000,
                               random_state=0).pvalue
    assert row.p_value == pytest.approx(p, rel=1e-9)


def test_the_tables_read_beside_the_tests_agree_with_the_cells(cells, verdicts):
    design = load_study(STUDY)
    assert_same_table(table("batches"), confirm_report.batch_success(cells, design), "confirm_batches")
    assert_same_table(table("goals"), confirm_report.goal_table(cells["G-robo-multi"]), "confirm_goals")
    assert_same_table(table("fetch_steps"), confirm_report.steps_table(cells["F-fetchreach-sac"]),
                      "confirm_fetch_steps")
    assert_same_table(table("learning"), confirm_report.learning_table(cells), "confirm_learning")
    scores = aggregates.family_scores(cells, load_hypotheses(STUDY))
    assert_same_table(table("aggregates"), aggregates.aggregate_table(scores), "confirm_aggregates")
    difficulty = table("difficulty")
    oymb_her = verdicts[(verdicts.variant == "oymb") & (verdicts.baseline == "her")].reset_index(drop=True)
    assert list(difficulty.cell) == list(oymb_her.cell)
    for column in ("ratio", "ratio_ci_low", "ratio_ci_high", "p_holm"):
        np.testing.assert_allclose(difficulty[column], oymb_her[column], rtol=1e-12, equal_nan=True)
    assert list(difficulty.verdict) == list(oymb_her.verdict)
    bitflip = next(cell for cell in design if cell.name == "N-bitflip-8-final")
    shown = difficulty.set_index("cell").random_play_success["N-bitflip-8-final"]
    assert shown == confirm_report.random_play(bitflip)


def test_report_shows_the_confirmatory_tables_verbatim_and_its_figures_first():
    assert_report_shows(tuple(f"confirm_{stem}" for stem in TABLES),
                        tuple(f"confirm_{figure}" for figure in FIGURES))
    report = (ROOT / "REPORT.md").read_text()
    assert report.index("## The confirmatory study") < report.index("## Beyond the paper")


def test_the_aggregates_are_the_interquartile_means_of_each_familys_success_rates(cells):
    shown = table("aggregates").set_index(["family", "variant"])
    for h in load_hypotheses(STUDY):
        for variant in {v for pair in h.compare for v in pair}:
            runs = [cells[name][cells[name].variant == variant].groupby("run") for name in h.cells]
            rates = np.concatenate([[r.success.sum() / len(r) for _, r in by] for by in runs])
            row = shown.loc[(h.family, variant)]
            assert row.runs == len(rates) and row.cells == len(h.cells)
            assert row.iqm == pytest.approx(stats.trim_mean(rates, 0.25), rel=1e-9)
            assert row.iqm_ci_low <= row.iqm <= row.iqm_ci_high


def test_the_record_is_refused_when_its_study_file_or_a_cell_changed(tmp_path):
    import shutil

    from oymb.experiments.study import StudyError

    record = tmp_path / "confirm"
    shutil.copytree(DATA / "confirm", record)
    study = tmp_path / "confirm.toml"
    study.write_text(STUDY.read_text().replace("runs = 20", "runs = 21", 1))
    with pytest.raises(StudyError, match="was not made from .* as it is now"):
        check_record(study, record)
    name = load_study(STUDY)[0].name
    (record / name / f"{name}.parquet").write_bytes(b"")
    with pytest.raises(Exception, match=name):
        check_record(STUDY, record)
