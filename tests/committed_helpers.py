"""What the tests of committed data share: a committed table against the one the code computes
from its sources, and REPORT.md showing committed tables and figures as they are."""

from pathlib import Path

import numpy as np
import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"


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
    """REPORT.md holds each data/tables/<name>.md verbatim and links each data/figures/<name>.png,
    which exists."""
    report = (ROOT / "REPORT.md").read_text()
    for name in tables:
        assert (DATA / "tables" / f"{name}.md").read_text().strip() in report, \
            f"REPORT.md does not show data/tables/{name}.md as it is"
    for name in figures:
        assert f"(data/figures/{name}.png)" in report and (DATA / "figures" / f"{name}.png").exists(), name
