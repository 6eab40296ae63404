"""The committed zoo studies (data/zoo from studies/zoo.toml, the reproduction; data/zoo-compare,
OYMB against HER on 10 fresh seeds; data/zoo-umaze, the same on PointMaze_UMaze; the pilots for a
second task, HER alone): every cell at its runs, seeds and budget from one clean commit, its tables
recomputed from the cells, and REPORT showing them."""

import json

import numpy as np
import pytest
from committed_helpers import DATA, ROOT, assert_report_shows, assert_same_table, committed_table

from oymb.analysis import zoo_report
from oymb.analysis.study_report import load_cells, time_table
from oymb.experiments.result_files import read_verified_csv
from oymb.experiments.study import cell_paths, finished, load_study

STUDIES = {  # study file: its folder in data/, its tables' prefix, the tables REPORT shows
    "zoo": ("zoo", "zoo", ("summary", "comparison", "runs")),
    "zoo-compare": ("zoo-compare", "zoo_compare", ("summary", "comparison")),
    "zoo-umaze": ("zoo-umaze", "zoo_umaze", ("summary", "comparison", "runs")),
    "zoo-maze-pilot": ("zoo-maze-pilot", "zoo_maze_pilot", ("runs",)),
    "zoo-task-pilot": ("zoo-task-pilot", "zoo_task_pilot", ("runs",)),
    "zoo-continuing-pilot": ("zoo-continuing-pilot", "zoo_continuing_pilot", ("runs",)),
}


@pytest.mark.parametrize("study", STUDIES)
def test_every_zoo_cell_is_committed_at_its_runs_seeds_and_budget_from_one_clean_commit(study):
    folder, _, _ = STUDIES[study]
    commits = set()
    for cell in load_study(ROOT / "studies" / f"{study}.toml"):
        csv, meta = cell_paths(DATA / folder, cell)
        assert finished(csv, meta, cell.config), cell.name  # its config and today's zoo runner
        frame = read_verified_csv(csv, meta)  # its CSV or Parquet file, as its JSON says
        train = frame[frame.phase == "train"]
        assert sorted(train.seed.unique()) == [cell.config.seed + i for i in range(cell.config.runs)]
        assert set(frame.variant) == set(cell.config.variants)
        budget = cell.config.timesteps or 20_000  # 0: the FetchReach entry's n_timesteps
        for _, steps in train.groupby(["variant", "run"]).timesteps:  # whole episodes, to the budget
            lengths = steps.sort_values().diff().fillna(steps.min())  # each episode's steps
            assert steps.max() <= budget and budget - steps.max() < lengths.max()
        evals = frame[frame.phase == "eval"].groupby(["variant", "run"]).timesteps
        assert (evals.size() == budget // cell.config.eval_freq).all() and (evals.max() == budget).all()
        commit = json.loads(meta.read_text())["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")
        commits.add(commit)
    assert len(commits) == 1


@pytest.mark.parametrize("study", STUDIES)
def test_the_zoo_tables_agree_with_the_cells_and_report_shows_them(study):
    folder, prefix, shown = STUDIES[study]
    path = ROOT / "studies" / f"{study}.toml"
    design = load_study(path)
    cells = load_cells(path, DATA / folder)
    runs = zoo_report.runs_table(cells, design)
    recomputed = {"runs": runs, "summary": zoo_report.summary_table(runs, design),
                  "comparison": zoo_report.comparison_table(runs), "time": time_table(path, DATA / folder)}
    for stem, table in recomputed.items():
        if len(table):
            assert_same_table(committed_table(prefix, stem), table, f"{prefix}_{stem}")
        else:  # HER alone (the pilot): no comparison, and none left from before
            assert not (DATA / "tables" / f"{prefix}_{stem}.csv").exists()
    paired = [cell for cell in design if "oymb" in cell.config.variants]
    assert list(recomputed["comparison"].get("cell", [])) == [cell.name for cell in paired]
    assert list(recomputed["comparison"].get("runs", [])) == [cell.config.runs for cell in paired]
    for r in runs.itertuples():  # by hand: the first evaluation at 90% or more, the last one
        frame = cells[r.cell]
        evals = frame[(frame.phase == "eval") & (frame.run == r.run) & (frame.variant == r.variant)]
        reached = evals[evals.eval_success >= 0.9].timesteps
        assert np.isnan(r.steps_to_90pct) == (len(reached) == 0)
        assert len(reached) == 0 or r.steps_to_90pct == reached.min()
        assert r.final_eval_return == evals.sort_values("timesteps").eval_return.iloc[-1]
    assert_report_shows(tuple(f"{prefix}_{stem}" for stem in shown), (f"{prefix}_evaluations",))
