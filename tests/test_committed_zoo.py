"""The committed zoo reproduction (data/zoo, from studies/zoo.toml): every cell at its runs and
seeds from one clean commit, its tables recomputed from the cells, and REPORT showing them."""

import json

import numpy as np
import pandas as pd
from committed_helpers import DATA, ROOT, assert_report_shows, assert_same_table

from oymb.analysis import zoo_report
from oymb.analysis.study_report import load_cells, time_table
from oymb.experiments.study import cell_paths, finished, load_study

STUDY = ROOT / "studies" / "zoo.toml"


def test_every_zoo_cell_is_committed_at_its_runs_and_seeds_from_one_clean_commit():
    commits = set()
    for cell in load_study(STUDY):
        csv, meta = cell_paths(DATA / "zoo", cell)
        assert finished(csv, meta, cell.config), cell.name  # its config and today's zoo runner
        frame = pd.read_csv(csv)
        train = frame[frame.phase == "train"]
        assert sorted(train.seed.unique()) == [cell.config.seed + i for i in range(cell.config.runs)]
        assert set(frame.variant) == set(cell.config.variants)
        assert (train.groupby(["variant", "run"]).timesteps.max() == 20_000).all()  # the entry's budget
        evals = frame[frame.phase == "eval"]
        assert (evals.groupby(["variant", "run"]).size() == 20_000 // cell.config.eval_freq).all()
        commit = json.loads(meta.read_text())["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_the_zoo_tables_agree_with_the_cells_and_report_shows_them():
    design = load_study(STUDY)
    cells = load_cells(STUDY, DATA / "zoo")
    runs = zoo_report.runs_table(cells, design)
    assert_same_table(pd.read_csv(DATA / "tables" / "zoo_runs.csv"), runs, "zoo_runs")
    summary = zoo_report.summary_table(runs, design)
    assert_same_table(pd.read_csv(DATA / "tables" / "zoo_summary.csv"), summary, "zoo_summary")
    comparison = zoo_report.comparison_table(runs)
    assert_same_table(pd.read_csv(DATA / "tables" / "zoo_comparison.csv"), comparison, "zoo_comparison")
    time = time_table(STUDY, DATA / "zoo")
    assert_same_table(pd.read_csv(DATA / "tables" / "zoo_time.csv"), time, "zoo_time")
    assert list(comparison.cell) == ["X-fetchreach-tqc-oymb"] and comparison.runs.iloc[0] == 5
    for r in runs.itertuples():  # by hand: the first evaluation at 90% or more, the last one
        frame = cells[r.cell]
        evals = frame[(frame.phase == "eval") & (frame.run == r.run) & (frame.variant == r.variant)]
        reached = evals[evals.eval_success >= 0.9].timesteps
        assert r.steps_to_90pct == (reached.min() if len(reached) else r.steps_to_90pct)
        assert np.isnan(r.steps_to_90pct) == (len(reached) == 0)
        assert r.final_eval_return == evals.sort_values("timesteps").eval_return.iloc[-1]
    assert_report_shows(("zoo_summary", "zoo_comparison", "zoo_runs"), ("zoo_evaluations",))
