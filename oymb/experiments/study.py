"""Studies: cells of tasks x settings x seeds in a TOML file, run as jobs on Ray.

A study file names its cells (README.md, "Running a study on a cluster", shows one). A cell is
a lockstep cell (a task of the task table, ``TrainConfig``'s settings) or, with ``runner =
"sb3"``, a Stable-Baselines3 cell (``oymb.experiments.sb3_runner.SB3Config``);
``oymb.experiments.jobs`` holds what the two runners differ in. Each variant of a cell is an
*arm*: the variant with the settings it depends on (a HER arm does not depend on lambda's
schedule). Cells that share an arm share its runs, so a HER baseline is trained once for every
cell that compares against it. Every arm's runs are split into jobs of at most ``chunk_runs``
runs (one run per SB3 job), each a Ray task with one CPU and one torch thread. Ray reuses its
worker processes across jobs (starting one and importing torch costs more than a small job);
each job reports its own peak memory. Without an address Ray starts on this machine, listening
on loopback only; with one (``--address`` or ``RAY_ADDRESS``) it joins that cluster. Jobs send
their rows back to the driver, which writes each finished job under ``<out>/jobs/<arm>/`` and
each complete cell as ``<out>/<cell>/<cell>.csv.gz`` and ``.json``, all atomically; running the
same command again skips what is finished. Ray retries a job whose worker or node dies; a run's
rows do not depend on its job, so the retry gives the same rows.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
import re
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd
from tqdm.auto import tqdm

from oymb.experiments.jobs import RUNNERS, Job, differences, identity, run_job, runner_of, same_job
from oymb.experiments.lock import FolderLock
from oymb.experiments.provenance import provenance
from oymb.experiments.result_files import read_diagnostics, read_verified_csv, write_json, write_result
from oymb.experiments.studies import StudyHeader, StudyHeaderError, read_header, registered_digest
from oymb.experiments.studies import study_header as _study_header

CELL_KEYS = RUNNERS["lockstep"].keys
"""What a lockstep cell may set (every ``TrainConfig`` setting but ``first_run``); everything
else takes the task table's value."""
CELL_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")
LOCAL_ONLY = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0"}
"""Environment for an embedded Ray instance: with it Ray binds 127.0.0.1, not the network."""
JOB_FACTS = ("host", "node", "cpu", "wall_time_s", "agent_steps", "peak_rss_mib")
"""What a cell's JSON records of each job it took rows from."""


class StudyError(Exception):
    """A study file or folder that cannot be used; the message names the bad value."""


@dataclass(frozen=True)
class Cell:
    name: str
    config: object
    """The cell's whole job, resolved: a ``TrainConfig`` or an ``SB3Config``."""
    spec: dict = field(default_factory=dict, compare=False, repr=False)
    """The settings the file gave it (its defaults, its grid's and its own, and any override)."""

    @property
    def runner(self) -> str:
        return runner_of(self.config).name

    @property
    def arms(self) -> list:
        return [runner_of(self.config).arm(self.config, variant) for variant in self.config.variants]


def arm_name(arm) -> str:
    """A folder name for the arm: task (or algorithm and env), variant and a hash of its
    settings (runs excluded)."""
    settings = json.dumps({**arm.to_dict(), "runs": None}, sort_keys=True, default=list)
    label = runner_of(arm).label(arm)
    return f"{label}-{arm.variants[0]}-{hashlib.sha256(settings.encode()).hexdigest()[:10]}"


def arm_variant(arm: str, variants) -> str | None:
    """Which of ``variants`` the arm folder ``arm`` (``arm_name``: ``<label>-<variant>-<hash>``)
    trains, None if none: the longest that ends its label, so that ``oymb-her``'s arm is not HER's."""
    label = re.sub(r"-[0-9a-f]+$", "", arm)
    found = [v for v in variants if label.endswith(f"-{v}")]
    return max(found, key=len) if found else None


def parse_overrides(pairs: list[str] | None) -> dict:
    """``KEY=VALUE`` settings (VALUE in TOML syntax) as a dict; ``StudyError`` for a bad one."""
    found = {}
    for pair in pairs or []:
        key, equals, value = pair.partition("=")
        try:
            if not equals or not key.strip():
                raise ValueError
            found[key.strip()] = tomllib.loads(f"value = {value}")["value"]
        except (ValueError, tomllib.TOMLDecodeError):
            raise StudyError(f"--set {pair!r}: expected KEY=VALUE with a TOML value, e.g. "
                             "timesteps=300 or 'algo_kwargs={ batch_size = 64 }'") from None
    return found


def load_study(path: Path | str, overrides: dict | None = None) -> list[Cell]:
    """The cells of study file ``path``, each with ``overrides`` (settings replacing the file's
    in every cell, e.g. a small budget to try a big file); ``StudyError`` (one line) for anything
    wrong in it."""
    path = Path(path)
    try:
        header, data = read_header(path)  # the header apart: the rest is the study as made
    except StudyHeaderError as e:
        raise StudyError(str(e)) from None
    unknown = set(data) - {"cells", "grids", "defaults", "hypotheses"}
    if unknown:
        raise StudyError(f"{path}: unknown top-level key {sorted(unknown)[0]!r}; expected an opening "
                         "[study] header, [cells.NAME] and [grids.NAME] tables, an optional [defaults] "
                         "table and optional [hypotheses.NAME] tables")
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise StudyError(f"{path}: defaults must be a table of settings")
    cells = data.get("cells", {})
    if not isinstance(cells, dict):
        raise StudyError(f"{path}: cells must be [cells.NAME] tables of settings")
    cells = {**cells, **grid_cells(path, data.get("grids", {}), set(cells), defaults)}
    if not cells:
        raise StudyError(f"{path}: no cells; add at least one [cells.NAME] or [grids.NAME] table")
    found = []
    for name, spec in cells.items():
        where = f"{path}: cell {name!r}"
        if not CELL_NAME.match(name):
            raise StudyError(f"{where}: a cell name may hold letters, digits, '.', '_' and '-' only")
        if not isinstance(spec, dict):
            raise StudyError(f"{where} must be a table of settings")
        spec = {**defaults, **spec, **(overrides or {})}
        runner = spec.pop("runner", "lockstep")
        if runner not in RUNNERS:
            raise StudyError(f"{where}: unknown runner {runner!r}; expected one of {sorted(RUNNERS)}")
        try:
            config = RUNNERS[runner].from_spec(dict(spec))
        except (ValueError, TypeError) as e:
            raise StudyError(f"{where}: {e}") from None
        found.append(Cell(name, config, {"runner": runner, **spec} if runner != "lockstep" else spec))
    hypotheses(path, data, found)  # checked with the cells: a study file is refused whole
    names = [cell.name for cell in found]
    for cell in header.retests if header else ():
        if cell not in names:
            raise StudyError(f"{path}: [study] retests {cell!r}, which is not one of its cells; expected "
                             f"one of {', '.join(names)}")
    return found


def study_header(path: Path | str) -> StudyHeader:
    """What study file ``path`` says it is (its ``[study]`` header: kind, record, notebook, analyses,
    tables, figures, the studies it reads, the cells it retests); ``StudyError`` (one line) if it
    has none or a bad one."""
    try:
        return _study_header(path)
    except StudyHeaderError as e:
        raise StudyError(str(e)) from None


def grid_cells(path: Path, grids: dict, taken: set[str], defaults: dict | None = None) -> dict[str, dict]:
    """The cells of a file's ``[grids.NAME]`` tables. A grid holds the settings its cells share,
    a ``name`` template and a ``product`` table of KEY = [values]: one cell per combination of
    the values, in the order the product lists them, named by the template's ``{KEY}`` fields. A
    dotted KEY (``"env_kwargs.n_bits"``) sets one entry of a table setting and is named by its
    last part; a value that is a table (``env_kwargs = [{ n_bits = 8, max_steps = 8 }, ...]``)
    sets several entries together, each named by its own key. Once expanded a grid's cells are
    ordinary cells. A grid's settings start from ``defaults`` (the file's ``[defaults]``), so a
    dotted KEY sets one entry of a table the defaults hold. ``exclude = [{ FIELD = value, ... }]``
    drops each combination whose name fields (``{KEY}``) all match one of its tables."""
    if not isinstance(grids, dict):
        raise StudyError(f"{path}: grids must be [grids.NAME] tables")
    found: dict[str, dict] = {}
    for grid_name, grid in grids.items():
        where = f"{path}: grid {grid_name!r}"
        if not isinstance(grid, dict):
            raise StudyError(f"{where} must be a table of settings")
        shared = dict(grid)
        template, product = shared.pop("name", None), shared.pop("product", None)
        exclude = shared.pop("exclude", [])
        if not (isinstance(exclude, list) and all(isinstance(e, dict) and e for e in exclude)):
            raise StudyError(f"{where}: exclude must be a list of tables of name fields, e.g. "
                             f"[{{ her_strategy = \"final\" }}], got {exclude!r}")
        excluded = [False] * len(exclude)
        if not isinstance(template, str):
            raise StudyError(f"{where}: needs name = a cell-name template, e.g. "
                             f"\"{grid_name}-{{her_strategy}}\"")
        if (not isinstance(product, dict) or not product
                or not all(isinstance(v, list) and v for v in product.values())):
            raise StudyError(f"{where}: needs a [grids.{grid_name}.product] table of KEY = [values, ...]")
        for values in itertools.product(*product.values()):
            spec, fields = copy.deepcopy({**(defaults or {}), **shared}), {}
            for key, value in zip(product, values):
                *tables, leaf = key.split(".")
                target = spec
                for table in tables:
                    target = target.setdefault(table, {})
                    if not isinstance(target, dict):
                        raise StudyError(f"{where}: product key {key!r}: {table!r} is not a table")
                if isinstance(value, dict):  # entries of a table setting, moving together
                    if not isinstance(target.setdefault(leaf, {}), dict):
                        raise StudyError(f"{where}: product key {key!r}: the shared {leaf!r} is not a table")
                    target[leaf] = {**target[leaf], **value}
                    fields.update(value)
                else:
                    target[leaf] = value
                    fields[leaf] = value
            matched = [all(k in fields and fields[k] == v for k, v in e.items()) for e in exclude]
            if any(matched):
                excluded = [a or b for a, b in zip(excluded, matched)]
                continue
            try:
                name = template.format(**fields)
            except (KeyError, IndexError, ValueError) as e:
                raise StudyError(f"{where}: name {template!r} cannot be filled from the product's keys "
                                 f"{sorted(fields)}: {e}") from None
            if name in found or name in taken:
                raise StudyError(f"{where}: cell {name!r} is named twice")
            found[name] = spec
        if not all(excluded):
            unmatched = [e for e, hit in zip(exclude, excluded) if not hit]
            raise StudyError(f"{where}: exclude {unmatched[0]!r} matches no combination of the product")
    return found


def toml_value(value) -> str:
    """``value`` (a study setting: string, number, boolean, array or table) in TOML syntax."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):  # a basic string: JSON's escapes, and DEL, which TOML refuses raw
        return json.dumps(value, ensure_ascii=False).replace("\x7f", "\\u007f")
    if isinstance(value, float):
        return {"inf": "inf", "-inf": "-inf", "nan": "nan"}.get(repr(value), repr(value))
    if isinstance(value, int):
        return str(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(v)}" for k, v in value.items()) + " }"
    raise TypeError(f"no TOML form for {value!r}")


def toml_key(key: str) -> str:
    return key if re.fullmatch(r"[A-Za-z0-9_-]+", key) else toml_value(key)


def listing(cells: list[Cell]) -> str:
    """The cells as ``[cells.NAME]`` tables of the settings the file gave each: a study file with
    its grids expanded and its defaults written into every cell (``oymb study FILE --list``)."""
    return "\n".join(f"[cells.{toml_key(cell.name)}]\n" + "".join(f"{toml_key(k)} = {toml_value(v)}\n"
                                                       for k, v in cell.spec.items()) for cell in cells)


@dataclass(frozen=True)
class Hypothesis:
    """A pre-registered hypothesis (docs/design.md, "Confirmatory study"): comparisons of a
    variant against a baseline within cells, judged together with the rest of its family."""

    name: str
    family: str
    """The Holm family its p-values are adjusted in."""
    text: str
    cells: tuple[str, ...]
    compare: tuple[tuple[str, ...], ...]
    """(variant, baseline) pairs, each compared in every one of ``cells``; for the claim
    "keeps-half", (variant, box, baseline) triples."""
    claim: str = "helps"
    """What each comparison claims (``CLAIMS``): that the variant does better, that it does at
    least as well within the non-inferiority margin (``oymb.analysis.stats.MARGIN``), or that it
    keeps more than half of the box's gain over the baseline."""
    metric: str = "final_successes"
    """What each run is judged by (``METRICS``)."""


CLAIMS = ("helps", "non-inferior", "keeps-half")
"""The claims a hypothesis may make (its optional ``claim`` key; default "helps")."""
METRICS = ("final_successes", "eval_success", "steps_to_eval_success")
"""What a hypothesis may judge each run by (its optional ``metric`` key; docs/design.md, "Claims
and verdicts"): its successes when training ends, its last greedy evaluation's success rate, or
the environment steps until a greedy evaluation first succeeded at ``oymb.analysis.zoo_report.RATE``
(fewer is better; a run that never did counts its whole budget)."""


def load_hypotheses(path: Path | str) -> list[Hypothesis]:
    """The ``[hypotheses.NAME]`` tables of study file ``path``, in the file's order."""
    path = Path(path)
    return hypotheses(path, tomllib.loads(path.read_text()), load_study(path))


def hypotheses(path: Path, data: dict, cells: list[Cell]) -> list[Hypothesis]:
    variants = {cell.name: set(cell.config.variants) for cell in cells}
    found = []
    for name, spec in data.get("hypotheses", {}).items():
        where = f"{path}: hypothesis {name!r}"
        if not isinstance(spec, dict) or not {"family", "text", "cells", "compare"} <= set(spec) <= {
                "family", "text", "cells", "compare", "claim", "metric"}:
            raise StudyError(f"{where} must be a table of family, text, cells and compare "
                             "(and claim, metric)")
        claim, metric = spec.get("claim", "helps"), spec.get("metric", "final_successes")
        if claim not in CLAIMS:
            raise StudyError(f"{where}: claim must be one of {', '.join(map(repr, CLAIMS))}, got {claim!r}")
        if metric not in METRICS:
            raise StudyError(f"{where}: metric must be one of {', '.join(map(repr, METRICS))}, "
                             f"got {metric!r}")
        shape, size = ("[variant, box, baseline]", 3) if claim == "keeps-half" else ("[variant, baseline]", 2)
        for cell in spec["cells"]:
            if cell not in variants:
                raise StudyError(f"{where}: unknown cell {cell!r}; expected one of {sorted(variants)}")
            for pair in spec["compare"]:
                if not (isinstance(pair, list) and len(pair) == size and set(pair) <= variants[cell]):
                    raise StudyError(f"{where}: compare {pair!r} must be {shape}, all "
                                     f"variants of cell {cell!r} ({sorted(variants[cell])})")
        found.append(Hypothesis(name, str(spec["family"]), str(spec["text"]), tuple(spec["cells"]),
                                tuple(tuple(pair) for pair in spec["compare"]), claim, metric))
    return found


def split(arm, runs: int, chunk_runs: int) -> list[Job]:
    """Runs 0 .. runs - 1 of ``arm`` in jobs of at most ``chunk_runs`` runs (one for SB3), each
    seeded as in the whole (so arms needing different numbers of runs share their first jobs)."""
    runner = runner_of(arm)
    chunk = runner.chunk(chunk_runs)
    return [Job(arm_name(arm), runner.job(arm, first, min(chunk, runs - first)))
            for first in range(0, runs, chunk)]


def plan(cells: list[Cell], chunk_runs: int) -> dict[str, list[Job]]:
    """Each arm's jobs: enough runs for the cell that needs the most of it."""
    arms: dict[str, tuple[object, int]] = {}
    for cell in cells:
        for arm in cell.arms:
            name = arm_name(arm)
            arms[name] = (arm, max(cell.config.runs, arms.get(name, (arm, 0))[1]))
    return {name: split(arm, runs, chunk_runs) for name, (arm, runs) in arms.items()}


def finished(csv: Path, meta: Path, config) -> bool:
    """Whether ``csv`` holds the verified rows of ``config`` (same settings and runner code)."""
    same = same_job(meta, config)
    if same is None:
        return False
    if not same:
        raise StudyError(f"{meta} holds results of other {differences(meta, config)}; use another --out")
    read_verified_csv(csv, meta)
    return True


def same_settings(recorded: dict, config) -> bool:
    """Whether a cell's recorded config is ``config``'s: every setting it reads as recorded, and a
    setting added since (not in the record) at its default, which is how the trainer ran before it
    existed. Read by ``check_record``, never to reuse a job's rows for training."""
    now = json.loads(json.dumps(config.read_settings(), default=list))
    defaults = json.loads(json.dumps(runner_of(config).defaults(config), default=list))
    return all(recorded[k] == v if k in recorded else defaults.get(k) == v for k, v in now.items())


def check_record(path: Path | str, out: Path | str) -> list[Cell]:
    """The cells of a registered record (``oymb study FILE --record``): every cell of the study file
    ``path`` complete in ``out``, its rows as its JSON's SHA-256 says, made from this study file (its
    recorded SHA-256) at the settings the file gives it now, whatever code made it. Trains nothing;
    ``StudyError`` in one line for the first cell that is not so."""
    cells = load_study(path)
    digest = registered_digest(path)  # a header added since leaves what was registered as it was
    for cell in cells:
        csv, meta = cell_paths(Path(out), cell)
        if not meta.exists():
            raise StudyError(f"{out} is not the record of {path}: cell {cell.name!r} is missing ({meta})")
        saved = json.loads(meta.read_text())
        if saved.get("study_file", {}).get("sha256") != digest:
            raise StudyError(f"{meta} was not made from {path} as it is now (its SHA-256 differs): a "
                             "record's study file never changes")
        if not same_settings(saved.get("config", {}), cell.config):
            raise StudyError(f"{meta} records other settings than {path} gives cell {cell.name!r}")
        read_verified_csv(csv, meta)
    return cells


def job_paths(out: Path, job: Job) -> tuple[Path, Path]:
    folder = out / "jobs" / job.arm
    return folder / f"{job.name}.csv.gz", folder / f"{job.name}.json"


def cell_paths(out: Path, cell: Cell) -> tuple[Path, Path]:
    return out / cell.name / f"{cell.name}.csv.gz", out / cell.name / f"{cell.name}.json"


def study_file(path: Path | str, overrides: dict | None = None) -> dict:
    """The study file as its results record it: path, SHA-256 of the study as made (the file without
    its header, ``registered_digest``) and any overrides."""
    made = {"path": str(path), "sha256": registered_digest(path)}
    return {**made, "overrides": overrides} if overrides else made


def write_cell(out: Path, cell: Cell, jobs: dict[str, list[Job]], made_from: dict | None = None) -> None:
    """The cell's tidy CSV and JSON from its arms' finished jobs (only the runs it asks for);
    ``made_from``: the study file (``study_file``)."""
    frames, made, diagnostics = [], [], []
    for arm in cell.arms:
        for job in jobs[arm_name(arm)]:
            if job.config.first_run >= cell.config.runs:
                continue
            csv, meta = job_paths(out, job)
            frame = read_verified_csv(csv, meta)
            frames.append(frame[frame.run < cell.config.runs])
            side = read_diagnostics(csv, meta)
            diagnostics.append(None if side is None else side[side.run < cell.config.runs])
            saved = json.loads(meta.read_text())
            made.append({"arm": job.arm, "job": job.name, **{k: saved[k] for k in JOB_FACTS}})
    runner = runner_of(cell.config)
    frame = pd.concat(frames).sort_values(runner.sort, kind="stable")
    csv, meta = cell_paths(out, cell)
    csv.parent.mkdir(parents=True, exist_ok=True)
    side = None
    if diagnostics and all(d is not None for d in diagnostics):
        side = pd.concat(diagnostics)
        order = "episode" if "episode" in side.columns else "timesteps"
        side = side.sort_values(["variant", "run", order], kind="stable")
        side = side.reset_index(drop=True)
    write_result(csv, meta, frame.reset_index(drop=True), {
        **identity(cell.config), "provenance": provenance(), "jobs": made,
        "agent_steps": runner.steps(frame), **({"study_file": made_from} if made_from else {}),
    }, side)


def connect(address: str | None) -> None:
    """Join the cluster at ``address`` (or ``RAY_ADDRESS``), else start Ray on this machine,
    listening on 127.0.0.1 only."""
    joining = bool(address or os.environ.get("RAY_ADDRESS"))
    if not joining:  # Ray reads it when it is imported, so before the import
        os.environ.update(LOCAL_ONLY)
    import ray

    if ray.is_initialized():
        return
    from oymb.kernels import runtime_env

    workers = {"env_vars": runtime_env()}  # the jobs run on this process's float kernels
    if joining:
        ray.init(address=address, log_to_driver=False, runtime_env=workers)
    else:  # "local": a new instance of our own, even where other Ray instances run on this machine
        from ray._private import ray_constants

        ray_constants.ENABLE_RAY_CLUSTER = False  # what LOCAL_ONLY sets, where Ray was imported first
        ray.init(address="local", include_dashboard=False, log_to_driver=False, runtime_env=workers)


def run_study(path: Path | str, out: Path | str, address: str | None = None, chunk_runs: int = 10,
              progress: bool | None = None, overrides: dict | None = None,
              record: bool = False) -> dict[str, pd.DataFrame]:
    """Run every unfinished job of the study in ``path`` (its cells with ``overrides``) into
    ``out``; the cells' results. With ``record``: ``out`` is the study's registered record, read
    as it is and never trained (``check_record``)."""
    if record:
        if overrides:
            raise StudyError("--record reads a registered record as it was made; it takes no --set")
        cells = check_record(path, out)
        return {cell.name: read_verified_csv(*cell_paths(Path(out), cell)) for cell in cells}
    if not isinstance(chunk_runs, int) or chunk_runs <= 0:
        raise StudyError(f"--chunk-runs must be a positive integer, got {chunk_runs!r}")
    cells = load_study(path, overrides)
    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StudyError(f"--out {str(out)!r} is not a writable directory ({e.strerror})") from None
    with FolderLock(out, "study", "running a study"):
        open_cells = [cell for cell in cells if not finished(*cell_paths(out, cell), cell.config)]
        jobs = plan(open_cells, chunk_runs)
        todo = sorted((job for arm in jobs.values() for job in arm
                       if not finished(*job_paths(out, job), job.config)), key=lambda j: -j.cost)
        made_from = study_file(path, overrides)
        if todo:
            run_jobs(out, todo, sum(map(len, jobs.values())), address, progress, made_from)
        for cell in open_cells:
            write_cell(out, cell, jobs, made_from)
        return {cell.name: read_verified_csv(*cell_paths(out, cell)) for cell in cells}


def run_jobs(out: Path, todo: list[Job], total: int, address: str | None, progress: bool | None,
             made_from: dict | None = None) -> None:
    """Run ``todo`` (largest first) as Ray tasks, writing each job as it finishes, and add this
    session's time to ``<out>/study.json``."""
    import ray

    connect(address)
    remote = ray.remote(num_cpus=1, max_retries=5)(run_job)
    pending = {remote.remote(job.config.to_dict()): job for job in todo}
    steps, started = 0, time.monotonic()
    with tqdm(total=total, initial=total - len(todo), desc="study", unit="job",
              disable=None if progress is None else not progress) as bar:
        while pending:
            ready, _ = ray.wait(list(pending), num_returns=1)
            job = pending.pop(ready[0])
            result = ray.get(ready[0])
            made = identity(job.config)
            if result["kernels"] != made["kernels"]:
                raise StudyError(f"job {job.arm}/{job.name} ran on other float kernels than this process "
                                 f"({result['kernels']} against {made['kernels']}); its worker's "
                                 "environment was not this one")
            csv, meta = job_paths(out, job)
            csv.parent.mkdir(parents=True, exist_ok=True)
            if result["code_fingerprint"] != made["code_fingerprint"]:
                raise StudyError(f"job {job.arm}/{job.name} ran other code than this process's (fingerprint "
                                 f"{result['code_fingerprint']}, here {made['code_fingerprint']})")
            rows, diagnostics = result.pop("csv"), result.pop("diagnostics")
            write_result(csv, meta, rows, {**made, **result}, diagnostics)
            steps += result["agent_steps"]
            bar.update(1)
            bar.set_postfix(agent_steps_per_s=round(steps / (time.monotonic() - started)), refresh=False)
    log = out / "study.json"
    sessions = json.loads(log.read_text())["sessions"] if log.exists() else []
    sessions.append({"provenance": provenance(), **({"study_file": made_from} if made_from else {}),
                     "jobs": len(todo), "agent_steps": steps,
                     "cpus": int(ray.cluster_resources().get("CPU", 0)),
                     "wall_time_s": round(time.monotonic() - started, 1)})
    write_json(log, {"sessions": sessions})
