"""What each study is, from its own file: the ``[study]`` header table, and the make rules and the
list of studies that come from it (docs/design.md, "Studies: one file").

A study file opens with its header: the ``[study]`` table, from the file's first line through its
first blank line. It says what kind of study it is, where its record lies, which notebook renders
it, the analyses that notebook runs (named functions of ``oymb.analysis``), the tables and figures
it writes, the other studies it reads and the earlier cells it retests. The rest of the file is the
study as registered: its cells, seeds, runs and hypotheses. A study's SHA-256, in its cells'
JSON, is taken over that rest alone (``registered_digest``), so a header added to a registered
study leaves what was registered, and its hash, as it was.

    python oymb/experiments/studies.py rules FILE   # the make rules of every study and the code files
                                                    # they read, each rewritten only if changed
    python oymb/experiments/studies.py list         # every study: target, kind, record, file

Standard library only, like ``oymb/experiments/freshness.py``: make runs it with any Python 3.11.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import json
import re
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

KINDS = ("confirmatory", "exploratory", "pilot")
"""A confirmatory study was registered before it ran and is never retrained (``--record``); an
exploratory one gives leads, not findings; a pilot measures what a later study needs."""
PAPER_RESULTS = "results"
"""The name under ``reads`` of the paper-scale results (``data/results/<task>.*``)."""
PIPELINE = "reproduce"
"""A study whose ``target`` is this is rendered by the paper's pipeline (``make reproduce``), which
has no rule of its own per study."""
DEFAULT_NOTEBOOK = "notebooks/study.ipynb"
"""The generic study notebook: the standard analyses of any study (verdicts by the one decision
rule, the forest of every comparison, epsilon horizon, lambda, "future", time)."""
STANDARD_ANALYSES = ("study_report.study_tables", "study_report.time_table")
STANDARD_TABLES = ("verdicts", "epsilon_horizon", "lambda", "future", "time")
"""What the generic notebook always writes, after its prefix (a study on it that lists no tables
writes these, and its forest figure); with ``[hypotheses]`` also ``<prefix>_hypotheses``, judged
by ``HYPOTHESES``."""
HYPOTHESES = "confirm_report.hypothesis_table"
RESERVED = {"setup", "test", "lint", "pytest", "smoke", "bench", "clean-smoke", "findings", "figure1",
            "robo", "report", "sb3", "all"}
"""The Makefile's own targets and notebook jobs, which no study's target or prefix may take."""
KEYS = {"kind", "record", "notebook", "target", "prefix", "analyses", "tables", "figures", "reads",
        "retests"}
OPENING = re.compile(r"^\[study\][ \t]*(#.*)?$")
NAME = re.compile(r"^[a-z0-9][a-z0-9-]*$")
STEM = re.compile(r"^[a-z0-9][a-z0-9_]*$")
RECORD = re.compile(r"^data/[A-Za-z0-9][A-Za-z0-9._-]*$")
NOTEBOOK = re.compile(r"^notebooks/[A-Za-z0-9_-]+\.ipynb$")
ANALYSIS = re.compile(r"^([a-z_][a-z0-9_]*)\.([A-Za-z_][A-Za-z0-9_]*)$")
RETEST = re.compile(r"^([a-z0-9][a-z0-9-]*)/([A-Za-z0-9][A-Za-z0-9._-]*)$")


class StudyHeaderError(ValueError):
    """A study header that cannot be used; the message (one line) names the bad value and what
    would be accepted."""


@dataclass(frozen=True)
class StudyHeader:
    """A study file's ``[study]`` table, checked, with its defaults written in."""

    path: Path
    kind: str
    record: str
    """The folder its cells are written to, e.g. ``data/why``."""
    notebook: str = DEFAULT_NOTEBOOK
    target: str = ""
    """``make <target>`` trains it and renders its notebook (default: the file's stem)."""
    prefix: str = ""
    """Its tables' and figures' names start ``<prefix>_`` (default: the target, dashes as
    underscores); also the notebook job's name, ``data/.make/<prefix>.json``."""
    analyses: tuple[str, ...] = ()
    """The named functions its notebook runs, ``module.function`` in ``oymb.analysis``."""
    tables: tuple[str, ...] = ()
    """What its notebook writes: ``data/tables/<name>.csv`` and ``.md`` for each, each name its
    prefix or starting with it."""
    figures: tuple[str, ...] = ()
    """``data/figures/<name>.png`` for each, named as the tables are."""
    reads: tuple[str, ...] = ()
    """The other studies (file stems beside this one) whose cells its notebook reads, and
    ``results`` for the paper-scale results."""
    retests: dict[str, str] = field(default_factory=dict)
    """Each of its cells that retests an earlier one: cell -> ``study/cell``."""

    @property
    def name(self) -> str:
        """The study's name: its file's stem."""
        return self.path.stem

    @property
    def writes(self) -> list[str]:
        """What its notebook writes, as paths under the data root."""
        return ([f"figures/{f}.png" for f in self.figures]
                + [f"tables/{t}.{s}" for t in self.tables for s in ("csv", "md")])


def split_header(text: str) -> tuple[str, str]:
    """(header, registered): the ``[study]`` table that opens ``text``, through its first blank
    line, and the rest; ``("", text)`` where the file opens with no header."""
    lines = text.splitlines(keepends=True)
    if not lines or not OPENING.match(lines[0].rstrip("\r\n")):
        return "", text
    end = next((i + 1 for i, line in enumerate(lines) if not line.strip()), len(lines))
    return "".join(lines[:end]), "".join(lines[end:])


def registered_bytes(path: Path | str) -> bytes:
    """The study as registered: the file's bytes without its header."""
    data = Path(path).read_bytes()
    header, _ = split_header(data.decode("utf-8", errors="surrogateescape"))
    return data[len(header.encode("utf-8", errors="surrogateescape")):]


def registered_digest(path: Path | str) -> str:
    """SHA-256 of the study as registered (``registered_bytes``): what its cells' JSON records."""
    return hashlib.sha256(registered_bytes(path)).hexdigest()


def _strings(path: Path, key: str, value, pattern: re.Pattern, accepted: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise StudyHeaderError(f"{path}: [study] {key} must be a list of strings, got {value!r}")
    for v in value:
        if not pattern.match(v):
            raise StudyHeaderError(f"{path}: [study] {key} {v!r} is not {accepted}")
    if len(set(value)) < len(value):
        twice = next(v for v in value if value.count(v) > 1)
        raise StudyHeaderError(f"{path}: [study] {key} names {twice!r} twice")
    return tuple(value)


def _string(path: Path, key: str, value, pattern: re.Pattern, accepted: str) -> str:
    if not isinstance(value, str) or not pattern.match(value):
        raise StudyHeaderError(f"{path}: [study] {key} {value!r} is not {accepted}")
    return value


def analysis_functions(module_file: Path) -> list[str]:
    """The top-level functions of an analysis module, read as text (nothing is imported)."""
    tree = ast.parse(module_file.read_text())
    return [n.name for n in tree.body if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef)]


def parse_header(path: Path, table: dict, cells: set[str] | None = None, judged: bool = False) -> StudyHeader:
    """The header of study file ``path`` from its ``[study]`` table; ``cells`` (where known) are
    the study's cell names, which ``retests`` keys must be among; ``judged``: the study states
    hypotheses (the generic notebook's defaults judge them)."""
    root = path.resolve().parent.parent  # studies/ sits in the repository's root
    # what the header names in the repository is checked where the file sits in one (not in a
    # copy of the file alone)
    here = (root / "oymb" / "analysis").is_dir() and (root / "notebooks").is_dir()
    if not isinstance(table, dict):
        raise StudyHeaderError(f"{path}: study must be a [study] table")
    unknown = sorted(set(table) - KEYS)
    if unknown:
        raise StudyHeaderError(f"{path}: [study] has unknown key {unknown[0]!r}; expected some of "
                               f"{', '.join(sorted(KEYS))}")
    for key in ("kind", "record"):
        if key not in table:
            raise StudyHeaderError(f"{path}: [study] needs {key} (kind: one of {', '.join(KINDS)}; "
                                   "record: its data folder, e.g. 'data/why')")
    kind = table["kind"]
    if kind not in KINDS:
        raise StudyHeaderError(f"{path}: [study] kind {kind!r} is not one of {', '.join(KINDS)}")
    record = _string(path, "record", table["record"], RECORD, "a folder data/NAME")
    notebook = _string(path, "notebook", table.get("notebook", DEFAULT_NOTEBOOK), NOTEBOOK,
                       "a notebook notebooks/NAME.ipynb")
    if here and not (root / notebook).is_file():
        there = sorted(p.name for p in (root / "notebooks").glob("*.ipynb"))
        raise StudyHeaderError(f"{path}: [study] notebook {notebook!r} does not exist; the notebooks "
                               f"are {', '.join(there)}")
    target = _string(path, "target", table.get("target", path.stem), NAME,
                     "a make target of lower-case letters, digits and dashes")
    prefix = _string(path, "prefix", table.get("prefix", target.replace("-", "_")), STEM,
                     "a name of lower-case letters, digits and underscores")
    generic = notebook == DEFAULT_NOTEBOOK
    standard = [*STANDARD_ANALYSES, *[HYPOTHESES] * judged] if generic else []
    analyses = _strings(path, "analyses", table.get("analyses", standard), ANALYSIS,
                        "a function of oymb.analysis as module.function, e.g. 'why.why_table'")
    for named in analyses:
        module, function = ANALYSIS.match(named).groups()
        source = root / "oymb" / "analysis" / f"{module}.py"
        if not here:
            continue
        if not source.is_file():
            there = sorted(p.stem for p in source.parent.glob("[a-z]*.py"))
            raise StudyHeaderError(f"{path}: [study] analyses {named!r}: no module oymb.analysis.{module}; "
                                   f"expected one of {', '.join(there)}")
        defined = analysis_functions(source)
        if function not in defined:
            raise StudyHeaderError(f"{path}: [study] analyses {named!r}: oymb.analysis.{module} has no "
                                   f"function {function!r}; it has {', '.join(defined)}")
    own = re.compile(rf"^{prefix}(_[a-z0-9_]+)?$")
    standard = [f"{prefix}_{t}" for t in (*STANDARD_TABLES, *["hypotheses"] * judged)] if generic else []
    accepted = f"{prefix!r} or a name {prefix}_..."
    tables = _strings(path, "tables", table.get("tables", standard), own, accepted)
    forest = [f"{prefix}_forest"] if generic else []
    figures = _strings(path, "figures", table.get("figures", forest), own, accepted)
    others = sorted(p.stem for p in path.parent.glob("*.toml") if p != path)
    reads = _strings(path, "reads", table.get("reads", []), NAME, "a study's name")
    for name in reads:
        if here and name != PAPER_RESULTS and name not in others:
            raise StudyHeaderError(f"{path}: [study] reads {name!r}, which is no study beside it; expected "
                                   f"{PAPER_RESULTS!r} or one of {', '.join(others)}")
    retests = table.get("retests", {})
    if not isinstance(retests, dict) or not all(isinstance(v, str) for v in retests.values()):
        raise StudyHeaderError(f"{path}: [study] retests must be a table of cell = \"study/cell\"")
    for cell, earlier in retests.items():
        if cells is not None and cell not in cells:
            raise StudyHeaderError(f"{path}: [study] retests {cell!r}, which is not one of its cells; "
                                   f"expected one of {', '.join(sorted(cells))}")
        found = RETEST.match(earlier)
        if not found or here and found.group(1) not in [*others, path.stem]:
            raise StudyHeaderError(f"{path}: [study] retests {cell} = {earlier!r}: expected 'study/cell' "
                                   f"with study one of {', '.join([*others, path.stem])}")
    return StudyHeader(path, kind, record, notebook, target, prefix, analyses, tables, figures, reads,
                       dict(retests))


def read_header(path: Path | str) -> tuple[StudyHeader | None, dict]:
    """(header, registered): the header of study file ``path`` (None if it has none) and its
    registered content parsed; ``StudyHeaderError`` (one line) for a bad header."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as e:
        raise StudyHeaderError(f"cannot read study file {path}: {e.strerror}") from None
    header, rest = split_header(text)
    try:
        table, registered = tomllib.loads(header), tomllib.loads(rest)
    except tomllib.TOMLDecodeError as e:
        raise StudyHeaderError(f"{path} is not valid TOML: {e}") from None
    if "study" in registered:
        raise StudyHeaderError(f"{path}: the [study] table must open the file and end at its first "
                               "blank line (the rest is the study as registered)")
    if not header:
        return None, registered
    extra = sorted(set(table) - {"study"})
    if extra:
        raise StudyHeaderError(f"{path}: the header holds {extra[0]!r} beside [study]; end the [study] "
                               "table with a blank line")
    cells = registered.get("cells") if not registered.get("grids") else None
    return parse_header(path, table["study"], set(cells) if isinstance(cells, dict) else None,
                        bool(registered.get("hypotheses"))), registered


def study_header(path: Path | str) -> StudyHeader:
    """The checked header of study file ``path``; ``StudyHeaderError`` (one line) if it has none or
    it is bad."""
    found, _ = read_header(path)
    if found is None:
        raise StudyHeaderError(f"{path}: no [study] header; a study file opens with a [study] table "
                               "(kind, record, ...) ended by a blank line")
    return found


def study_headers(folder: Path | str = "studies") -> list[StudyHeader]:
    """The header of every study file in ``folder`` that has one, by file name."""
    if not Path(folder).is_dir():
        raise StudyHeaderError(f"study folder {str(folder)!r} is not a directory; expected one holding "
                               "study files, e.g. studies")
    found = [read_header(p)[0] for p in sorted(Path(folder).glob("*.toml"))]
    return [h for h in found if h is not None]


def listing(folder: Path | str = "studies") -> str:
    """Every study with a header, as a Markdown table: what ``make`` target makes it, its kind, its
    record, its file, how many of its cells retest another study's and its page (README.md's list of
    studies is this table)."""
    rows = ["| make target | kind | record | study file | retests | page |", "|---|---|---|---|---|---|"]
    for h in study_headers(folder):
        page = f"docs/studies/{h.name}.md"
        rows.append(f"| `{h.target}` | {h.kind} | `{h.record}/` | `{h.path.as_posix()}` | "
                    f"{len(h.retests) or ''} | [{page}]({page}) |")
    return "\n".join(rows) + "\n"


# ---- make rules

def _module_file(root: Path, dotted: str) -> Path | None:
    parts = dotted.split(".")
    for candidate in (root.joinpath(*parts).with_suffix(".py"), root.joinpath(*parts, "__init__.py")):
        if candidate.is_file():
            return candidate
    return None


@functools.lru_cache(maxsize=1024)
def _imports(root: Path, source: str) -> tuple[Path, ...]:
    """The package's modules that ``source`` imports (``from oymb.a import b`` names module
    ``oymb/a/b.py`` where it is one, else ``oymb/a.py``); package ``__init__`` files left out.
    Parsed once a process: the studies' notebooks import the same modules."""
    found = []
    for node in ast.walk(ast.parse(source)):
        names = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [f"{node.module}.{a.name}" if _module_file(root, f"{node.module}.{a.name}")
                     else node.module for a in node.names]
        for name in names:
            file = _module_file(root, name) if name.split(".")[0] == "oymb" else None
            if file is not None and file.name != "__init__.py":
                found.append(file)
    return tuple(found)


REGISTRY_FILE = Path("oymb") / "core" / "variants.py"
"""The variants' registry, which a notebook's code may import but whose entries its code file hashes."""


def notebook_code(root: Path, notebook: str, analyses: tuple[str, ...] = ()) -> list[str]:
    """The code a notebook job reads: the modules its code cells import and those of its
    ``analyses``, and, within ``oymb/analysis/``, every module those import in turn (the
    experiments' modules they import are read, not followed: what trains is in the job's code file)."""
    cells = json.loads((root / notebook).read_text())["cells"]
    source = "\n".join("".join(c["source"]) for c in cells if c["cell_type"] == "code")
    python = "\n".join(line for line in source.splitlines() if not line.lstrip().startswith(("%", "!")))
    todo = list(_imports(root, python))
    todo += [root / "oymb" / "analysis" / f"{a.split('.')[0]}.py" for a in analyses]
    seen: set[Path] = set()
    while todo:
        file = todo.pop()
        if file in seen:
            continue
        seen.add(file)
        if file.parent == root / "oymb" / "analysis":
            todo += _imports(root, file.read_text())
    # the registry is read entry by entry, through the job's code file (its variants' entries):
    # adding or changing another variant leaves this notebook current (docs/design.md, "Adding a sampler")
    return sorted(p.relative_to(root).as_posix() for p in seen if p != root / REGISTRY_FILE)


def notebook_defaults(root: Path, notebook: str) -> dict:
    """The papermill parameters a notebook declares, with their defaults (its ``parameters`` cell)."""
    for cell in json.loads((root / notebook).read_text())["cells"]:
        if "parameters" in cell.get("metadata", {}).get("tags", []):
            tree = ast.parse("".join(cell["source"]))
            return {t.id: ast.literal_eval(n.value) for n in tree.body if isinstance(n, ast.Assign)
                    for t in n.targets if isinstance(t, ast.Name)}
    return {}


@dataclass(frozen=True)
class NotebookJob:
    """A study's notebook job, as its header gives it (paths from the repository's root)."""

    name: str
    """Its record, ``data/.make/<name>.json``, and its notebook, ``data/notebooks/<name>.ipynb``."""
    notebook: str
    sources: tuple[str, ...]
    """The files it reads but the cells: the study files and the code its notebook runs."""
    code_file: str
    """The target whose code file (``build/code/<code_file>.txt``) lists the study's training code."""
    data: tuple[str, ...]
    """The folders whose cells it reads: its record's, then those of the studies it reads."""
    results: bool
    """Whether it reads the paper-scale results."""
    outputs: tuple[str, ...]
    """What it writes under the data root."""
    parameters: tuple[str, ...]


def notebook_job(header: StudyHeader, headers: dict[str, StudyHeader]) -> NotebookJob:
    """The notebook job of study ``header`` (``headers``: every study beside it, by name):
    ``StudyHeaderError`` where it reads a study that has no header (its record unknown)."""
    folder = header.path.resolve().parent
    root = folder.parent
    file = f"{folder.name}/{header.name}.toml"  # from the repository's root, where make runs
    others = [r for r in header.reads if r != PAPER_RESULTS]
    for name in others:
        if name not in headers:
            raise StudyHeaderError(f"{header.path}: [study] reads {name!r}, whose file has no [study] header "
                                   f"(no record to read); expected one of {', '.join(sorted(headers))}")
    parameters = ["-p", "root", "data", "-p", "study", file, "-p", "out", header.record]
    if notebook_defaults(root, header.notebook).get("prefix", header.prefix) != header.prefix:
        parameters += ["-p", "prefix", header.prefix]
    return NotebookJob(header.prefix, header.notebook,
                       (file, *(f"{folder.name}/{r}.toml" for r in others),
                        *notebook_code(root, header.notebook, header.analyses)),
                       header.target, (header.record, *(headers[r].record for r in others)),
                       PAPER_RESULTS in header.reads, tuple(header.writes), tuple(parameters))


def rules(folder: Path | str = "studies") -> str:
    """The make rules of every study in ``folder`` (those whose target is not ``reproduce``): its
    target (train, render, then bring the findings and REPORT.md's tables up to date: ``make
    findings``), and its notebook job (``notebook_job``), whose inputs (the
    notebook, the study files it reads, the code, the cells) and outputs (its tables and figures)
    are derived from its header. Uses the Makefile's ``job``, ``study_data`` and ``PAPER_RESULTS``;
    the code files it names are ``write_code_files``'."""
    folder = Path(folder)
    headers = {h.name: h for h in study_headers(folder)} if folder.is_dir() else {}  # a copy without studies
    out = ["# made by oymb/experiments/studies.py from the headers of studies/*.toml: do not edit"]
    made = [h for h in headers.values() if h.target != PIPELINE]
    for key in ("target", "prefix", "record"):
        taken: dict[str, StudyHeader] = {}
        for h in made:
            value = getattr(h, key)
            if key != "record" and (value in RESERVED or value.startswith("task-")):
                raise StudyHeaderError(f"{h.path}: [study] {key} {value!r} is one of the Makefile's own; "
                                       f"expected another than {', '.join(sorted(RESERVED))} or task-*")
            if value in taken:
                raise StudyHeaderError(f"{h.path}: [study] {key} {value!r} is {taken[value].path}'s too; "
                                       "each study needs its own")
            taken[value] = h
    out.append(f"STUDY_TARGETS := {' '.join(h.target for h in made)}")
    out.append(".PHONY: $(STUDY_TARGETS)")
    for h in made:
        job = notebook_job(h, headers)
        file = job.sources[0]
        train = "--record" if h.kind == "confirmatory" else "$(STUDY_ARGS)"
        inputs = [file, *job.sources[1:], f"build/code/{job.code_file}.txt",
                  *(f"$(call study_data,{d})" for d in job.data), *(["$(PAPER_RESULTS)"] * job.results)]
        out += ["", f"# {h.kind}: {file}, into {h.record}",
                f"{h.target}: | $(STAMP)",
                f"\t$(PY) -m oymb study {file} --out {h.record} {train}",
                f"\t$(MAKE) data/notebooks/{job.name}.ipynb",
                "\t$(MAKE) findings",
                f"$(eval $(call job,data,{job.name},{job.notebook},{' '.join(inputs)},"
                f"{' '.join(job.outputs)},{' '.join(job.parameters)}))"]
    return "\n".join(out) + "\n"


def write_rules(path: Path, folder: Path | str = "studies") -> Path:
    """``rules(folder)`` at ``path``, rewritten only if it changed (make reads it on every run)."""
    text = rules(folder)
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path


GENERAL_CODE_FILES = {"lockstep-paper": (("her", "oymb"), False), "lockstep-all": (None, False),
                      "entries-paper": (("her", "oymb"), True)}
"""The Makefile's own code files, each (variants, their registry entries alone): the paper
pipeline's training code, any lockstep job's (the smoke study's) and the paper's registry entries
(what its report names)."""


def write_code_files(folder: Path | str = "studies", out: Path | str = "build/code") -> list[Path]:
    """Every code file make reads (``oymb/experiments/provenance.py``): the general ones and each
    study's (the variants its cells name), each rewritten only if it changed. One process for all,
    so that reading the Makefile costs one Python start, not one per study."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("_provenance", Path(__file__).with_name("provenance.py"))
    provenance = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(provenance)  # as a script does: the standard library only
    out = Path(out)
    written = [provenance.write_code_file(out / f"{name}.txt", variants, entries_only)
               for name, (variants, entries_only) in GENERAL_CODE_FILES.items()]
    folder = Path(folder)
    for h in study_headers(folder) if folder.is_dir() else ():
        if h.target != PIPELINE:
            try:
                written.append(provenance.write_code_file(out / f"{h.target}.txt",
                                                          provenance.study_variants(h.path) or None))
            except ValueError as e:  # an unknown variant: one line, naming the study
                raise StudyHeaderError(f"{h.path}: {e}") from None
    return written


def main(argv: list[str]) -> int:
    try:
        if len(argv) == 2 and argv[0] == "rules":
            write_code_files(out=Path(argv[1]).parent / "code")  # first: a bad study writes no rules
            print(write_rules(Path(argv[1])))
            return 0
        if argv == ["list"]:
            print(listing(), end="")
            return 0
    except StudyHeaderError as e:
        print(e, file=sys.stderr)
        return 2
    print("usage: studies.py rules FILE | studies.py list", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
