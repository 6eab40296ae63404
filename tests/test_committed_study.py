"""The committed exploratory studies: data/study (studies/beyond.toml) and data/fidelity
(studies/fidelity.toml), every cell at its runs and episodes from one clean commit, and the
tables the report shows recomputed from them."""

import json
from typing import NamedTuple

import pandas as pd
import pytest
from committed_helpers import DATA, ROOT, assert_report_shows, assert_same_table

from oymb.analysis.study_report import load_cells, study_tables
from oymb.experiments.result_files import read_verified_csv
from oymb.experiments.study import cell_paths, finished, load_study


class Committed(NamedTuple):
    file: str  # under studies/
    folder: str  # under data/
    tables: tuple[str, ...]  # what REPORT shows, after the study's prefix
    figures: tuple[str, ...]


STUDIES = {  # by the prefix of its tables and figures
    "study": Committed("beyond.toml", "study", ("verdicts", "epsilon_horizon", "lambda", "future"),
                       ("forest", "lambda", "epsilon_horizon", "future", "lunarlander_definitions")),
    "fidelity": Committed("fidelity.toml", "fidelity", ("verdicts",), ("forest", "lunarlander_definitions")),
}


@pytest.mark.parametrize("prefix", STUDIES)
def test_every_cell_is_committed_at_its_runs_and_episodes_from_one_clean_commit(prefix):
    study = STUDIES[prefix]
    commits = set()
    for cell in load_study(ROOT / "studies" / study.file):
        csv, meta = cell_paths(DATA / study.folder, cell)
        assert finished(csv, meta, cell.config)  # its config and today's training code
        frame = read_verified_csv(csv, meta)  # its CSV or Parquet file, as its JSON says
        counts = frame.groupby(["variant", "run"]).episode.nunique()
        assert set(counts.index.get_level_values(0)) == set(cell.config.variants)
        assert len(counts) == len(cell.config.variants) * cell.config.runs
        assert (counts == cell.config.episodes).all()
        commit = json.loads(meta.read_text())["provenance"]["git_commit"]
        assert len(commit) == 40 and not commit.endswith("-dirty")
        commits.add(commit)
    assert len(commits) == 1


@pytest.mark.parametrize("prefix", STUDIES)
def test_study_tables_agree_with_the_committed_cells(prefix):
    study = STUDIES[prefix]
    cells = load_cells(ROOT / "studies" / study.file, DATA / study.folder)
    for stem, recomputed in study_tables(cells).items():
        path = DATA / "tables" / f"{stem.replace('study', prefix, 1)}.csv"
        if recomputed.empty:  # a study without that group of cells (fidelity has only A cells)
            assert not path.read_text().strip(), stem
            continue
        assert_same_table(pd.read_csv(path), recomputed, stem)


@pytest.mark.parametrize("prefix", STUDIES)
def test_report_shows_the_study_tables_verbatim_and_its_figures(prefix):
    study = STUDIES[prefix]
    assert_report_shows(tuple(f"{prefix}_{stem}" for stem in study.tables),
                        tuple(f"{prefix}_{figure}" for figure in study.figures))
