"""The committed paper-scale results in data/ agree with what the code computes from them."""

import json

import pandas as pd
from committed_helpers import DATA, assert_report_shows, assert_same_table

from oymb.analysis.report import load_results, results_table
from oymb.envs.tasks import PAPER_TASKS, TASKS


def test_every_task_is_committed_at_paper_scale_with_provenance():
    commits = set()
    for name in PAPER_TASKS:
        task = TASKS[name]
        frame = pd.read_csv(DATA / "results" / f"{name}.csv.gz")
        meta = json.loads((DATA / "results" / f"{name}.json").read_text())
        assert meta["config"]["runs"] == task.runs and meta["config"]["episodes"] == task.episodes
        counts = frame.groupby(["variant", "run"]).episode.nunique()
        assert set(counts.index.get_level_values(0)) == {"her", "oymb"}
        assert len(counts) == 2 * task.runs and (counts == task.episodes).all()
        commit = meta["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")  # made from a clean commit
        commits.add(commit)
    assert len(commits) == 1  # one reproduction, one code version


def test_results_table_agrees_with_the_results_csvs():
    committed = pd.read_csv(DATA / "tables" / "results.csv")
    recomputed = results_table(load_results(DATA / "results"))
    assert list(committed.task) == list(recomputed.task)
    assert_same_table(committed, recomputed, "results")


def test_report_shows_the_committed_tables_verbatim():
    assert_report_shows(("results", "table2_hyperparameters", "table1_lidar", "sb3_bitflip"))
