"""Result files: atomic writes, and results whose JSON records the SHA-256 of their CSV."""

from __future__ import annotations

import gzip
import hashlib
import json
import os
import tempfile
from pathlib import Path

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


def diagnostics_path(csv: Path) -> Path:
    """Where the diagnostics of the results ``csv`` go: ``<name>.diagnostics.csv.gz`` beside it."""
    csv = Path(csv)
    return csv.with_name(csv.name.removesuffix(".gz").removesuffix(".csv") + ".diagnostics.csv.gz")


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


def verified_csv(csv: Path, meta: Path) -> Path:
    """``csv`` if it, and its diagnostics if its JSON ``meta`` records any, are what ``meta`` says
    was written; else ``ResultError``."""
    try:
        saved = json.loads(Path(meta).read_text())
        expected = saved["csv_sha256"]
        data = Path(csv).read_bytes()
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ResultError(f"cannot verify {csv} against {meta}: {e}") from None
    if sha256_bytes(data) != expected:
        raise ResultError(
            f"{csv} does not match the SHA-256 recorded in {meta} (edited or damaged); "
            "restore it or train it again"
        )
    verified_diagnostics(csv, meta, saved.get("diagnostics_sha256"))
    return Path(csv)


def verified_diagnostics(csv: Path, meta: Path, expected: str | None) -> Path | None:
    """The diagnostics file of the results ``csv`` if it has the SHA-256 ``expected`` (what
    ``meta`` records), None when there is none to expect; else ``ResultError``."""
    if expected is None:
        return None
    path = diagnostics_path(csv)
    if not path.exists() or sha256_bytes(path.read_bytes()) != expected:
        raise ResultError(f"{path} is missing or does not match the SHA-256 recorded in {meta} "
                          "(edited or damaged); restore it or train it again")
    return path


def read_verified_csv(csv: Path, meta: Path) -> pd.DataFrame:
    """The results in ``csv`` after checking them against ``meta``'s SHA-256."""
    return pd.read_csv(verified_csv(csv, meta))


def read_diagnostics(csv: Path, meta: Path) -> pd.DataFrame | None:
    """The diagnostics of the results ``csv`` (None if they have none), checked against ``meta``."""
    path = verified_diagnostics(csv, meta, json.loads(Path(meta).read_text()).get("diagnostics_sha256"))
    return None if path is None else pd.read_csv(path)
