"""The committed study in data/study: every cell of studies/beyond.toml at its runs and
episodes from one clean commit, and the tables the report shows recomputed from it."""

import json
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.analysis.study_report import load_cells, study_tables
from oymb.experiments.study import cell_paths, finished, load_study

ROOT = Path(__file__).resolve().parents[1]
STUDY, DATA = ROOT / "studies" / "beyond.toml", ROOT / "data"


def test_every_cell_is_committed_at_its_runs_and_episodes_from_one_clean_commit():
    commits = set()
    for cell in load_study(STUDY):
        csv, meta = cell_paths(DATA / "study", cell)
        assert finished(csv, meta, cell.config)  # its config and today's training code
        frame = pd.read_csv(csv)
        counts = frame.groupby(["variant", "run"]).episode.nunique()
        assert set(counts.index.get_level_values(0)) == set(cell.config.variants)
        assert len(counts) == len(cell.config.variants) * cell.config.runs
        assert (counts == cell.config.episodes).all()
        commit = json.loads(meta.read_text())["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")
        commits.add(commit)
    assert len(commits) == 1


def test_study_tables_agree_with_the_committed_cells():
    for stem, recomputed in study_tables(load_cells(STUDY, DATA / "study")).items():
        committed = pd.read_csv(DATA / "tables" / f"{stem}.csv")
        assert list(committed.columns) == list(recomputed.columns), stem
        for column in committed.columns:
            if pd.api.types.is_numeric_dtype(committed[column]):
                np.testing.assert_allclose(committed[column], recomputed[column], rtol=1e-8, equal_nan=True)
            else:
                assert list(committed[column]) == list(recomputed[column]), (stem, column)


def test_report_shows_the_study_tables_verbatim_and_its_figures():
    report = (ROOT / "REPORT.md").read_text()
    for stem in ("study_verdicts", "study_epsilon_horizon", "study_lambda", "study_future", "study_time"):
        assert (DATA / "tables" / f"{stem}.md").read_text().strip() in report, stem
    for figure in ("study_forest", "study_lambda", "study_epsilon_horizon", "study_future",
                   "study_lunarlander_definitions"):
        assert f"(data/figures/{figure}.png)" in report and (DATA / "figures" / f"{figure}.png").exists()


def test_the_committed_study_stays_small():
    jobs = DATA / "study" / "jobs"  # the study's cache of finished jobs, never committed
    size = sum(p.stat().st_size for p in DATA.rglob("*") if p.is_file() and jobs not in p.parents)
    assert size < 30 * 2**20
