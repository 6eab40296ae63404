"""What the tests of committed data share: a committed table against the one the code computes
from its sources, REPORT.md showing committed tables and figures as they are, and a study file
fixed in git before its data."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pandas as pd

from oymb.experiments.studies import split_header

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"


def committed_table(prefix: str, stem: str) -> pd.DataFrame:
    """data/tables/<prefix>_<stem>.csv, as the notebooks wrote it."""
    return pd.read_csv(DATA / "tables" / f"{prefix}_{stem}.csv")


def assert_same_table(committed: pd.DataFrame, recomputed: pd.DataFrame, name: str) -> None:
    """Same columns and rows; numbers to the 10 significant digits the CSVs keep, the rest exactly."""
    assert list(committed.columns) == list(recomputed.columns), name
    assert len(committed) == len(recomputed), name
    for column in committed.columns:
        if pd.api.types.is_numeric_dtype(committed[column]):
            np.testing.assert_allclose(committed[column], recomputed[column].astype(float), rtol=1e-8,
                                       equal_nan=True, err_msg=f"{name}.{column}")
        else:  # variants, claims, families, verdicts
            assert list(committed[column]) == list(recomputed[column]), (name, column)


def assert_report_shows(tables: tuple[str, ...], figures: tuple[str, ...] = ()) -> None:
    """REPORT.md or a study's page (docs/studies/, written by ``oymb.analysis.pages``) holds each
    data/tables/<name>.md verbatim and links each data/figures/<name>.png, which exists."""
    pages = sorted((ROOT / "docs" / "studies").glob("*.md"))
    shown = "\n".join(p.read_text() for p in [ROOT / "REPORT.md", *pages])
    for name in tables:
        assert (DATA / "tables" / f"{name}.md").read_text().strip() in shown, \
            f"neither REPORT.md nor a study page shows data/tables/{name}.md as it is"
    for name in figures:
        assert f"data/figures/{name}.png)" in shown and (DATA / "figures" / f"{name}.png").exists(), name


def git(*args: str) -> str:
    return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True, check=True).stdout.strip()


def registered_at(commit: str, study: str) -> bytes:
    """The study as registered in ``study``'s file at ``commit``: its bytes without the ``[study]``
    header (``oymb.experiments.studies.split_header``)."""
    text = subprocess.run(["git", "show", f"{commit}:{study}"], cwd=ROOT, capture_output=True,
                          check=True).stdout.decode()
    return split_header(text)[1].encode()


def assert_fixed_before_its_data(study: str, folder: str, also: tuple[str, ...] = ()) -> None:
    """The study file ``study`` was added in one commit and what it registered never changed after
    it (a commit since may have added or changed its header alone, and the file now holds the same
    study), and that commit is an ancestor of, and not among, the commits of ``data/<folder>``, of
    the commit its first cell ran at and of ``also``."""
    added = git("log", "--diff-filter=A", "--format=%H", "--", study).splitlines()
    assert len(added) == 1
    fixed = added[0]
    registered = registered_at(fixed, study)
    for later in git("log", "--format=%H", f"{fixed}..HEAD", "--", study).splitlines():
        assert registered_at(later, study) == registered, f"{study} changed what it registered at {later}"
    now = split_header((ROOT / study).read_text())[1].encode()
    assert now == registered, f"{study} changed what it registered"
    ran_at = json.loads(next((DATA / folder).glob("*/*.json")).read_text())["provenance"]["git_commit"]
    data_commits = git("log", "--format=%H", "--", f"data/{folder}").splitlines()
    assert data_commits and fixed not in data_commits
    for commit in [ran_at, *also, *data_commits]:  # each descends from the study file's commit
        subprocess.run(["git", "merge-base", "--is-ancestor", fixed, commit], cwd=ROOT, check=True)
