"""Convert committed study cells from gzipped CSV to Parquet, checked value for value.

    python -m oymb.experiments.migrate ROOT [--record FOLDER ...] [--dry-run]

For every cell ``ROOT/<study>/<cell>/<cell>.json`` whose rows are still ``<cell>.csv.gz`` (and
diagnostics ``<cell>.diagnostics.csv.gz``), it writes ``<cell>.parquet`` (and
``<cell>.diagnostics.parquet``), then the JSON: the new files' SHA-256 (``parquet_sha256``,
``diagnostics_parquet_sha256``), each table's content hash (``table_sha256``,
``result_files.table_sha256``) and ``migrated``: the CSV files' SHA-256, the columns left out and
the commit that converted them. Only then are the CSV files removed, and only after the tables
read back through ``result_files`` from the new files are equal, column for column, dtype for
dtype and value for value (NaN positions and float bits included), to those the CSV reader gave.

The registered records (every confirmatory study's record folder, ``recorded_folders``, and
any ``--record``) are converted losslessly. Every other
study keeps the columns that the analyses read: ``UNREAD`` names those no table or figure reads
(``tests/test_migrate.py`` checks that none of oymb/analysis/ or notebooks/ reads them).

A file that a notebook job records as its output (``ROOT/.make/<job>.json``: the paper-scale
``results/`` and the SB3 notebook's cells) is left as it is, or that job would run again. The
notebook jobs' records of what they read are rewritten to the converted files: an input that was
a converted CSV is dropped (its cell's JSON, which hashes the new files, stays an input) and a
converted cell's JSON gets its new SHA-256, each only where the record held the file as it was
before the conversion, so a job that was current stays current and a stale one stays stale; this
is done for every converted cell on every run, so a record made later from the CSV files (a
notebook rendered at an older commit) is mended too. Running it again converts nothing more; a
run stopped half way is finished by the next.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import pandas as pd

from oymb.experiments.provenance import git_commit
from oymb.experiments.result_files import (
    ResultError,
    atomic_write_bytes,
    atomic_write_text,
    diagnostics_parquet_path,
    diagnostics_path,
    parquet_bytes,
    parquet_path,
    read_diagnostics,
    read_parquet,
    read_verified_csv,
    sha256_bytes,
    table_sha256,
    write_json,
)
from oymb.experiments.studies import study_headers

RECORDS = ("confirm", "confirm-2")
"""The registered records (studies/confirm.toml, studies/confirm-2.toml, read with ``--record``):
never retrained, so converted only losslessly; with them, every confirmatory study's record
folder (``recorded_folders``)."""
UNREAD = {
    "rows": ("loss",),
    "diagnostics": ("distinct_share", "real_reuse_max", "relabelled_reuse_max", "real_pool",
                    "relabelled_pool", "memory_size", "valid", "td_real", "td_relabelled", "td_rest"),
}
"""Columns no table or figure reads, left out of the cells of studies that are not records: an
episode's mean loss and the batch diagnostics beyond reuse, Q(s0) against the return and greedy
evaluation. They were 60% of the committed data's bytes (docs/design.md, "Committed data")."""


class MigrationError(Exception):
    """A cell that cannot be converted without changing its tables; the message names it."""


def recorded_folders(studies: Path | str = "studies") -> tuple[str, ...]:
    """``RECORDS`` and the record folder (its name) of every confirmatory study file in
    ``studies``: a study registered before it ran is never retrained, so never loses a column."""
    found = set(RECORDS)
    if Path(studies).is_dir():
        found.update(Path(h.record).name for h in study_headers(studies) if h.kind == "confirmatory")
    return tuple(sorted(found))


def same_frames(old: pd.DataFrame, new: pd.DataFrame) -> str | None:
    """None when ``new`` is ``old`` exactly (columns, dtypes, length, values, NaN positions and
    float bits), else what differs first."""
    if list(old.columns) != list(new.columns):
        return f"columns {list(new.columns)} instead of {list(old.columns)}"
    for column in old.columns:
        if old[column].dtype != new[column].dtype:
            return f"column {column!r} is {new[column].dtype} instead of {old[column].dtype}"
    if len(old) != len(new):
        return f"{len(new)} rows instead of {len(old)}"
    if table_sha256(old) != table_sha256(new) or not old.equals(new):
        return "other values"
    return None


def folder_sha256(folder: Path | str) -> str:
    """One content hash over a study folder's cells, whatever files hold them: each cell's name
    and the ``table_sha256`` of its rows and diagnostics, read through ``result_files`` (so
    checked against its JSON)."""
    folder = Path(folder)
    parts = []
    for csv, meta in cells(folder.parent):
        if meta.parent.parent == folder:
            side = read_diagnostics(csv, meta)
            parts.append([meta.stem, table_sha256(read_verified_csv(csv, meta)),
                          None if side is None else table_sha256(side)])
    if not parts:
        raise MigrationError(f"{folder} holds no cells")
    return sha256_bytes(json.dumps(parts).encode())


def cells(root: Path) -> list[tuple[Path, Path]]:
    """Every cell under ``root`` as (its ``.csv.gz`` path, its JSON), in order; jobs excluded."""
    found = []
    for meta in sorted(root.glob("*/*/*.json")):
        if meta.parent.parent.name != "jobs" and meta.stem == meta.parent.name:
            found.append((meta.with_name(f"{meta.stem}.csv.gz"), meta))
    return found


def outputs_of_jobs(root: Path) -> set[Path]:
    """The files that a notebook job under ``root`` records as written by it."""
    written = set()
    for record in sorted((root / ".make").glob("*.json")):
        written.update(Path(p).resolve() for p in json.loads(record.read_text()).get("outputs", {}))
    return written


def convert(csv: Path, meta: Path, lossless: bool, commit: str) -> dict[Path, tuple[str, str | None]]:
    """Convert one cell (``module docstring``); returns each file it changed or removed, with its
    SHA-256 before and after (None: removed)."""
    cell = f"{meta.parent.parent.name}/{meta.parent.name}"
    saved = json.loads(meta.read_text())
    before_json = sha256_bytes(meta.read_bytes())
    side = diagnostics_path(csv)
    if "parquet_sha256" in saved:  # converted before: remove any CSV a stopped run left behind
        changed = {}
        for path, key in ((csv, "csv_sha256"), (side, "diagnostics_sha256")):
            if path.exists() and sha256_bytes(path.read_bytes()) == saved["migrated"]["from"].get(key):
                changed[path] = (saved["migrated"]["from"][key], None)
                path.unlink()
        return changed
    try:
        tables = {"rows": read_verified_csv(csv, meta), "diagnostics": read_diagnostics(csv, meta)}
    except ResultError as e:
        raise MigrationError(f"{cell}: {e}") from None
    files = {"rows": (csv, parquet_path(csv), "csv_sha256", "parquet_sha256"),
             "diagnostics": (side, diagnostics_parquet_path(csv), "diagnostics_sha256",
                             "diagnostics_parquet_sha256")}
    payload = {k: v for k, v in saved.items() if k not in ("csv_sha256", "diagnostics_sha256")}
    moved = {"from": {"json_sha256": before_json}, "left_out": {}, "git_commit": commit}
    payload["table_sha256"] = {}
    written = {}
    for kind, frame in tables.items():
        if frame is None:
            continue
        old, new, old_key, new_key = files[kind]
        drop = [] if lossless else [c for c in UNREAD[kind] if c in frame.columns]
        kept = frame.drop(columns=drop)
        data = parquet_bytes(kept)
        differs = same_frames(kept, read_parquet(data))
        if differs:
            raise MigrationError(f"{cell}: its {kind} would read back from Parquet with "
                                 f"{differs}; nothing converted")
        written[kind] = (new, data, kept)
        payload[new_key] = sha256_bytes(data)
        payload["table_sha256"][kind] = table_sha256(kept)
        moved["from"][old_key] = saved[old_key]
        if drop:
            moved["left_out"][kind] = drop
    payload["migrated"] = moved
    for new, data, _ in written.values():
        atomic_write_bytes(new, data)
    write_json(meta, payload)
    for kind, (new, _, kept) in written.items():  # read back as every reader will, before removing
        again = read_verified_csv(csv, meta) if kind == "rows" else read_diagnostics(csv, meta)
        differs = same_frames(kept, again)
        if differs:
            raise MigrationError(f"{cell}: {new} reads back with {differs}; "
                                 "the CSV files are kept")
    changed = {meta: (before_json, sha256_bytes(meta.read_bytes()))}
    for kind in written:
        old, _, old_key, _ = files[kind]
        changed[old] = (saved[old_key], None)
        old.unlink()
    return changed


def renamed(csv: Path, meta: Path) -> dict[Path, tuple[str, str | None]]:
    """What converting the cell ``meta`` did to its files, from what its JSON records: each CSV
    file's SHA-256 and None (removed), and its JSON's SHA-256 before and now; empty if it was
    never converted."""
    moved = json.loads(meta.read_text()).get("migrated", {}).get("from", {})
    done = {path: (moved[key], None) for path, key in ((csv, "csv_sha256"), (diagnostics_path(csv),
            "diagnostics_sha256")) if key in moved}
    if "json_sha256" in moved:
        done[meta] = (moved["json_sha256"], sha256_bytes(meta.read_bytes()))
    return done


def rewrite_records(root: Path, changed: dict[Path, tuple[str, str | None]]) -> list[Path]:
    """Point the notebook jobs' records under ``root`` at the converted files (module docstring);
    returns the records rewritten."""
    by_path = {p.resolve(): v for p, v in changed.items()}
    rewritten = []
    for record in sorted((root / ".make").glob("*.json")):
        made = json.loads(record.read_text())
        inputs = dict(made.get("inputs", {}))
        for path, digest in made.get("inputs", {}).items():
            before, after = by_path.get(Path(path).resolve(), (None, None))
            if before is None or digest != before:
                continue
            if after is None:
                del inputs[path]
            else:
                inputs[path] = after
        if inputs != made.get("inputs", {}):
            made["inputs"] = inputs
            atomic_write_text(record, json.dumps(made, indent=2, sort_keys=True) + "\n")
            rewritten.append(record)
    return rewritten


def migrate(root: Path | str, records: tuple[str, ...] | None = None, dry_run: bool = False,
            say=print) -> dict[Path, tuple[str, str | None]]:
    """Convert every cell under ``root`` still stored as CSV (module docstring), those of the study
    folders named in ``records`` (default ``recorded_folders()``) losslessly; returns every file
    changed or removed, with its SHA-256 before and after."""
    records = recorded_folders() if records is None else records
    root = Path(root)
    if not root.is_dir():
        raise MigrationError(f"{str(root)!r} is not a folder of results (expected e.g. data/)")
    commit = git_commit()
    jobs_write = outputs_of_jobs(root)
    changed = {}
    for csv, meta in cells(root):
        kept = [p for p in (csv, diagnostics_path(csv)) if p.resolve() in jobs_write]
        if kept:
            continue
        lossless = meta.parent.parent.name in records
        if not csv.exists() and "parquet_sha256" not in json.loads(meta.read_text()):
            continue
        if dry_run:
            if csv.exists():
                say(f"would convert {meta.parent} ({'losslessly' if lossless else 'the columns read'})")
            continue
        done = convert(csv, meta, lossless, commit)
        if any(after is None for _, after in done.values()):
            left_out = json.loads(meta.read_text())["migrated"]["left_out"]
            say(f"converted {meta.parent}" + (f", leaving out {left_out}" if left_out else ""))
        changed.update(done)
    if not dry_run:  # every converted cell, so a record made from the CSV files is mended too
        everything = {path: change for cell in cells(root) for path, change in renamed(*cell).items()}
        for record in rewrite_records(root, everything):
            say(f"rewrote {record}")
    return changed


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m oymb.experiments.migrate",
                                     description=__doc__.split("\n")[0])
    parser.add_argument("root", type=Path, help="the results folder, e.g. data/")
    parser.add_argument("--record", action="append", default=[], metavar="FOLDER",
                        help="another study folder to convert losslessly (always: every confirmatory "
                        "study's record)")
    parser.add_argument("--dry-run", action="store_true", help="say what would be converted")
    args = parser.parse_args(argv)
    try:
        migrate(args.root, recorded_folders() + tuple(args.record), args.dry_run)
    except MigrationError as e:
        print(f"error: {e}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
