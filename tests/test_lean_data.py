"""Committed cells as Parquet (oymb.experiments.migrate): the records decode to the tables they
held as CSV, every converted cell to the content hash its JSON records, no analysis reads a column
the lean studies left out, and the committed data stays within its budget."""

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from oymb.experiments import migrate
from oymb.experiments.result_files import (
    ResultError,
    read_diagnostics,
    read_verified_csv,
    table_sha256,
    write_result,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data"

RECORD_SHA256 = {
    "confirm": "68108409f45547ccb94a14157bd953a2c05878c461c680a1c8b1d6eaf363e09c",
    "confirm-2": "0efaebecf43c5de06db8e1abd8449168bc355780e9ff19b2028904300f9040e5",
}
"""``migrate.folder_sha256`` of each record, computed from its gzipped CSV files (read by
``pd.read_csv``) before they were converted: the records are never retrained, so their tables
never change."""


@pytest.mark.parametrize("record", sorted(RECORD_SHA256))
def test_the_records_decode_to_the_tables_they_held_as_csv(record):
    assert migrate.folder_sha256(DATA / record) == RECORD_SHA256[record]
    for _, meta in migrate.cells(DATA):
        if meta.parent.parent.name == record:
            assert not json.loads(meta.read_text()).get("migrated", {}).get("left_out"), meta


def test_every_converted_cell_decodes_to_the_table_hash_its_json_records():
    converted = 0
    for csv, meta in migrate.cells(DATA):
        saved = json.loads(meta.read_text())
        if "parquet_sha256" not in saved:
            assert csv.exists(), meta  # not converted: still the CSV its JSON names
            continue
        converted += 1
        assert not csv.exists(), meta
        assert table_sha256(read_verified_csv(csv, meta)) == saved["table_sha256"]["rows"], meta
        side = read_diagnostics(csv, meta)
        assert (side is None) == ("diagnostics" not in saved["table_sha256"]), meta
        if side is not None:
            assert table_sha256(side) == saved["table_sha256"]["diagnostics"], meta
    assert converted > 100


def test_no_analysis_reads_a_column_the_lean_studies_left_out():
    # oymb/analysis/diagnostics.py and the Figure 1 notebook trace a trainer of their own and read
    # no committed cell
    sources = [p for p in sorted((ROOT / "oymb" / "analysis").glob("*.py")) if p.name != "diagnostics.py"]
    sources += [p for p in sorted((ROOT / "notebooks").glob("*.ipynb")) if p.name != "figure1.ipynb"]
    for column in (c for columns in migrate.UNREAD.values() for c in columns):
        used = re.compile(rf"""["']{column}["']|\.{column}\b|\\"{column}\\\"""")
        assert not [p.name for p in sources if used.search(p.read_text())], column


def test_the_committed_data_stays_small():
    def committed(path: Path) -> bool:  # every study's data/<folder>/jobs/ cache is git-ignored
        return path.is_file() and path.relative_to(DATA).parts[1:2] != ("jobs",)

    size = sum(p.stat().st_size for p in DATA.rglob("*") if committed(p))
    # docs/design.md, "Committed data": the records as they were made, the other studies' cells
    # with the columns their tables read, all as Parquet (38.5 MiB); a study of N runs of 1,000
    # lockstep episodes adds about N x 14 KiB
    assert size <= 40 * 2**20


@pytest.fixture
def results(tmp_path):
    """A record and a lean study of one cell each, written as training writes them (gzipped CSV),
    with a notebook job's record of having read them; the frames as written."""
    rows = pd.DataFrame({"task": ["t"] * 4, "variant": ["her", "her", "oymb", "oymb"], "run": [0, 1, 0, 1],
                         "episode": 0, "success": [True, False, True, True],
                         "lam": [np.nan, np.nan, 0.25, 1 / 3], "loss": [0.5, -0.0, 1e-300, 3.25]})
    side = pd.DataFrame({"variant": ["her", "oymb"], "run": [0, 0], "q_start": [0.1, np.nan],
                         "td_rest": [1.0, 2.0]})
    data = tmp_path / "data"
    inputs = {}
    for study in ("confirm", "lean"):
        csv = data / study / "c" / "c.csv.gz"
        csv.parent.mkdir(parents=True)
        write_result(csv, csv.with_name("c.json"), rows, {"config": {"runs": 2}}, side)
        for path in (csv, csv.with_name("c.json"), csv.with_name("c.diagnostics.csv.gz")):
            inputs[str(path)] = migrate.sha256_bytes(path.read_bytes())
    (data / ".make").mkdir()
    (data / ".make" / "nb.json").write_text(json.dumps({"inputs": inputs, "outputs": {}, "parameters": []}))
    expected = {"rows": pd.read_csv(data / "confirm" / "c" / "c.csv.gz"),
                "diagnostics": pd.read_csv(data / "confirm" / "c" / "c.diagnostics.csv.gz")}
    return data, expected


def test_a_record_converts_losslessly_and_a_lean_study_keeps_the_columns_read(results):
    data, expected = results
    before = json.loads((data / ".make" / "nb.json").read_text())["inputs"]
    migrate.migrate(data, records=("confirm",), say=lambda _: None)
    for study in ("confirm", "lean"):
        csv, meta = data / study / "c" / "c.csv.gz", data / study / "c" / "c.json"
        assert not csv.exists() and not csv.with_name("c.diagnostics.csv.gz").exists()
        assert csv.with_name("c.parquet").exists() and csv.with_name("c.diagnostics.parquet").exists()
        rows, side = read_verified_csv(csv, meta), read_diagnostics(csv, meta)
        if study == "lean":
            rows, side = pd.concat([rows, expected["rows"][["loss"]]], axis=1), side.assign(
                td_rest=expected["diagnostics"].td_rest)
        assert migrate.same_frames(expected["rows"], rows) is None
        assert migrate.same_frames(expected["diagnostics"], side) is None
    record = read_verified_csv(data / "confirm" / "c" / "c.csv.gz", data / "confirm" / "c" / "c.json")
    assert np.signbit(record.loss[1])  # -0.0 kept, not 0.0
    saved = json.loads((data / "lean" / "c" / "c.json").read_text())
    assert saved["migrated"]["left_out"] == {"rows": ["loss"], "diagnostics": ["td_rest"]}
    assert saved["config"] == {"runs": 2} and "csv_sha256" not in saved
    # the notebook job's record names the cells' JSONs as they are now, and no CSV
    inputs = json.loads((data / ".make" / "nb.json").read_text())["inputs"]
    assert sorted(inputs) == [str(data / s / "c" / "c.json") for s in ("confirm", "lean")]
    assert all(inputs[p] == migrate.sha256_bytes(Path(p).read_bytes()) for p in inputs)
    assert migrate.migrate(data, records=("confirm",), say=lambda _: None) == {}  # nothing more to do
    # a record made later from the CSV files (a notebook rendered at an older commit) is mended
    (data / ".make" / "nb.json").write_text(json.dumps({"inputs": before, "outputs": {}, "parameters": []}))
    migrate.migrate(data, records=("confirm",), say=lambda _: None)
    assert json.loads((data / ".make" / "nb.json").read_text())["inputs"] == inputs


def test_a_damaged_cell_is_refused_and_left_as_it_was(results):
    data, _ = results
    csv = data / "lean" / "c" / "c.csv.gz"
    csv.write_bytes(csv.read_bytes() + b"\0")
    with pytest.raises(migrate.MigrationError, match=r"^lean/c: .*c\.csv\.gz does not match the SHA-256"):
        migrate.migrate(data, records=("confirm",), say=lambda _: None)
    assert csv.exists() and not csv.with_name("c.parquet").exists()


def test_a_converted_cell_whose_parquet_is_edited_or_missing_is_refused(results):
    data, _ = results
    migrate.migrate(data, say=lambda _: None)
    csv, meta = data / "confirm" / "c" / "c.csv.gz", data / "confirm" / "c" / "c.json"
    parquet = csv.with_name("c.diagnostics.parquet")
    shutil.copy(csv.with_name("c.parquet"), parquet)
    with pytest.raises(ResultError, match=r"c\.diagnostics\.parquet is missing or does not match") as error:
        read_verified_csv(csv, meta)
    assert "\n" not in str(error.value)
    csv.with_name("c.parquet").unlink()
    with pytest.raises(ResultError, match=r"cannot verify .*c\.parquet"):
        read_verified_csv(csv, meta)


def test_a_folder_that_is_not_there_is_a_one_line_error(tmp_path):
    with pytest.raises(migrate.MigrationError, match="nowhere' is not a folder of results"):
        migrate.migrate(tmp_path / "nowhere")
    assert migrate.main([str(tmp_path / "nowhere")]) == 1
