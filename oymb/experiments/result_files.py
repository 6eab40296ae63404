"""Result files: atomic writes, and results whose JSON records the SHA-256 of their files.

Training writes a result's rows as ``<name>.csv.gz`` (and its diagnostics as
``<name>.diagnostics.csv.gz``); committed cells are kept as Parquet, ``<name>.parquet`` and
``<name>.diagnostics.parquet``, converted by ``oymb.experiments.migrate``. The readers here take
either, by what the JSON records: ``parquet_sha256`` (and ``diagnostics_parquet_sha256``) for
Parquet, ``csv_sha256`` (and ``diagnostics_sha256``) for CSV, so a caller names a result by its
``.csv.gz`` path whatever it is stored as.
"""

from __future__ import annotations

import gzip
import hashlib
import io
import json
import os
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

UMASK = os.umask(0)
os.umask(UMASK)


class ResultError(Exception):
    """A result or checkpoint file that cannot be written or trusted; the message says which."""


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that ``path`` is either absent, the old file, or complete.

    A failed write (a full disk, an I/O error, no permission) raises ``ResultError`` naming
    the path and leaves the old file as it was.
    """
    path = Path(path)
    tmp = None
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        os.chmod(tmp, 0o666 & ~UMASK)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except OSError as e:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise ResultError(f"could not write {path}: {e.strerror or e}") from None
    except BaseException:
        if tmp is not None:
            Path(tmp).unlink(missing_ok=True)
        raise


def atomic_write_text(path: Path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def csv_bytes(frame: pd.DataFrame) -> bytes:
    """A tidy CSV, floats in a fixed format so equal results give equal bytes."""
    return frame.to_csv(index=False, float_format="%.10g", lineterminator="\n").encode()


def write_csv(path: Path, frame: pd.DataFrame) -> str:
    """Write ``frame`` as a CSV atomically; returns the file's SHA-256."""
    data = csv_bytes(frame)
    atomic_write_bytes(path, data)
    return sha256_bytes(data)


def write_json(path: Path, payload: dict) -> None:
    atomic_write_text(path, json.dumps(payload, indent=2, sort_keys=True, default=str) + "\n")


def _stem(csv: Path) -> str:
    return Path(csv).name.removesuffix(".gz").removesuffix(".csv")


def diagnostics_path(csv: Path) -> Path:
    """Where the diagnostics of the results ``csv`` go: ``<name>.diagnostics.csv.gz`` beside it."""
    return Path(csv).with_name(_stem(csv) + ".diagnostics.csv.gz")


def parquet_path(csv: Path) -> Path:
    """The Parquet file that holds the rows of the results ``csv`` once converted: ``<name>.parquet``."""
    return Path(csv).with_name(_stem(csv) + ".parquet")


def diagnostics_parquet_path(csv: Path) -> Path:
    """The Parquet file of the diagnostics of the results ``csv``: ``<name>.diagnostics.parquet``."""
    return Path(csv).with_name(_stem(csv) + ".diagnostics.parquet")


PARQUET_OPTIONS = {"compression": "brotli", "compression_level": 11}
"""Brotli at its highest level: on the committed cells (docs/design.md, "Committed data") it
wrote 27.2 MiB where zstd at level 19 wrote 29.2 and at 22 29.1; the cells are written once
and read often, and brotli reads fast. Dictionary encoding only for text: numbers compressed
better without it."""


def parquet_bytes(frame: pd.DataFrame) -> bytes:
    """``frame`` (no index) as Parquet; the same frame and pyarrow version give the same bytes."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.Table.from_pandas(frame.reset_index(drop=True), preserve_index=False)
    text = [c for c in frame.columns if frame[c].dtype.kind not in "biufc"]
    out = io.BytesIO()
    pq.write_table(table, out, use_dictionary=text, **PARQUET_OPTIONS)
    return out.getvalue()


def read_parquet(source: Path | bytes) -> pd.DataFrame:
    """A frame written by ``parquet_bytes``, with the dtypes ``pd.read_csv`` gives its CSV."""
    return pd.read_parquet(io.BytesIO(source) if isinstance(source, bytes) else Path(source))


def table_sha256(frame: pd.DataFrame) -> str:
    """The SHA-256 of a table's content, whatever file holds it: its columns and dtypes in order,
    its length, and each column's values (numbers by their bytes, every NaN as one, text as JSON),
    so two frames have the same hash exactly when they are equal value for value."""
    digest = hashlib.sha256(json.dumps([[str(c), str(t)] for c, t in frame.dtypes.items()]).encode())
    digest.update(len(frame).to_bytes(8, "little"))
    for column in frame.columns:
        values = frame[column].to_numpy()
        if values.dtype.kind in "biuf":
            if values.dtype.kind == "f":
                values = np.where(np.isnan(values), np.nan, values)
            digest.update(np.ascontiguousarray(values).tobytes())
        else:
            digest.update(json.dumps([None if pd.isna(v) else str(v) for v in values]).encode())
    return digest.hexdigest()


def _encoded(csv: Path, frame: pd.DataFrame | bytes) -> bytes:
    data = frame if isinstance(frame, bytes) else csv_bytes(frame)
    return gzip.compress(data, compresslevel=9, mtime=0) if Path(csv).suffix == ".gz" else data


def write_result(csv: Path, meta: Path, frame: pd.DataFrame | bytes, payload: dict,
                 diagnostics: pd.DataFrame | bytes | None = None) -> None:
    """The CSV (a frame, or CSV bytes), its diagnostics if any (``diagnostics_path``), then its
    JSON (``payload`` plus the files' SHA-256). If the JSON cannot be written the new CSV is
    removed again, so no CSV is left without it.

    A ``csv`` ending in ``.gz`` is gzip-compressed, with no timestamp so equal rows give equal
    bytes; pandas reads it as it is.
    """
    extra = {}
    if diagnostics is not None:
        side = _encoded(diagnostics_path(csv), diagnostics)
        atomic_write_bytes(diagnostics_path(csv), side)
        extra["diagnostics_sha256"] = sha256_bytes(side)
    data = _encoded(csv, frame)
    atomic_write_bytes(csv, data)
    try:
        write_json(meta, {**payload, **extra, "csv_sha256": sha256_bytes(data)})
    except ResultError:
        csv.unlink(missing_ok=True)
        raise


def _saved(csv: Path, meta: Path) -> dict:
    try:
        saved = json.loads(Path(meta).read_text())
    except (OSError, ValueError) as e:
        raise ResultError(f"cannot verify {csv} against {meta}: {e}") from None
    if not isinstance(saved, dict):
        raise ResultError(f"cannot verify {csv} against {meta}: it holds no JSON object")
    return saved


def verified_csv(csv: Path, meta: Path) -> Path:
    """The file holding the rows of the results ``csv`` (``csv`` itself, or its Parquet file where
    ``meta`` records one) if it, and its diagnostics if ``meta`` records any, are what ``meta``
    says was written; else ``ResultError``."""
    saved = _saved(csv, meta)
    parquet = "parquet_sha256" in saved
    path = parquet_path(csv) if parquet else Path(csv)
    try:
        expected = saved["parquet_sha256" if parquet else "csv_sha256"]
        data = path.read_bytes()
    except (OSError, KeyError, TypeError) as e:
        raise ResultError(f"cannot verify {path} against {meta}: {e}") from None
    if sha256_bytes(data) != expected:
        raise ResultError(
            f"{path} does not match the SHA-256 recorded in {meta} (edited or damaged); "
            "restore it or train it again"
        )
    _verified_diagnostics(csv, meta, saved)
    return path


def verified_diagnostics(csv: Path, meta: Path, expected: str | None) -> Path | None:
    """The CSV diagnostics file of the results ``csv`` if it has the SHA-256 ``expected`` (what
    ``meta`` records), None when there is none to expect; else ``ResultError``."""
    return _checked(diagnostics_path(csv), meta, expected)


def _checked(path: Path, meta: Path, expected: str | None) -> Path | None:
    if expected is None:
        return None
    if not path.exists() or sha256_bytes(path.read_bytes()) != expected:
        raise ResultError(f"{path} is missing or does not match the SHA-256 recorded in {meta} "
                          "(edited or damaged); restore it or train it again")
    return path


def _verified_diagnostics(csv: Path, meta: Path, saved: dict) -> Path | None:
    if "diagnostics_parquet_sha256" in saved:
        return _checked(diagnostics_parquet_path(csv), meta, saved["diagnostics_parquet_sha256"])
    return verified_diagnostics(csv, meta, saved.get("diagnostics_sha256"))


def read_table(path: Path) -> pd.DataFrame:
    """A results or diagnostics file, Parquet or (gzipped) CSV, by its name."""
    return read_parquet(path) if Path(path).suffix == ".parquet" else pd.read_csv(path)


def read_verified_csv(csv: Path, meta: Path) -> pd.DataFrame:
    """The rows of the results ``csv`` (from its CSV or its Parquet file, ``verified_csv``) after
    checking them against ``meta``'s SHA-256."""
    return read_table(verified_csv(csv, meta))


def read_diagnostics(csv: Path, meta: Path) -> pd.DataFrame | None:
    """The diagnostics of the results ``csv`` (None if they have none), checked against ``meta``."""
    path = _verified_diagnostics(csv, meta, _saved(csv, meta))
    return None if path is None else read_table(path)
