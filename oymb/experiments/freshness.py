"""Is a notebook job's output current? Decided by what made it, never by file times.

Every notebook job of the Makefile keeps a record, ``<root>/.make/<job>.json``: the papermill
parameters it ran with and the SHA-256 of every file it read (its notebook, the code it
depends on, the results of the jobs before it) and wrote. Before each job make runs ``check``,
which compares that record with the files as they are now and dates the job's stamp
``<root>/.make/<job>.stale``: 1970 when they agree, now (with one line saying why) when they
do not. The job's target depends on the stamp alone, so a job, and every job after it, runs
exactly when its record says so, whatever order a clone wrote the files in. After a job has
run, ``record`` writes its record. docs/design.md, "Make and results", says why.

    python oymb/experiments/freshness.py check STAMP --inputs FILE... --outputs FILE... -- PARAMETER...
    python oymb/experiments/freshness.py record STAMP
    python oymb/experiments/freshness.py forget INPUT RECORD...   (an input its jobs no longer read)

Standard library only, like ``oymb/experiments/provenance.py``: make runs it with any Python 3 and it
imports no training code.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
from pathlib import Path

CURRENT = (0, 0)
"""The stamp's atime and mtime when the job's outputs are current: older than any file."""


def sha256_file(path: Path | str) -> str | None:
    """The file's SHA-256, or None if it cannot be read."""
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def record_path(stamp: Path | str) -> Path:
    return Path(stamp).with_suffix(".json")


def read_json(path: Path) -> dict | None:
    try:
        found = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    return found if isinstance(found, dict) else None


def write_json(path: Path, payload: dict) -> None:
    """``payload`` as sorted, indented JSON (records are committed: equal records, equal bytes),
    written atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(payload, indent=2, sort_keys=True) + "\n")
    os.replace(tmp, path)


def why_stale(spec: dict, record: Path) -> str | None:
    """One line saying why the job that ``spec`` describes must run, or None if its record
    shows its outputs current: all present and as written, from the same parameters and the
    same inputs."""
    job = record.stem
    made = read_json(record)
    if made is None:
        return f"{job}: no record of what made it in {record}; running it"
    for path in spec["outputs"]:
        now = sha256_file(path)
        if now is None:
            return f"{path}: missing; rebuilding {job}"
        if now != made.get("outputs", {}).get(path):
            return (f"{path}: its SHA-256 does not match the one recorded in {record} "
                    f"(edited or damaged); rebuilding {job}")
    if spec["parameters"] != made.get("parameters"):
        return (f"{job}: made with other parameters ({' '.join(made.get('parameters') or [])!r}, "
                f"now {' '.join(spec['parameters'])!r}); rebuilding")
    inputs = made.get("inputs", {})
    changed = [p for p in spec["inputs"] if sha256_file(p) != inputs.get(p)]
    changed += [p for p in inputs if p not in spec["inputs"]]
    if changed:
        more = f" (and {len(changed) - 1} more)" if len(changed) > 1 else ""
        return f"{job}: {changed[0]}{more} changed since it was made; rebuilding"
    return None


def check(stamp: Path, inputs: list[str], outputs: list[str], parameters: list[str]) -> str | None:
    """Write the job's description to ``stamp`` and date it (``CURRENT``, or now when the job
    must run); returns why it must run, or None."""
    spec = {"inputs": inputs, "outputs": outputs, "parameters": parameters}
    reason = why_stale(spec, record_path(stamp))
    write_json(stamp, spec)
    if reason is None:
        os.utime(stamp, CURRENT)
    return reason


def record(stamp: Path) -> Path:
    """Record what made the outputs of the job ``stamp`` describes (after it ran); returns the
    record's path. ``ValueError`` if an output it should have written is missing."""
    spec = read_json(Path(stamp))
    if spec is None:
        raise ValueError(f"{stamp}: no job description (run `check` first)")
    outputs = {p: sha256_file(p) for p in spec["outputs"]}
    missing = [p for p, digest in outputs.items() if digest is None]
    if missing:
        raise ValueError(f"{record_path(stamp).stem} did not write {', '.join(missing)}")
    path = record_path(stamp)
    write_json(path, {"parameters": spec["parameters"], "outputs": outputs,
                      "inputs": {p: sha256_file(p) for p in spec["inputs"]}})
    return path


def forget(record_file: Path, path: str) -> bool:
    """Drop ``path`` from the inputs the record ``record_file`` lists (a job that no longer reads it:
    its outputs, made when the file was as recorded, stay current). True if it was listed."""
    made = read_json(Path(record_file))
    if made is None:
        raise ValueError(f"{record_file}: not a job record")
    if path not in made.get("inputs", {}):
        return False
    del made["inputs"][path]
    write_json(Path(record_file), made)
    return True


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="oymb/experiments/freshness.py", description=__doc__.split("\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    checking = commands.add_parser("check", help="date STAMP by whether the job must run")
    checking.add_argument("stamp", type=Path)
    checking.add_argument("--inputs", nargs="*", default=[])
    checking.add_argument("--outputs", nargs="*", default=[])
    recording = commands.add_parser("record", help="record what made the outputs of STAMP's job")
    recording.add_argument("stamp", type=Path)
    forgetting = commands.add_parser("forget", help="drop an input the jobs of RECORD files no longer read")
    forgetting.add_argument("input")
    forgetting.add_argument("records", nargs="+", type=Path)
    argv = sys.argv[1:] if argv is None else argv
    cut = argv.index("--") if "--" in argv else len(argv)  # after it: the job's parameters
    args = parser.parse_args(argv[:cut])
    if args.command == "check":
        reason = check(args.stamp, args.inputs, args.outputs, argv[cut + 1:])
        if reason:
            print(reason, flush=True)
        return 0
    try:
        if args.command == "forget":
            for path in args.records:
                print(f"{path}: {'dropped' if forget(path, args.input) else 'does not list'} {args.input}")
        else:
            record(args.stamp)
    except ValueError as e:
        print(e, file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
