"""Provenance: a result's code fingerprint, the git commit and the versions it was made with.

A result's code is its runner's (the trainer, or an SB3 runner, with what they import from
``oymb``) and its own variants': each variant's registry entry and its sampler's module with
what that imports. The registry's file (``oymb/core/variants.py``) is hashed entry by entry,
never whole, and the trainer imports no sampler, so adding or changing one variant leaves every
other variant's results as they were (docs/design.md, "Adding a sampler").

``write_code_file`` writes, for the Makefile, a *code file*: one line per source of a job's code
with its SHA-256 and one per variant entry, rewritten only when they change, so a notebook job
that reads it reruns exactly when its code does. ``oymb/experiments/studies.py rules`` writes
every one make reads, loading this file by its path: that path imports nothing but the
standard library.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import importlib.util
import os
import platform
import subprocess
import sys
import tomllib
from importlib import metadata
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]
TRAINING_ROOT = "training.trainer"
"""The module (its name under ``oymb``) whose code, with everything it imports from ``oymb``
and its variants' samplers, decides a training result."""
REGISTRY = "core.variants"
"""The registry's module: hashed as the entries of a job's variants, not as a file."""
DEFAULT_VARIANTS = ("her", "oymb")
VERSIONED_PACKAGES = ("oymb", "torch", "gymnasium", "numpy", "pandas", "box2d")


def _source(name: str) -> Path | None:
    """The source of module ``oymb.<name>`` (a subpackage's ``__init__.py``), if it has one."""
    path = PACKAGE_DIR.joinpath(*name.split("."))
    return next((p for p in (path.with_name(f"{path.name}.py"), path / "__init__.py") if p.is_file()), None)


def _oymb_imports(path: Path) -> set[str]:
    """The ``oymb`` modules that the source file ``path`` imports (as module names under ``oymb``).
    A module it imports that has no source here (an old flat name such as ``oymb.config``) is an error:
    the walk would miss the code behind it."""
    return set(_imports_of_text(str(path), path.read_text()))


@functools.lru_cache(maxsize=1024)
def _imports_of_text(path: str, text: str) -> frozenset[str]:
    """``_oymb_imports`` of a file's text, parsed once a process: make's one process writes
    every code file, walking the same sources for each."""
    found = set()
    for node in ast.walk(ast.parse(text, path)):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            modules, names = [node.module], [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            modules, names = [a.name for a in node.names], []
        else:
            continue
        for n in modules + names:
            if n.startswith("oymb."):
                if _source(n.split(".", 1)[1]):
                    found.add(n.split(".", 1)[1])
                elif n in modules:
                    raise ImportError(f"{path} imports {n}, which has no source here (an old name?)")
    return frozenset(found)


def module_sources(root: str) -> list[Path]:
    """The package's ``__init__`` (run on every import) and module ``root`` (its name under
    ``oymb``, e.g. ``training.trainer``) with every ``oymb`` module it imports, directly or not,
    and the ``__init__`` of each subpackage they are in."""
    seen, todo = set(), [root, "__init__"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_oymb_imports(_source(name)))
            todo.extend(name.rsplit(".", up)[0] for up in range(1, name.count(".") + 1))
    return sorted(_source(name) for name in seen)


def registry_entries() -> dict[str, ast.Call]:
    """The registry's entries by name: each ``Variant(...)`` call of its file, as written."""
    tree = ast.parse(_source(REGISTRY).read_text())
    return {node.args[0].value: node for node in ast.walk(tree)
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "Variant"
            and node.args and isinstance(node.args[0], ast.Constant)}


def entry_module(entry: ast.Call, field: str) -> str | None:
    """The module (its name under ``oymb``) of an entry's ``sampler`` or ``sb3_buffer``, where it
    is one of the package's."""
    given = dict(zip(("name", "label", "sampler"), entry.args)) | {k.arg: k.value for k in entry.keywords}
    value = ast.literal_eval(given[field]) if field in given else None
    module = value.partition(":")[0] if isinstance(value, str) else ""
    return module.split(".", 1)[1] if module.startswith("oymb.") else None


def code_parts(root: str, variants: tuple[str, ...] | None = None, field: str = "sampler",
               ) -> tuple[list[Path], list[str]]:
    """The sources of a job's code and its variants' entries (as written): ``module_sources(root)``
    but the registry's file, and for each of ``variants`` (default: all registered) its entry and
    the sources of the module its ``field`` names."""
    entries = registry_entries()
    live = getattr(sys.modules.get(f"oymb.{REGISTRY}"), "VARIANTS", {})  # and those registered at run time
    unknown = [v for v in variants or () if v not in entries and v not in live]
    if unknown:
        raise ValueError(f"unknown variant {unknown[0]!r}; expected one of: {', '.join(entries)}")
    sources, texts = set(module_sources(root)), []
    for name in (variants if variants is not None else entries):
        if name in entries:
            module = entry_module(entries[name], field)
            sources.update(module_sources(module) if module else ())
            texts.append(ast.unparse(entries[name]))
        else:  # registered at run time: its entry as it is, and its module's own file
            entry = live[name]
            texts.append(repr(entry))
            point = getattr(entry, field)
            if point:
                origin = importlib.util.find_spec(point.partition(":")[0]).origin
                sources.add(Path(origin))
    sources.discard(_source(REGISTRY))
    return sorted(sources), texts


def training_sources(variants: tuple[str, ...] | None = None) -> list[Path]:
    """The sources that decide a lockstep result of ``variants`` (default: any variant)."""
    return code_parts(TRAINING_ROOT, variants)[0]


def sources_fingerprint(root: str, packages: tuple[str, ...] = (), variants: tuple[str, ...] | None = (),
                        field: str = "sampler") -> str:
    """A hash of ``code_parts(root, variants, field)`` and the installed versions of ``packages``."""
    digest = hashlib.sha256()
    sources, entries = code_parts(root, variants, field)
    for source in sources:
        inside = source.is_relative_to(PACKAGE_DIR)  # a run-time plugin's module: its file name
        digest.update((source.relative_to(PACKAGE_DIR).as_posix() if inside else source.name).encode())
        digest.update(source.read_bytes())
    for entry in entries:
        digest.update(entry.encode())
    for package in packages:
        digest.update(f"{package}=={metadata.version(package)}".encode())
    return digest.hexdigest()[:16]


def code_fingerprint(variants: tuple[str, ...] = DEFAULT_VARIANTS) -> str:
    """A hash of the trainer's sources and those of ``variants``: results and checkpoints from
    other training code don't match, and editing anything else (reports, plots, the CLI, another
    variant's sampler) leaves it as it is."""
    return sources_fingerprint(TRAINING_ROOT, variants=tuple(variants))


def study_variants(path: Path | str) -> tuple[str, ...]:
    """Every variant a study file's cells name, read as text (a cell naming none trains the
    default ones)."""
    data = tomllib.loads(Path(path).read_text())
    default = data.get("defaults", {}).get("variants", list(DEFAULT_VARIANTS))
    named = [cell.get("variants", default) for cell in data.get("cells", {}).values()]
    for grid in data.get("grids", {}).values():
        named += grid.get("product", {}).get("variants", [grid.get("variants", default)])
    return tuple(dict.fromkeys(v for names in named for v in names))


def write_code_file(path: Path, variants: tuple[str, ...] | None, entries_only: bool = False) -> Path:
    """The code file of a lockstep job of ``variants`` at ``path`` (``entries_only``: their registry
    entries alone, what a notebook that names and colours them reads), rewritten only if it changed."""
    sources, entries = code_parts(TRAINING_ROOT, variants)
    sources = [] if entries_only else sources
    root = PACKAGE_DIR.parent
    text = "".join(f"{hashlib.sha256(s.read_bytes()).hexdigest()}  {s.relative_to(root).as_posix()}\n"
                   for s in sources) + "".join(f"entry  {e}\n" for e in entries)
    if not path.exists() or path.read_text() != text:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return path


def git_commit() -> str:
    """The repository's commit, with ``-dirty`` when the ``oymb`` sources have local changes."""
    def git(*args: str) -> str:
        return subprocess.run(
            ["git", *args], cwd=PACKAGE_DIR, capture_output=True, text=True, check=True
        ).stdout.strip()

    try:
        commit = git("rev-parse", "HEAD")
        dirty = git("status", "--porcelain", "--", str(PACKAGE_DIR))
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return commit + ("-dirty" if dirty else "")


def versions() -> dict[str, str]:
    found = {}
    for name in VERSIONED_PACKAGES:
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def provenance() -> dict:
    """Where and with what a result was made: the commit, versions, machine, its CPU (model and
    instruction sets) and the float kernels in force (``oymb.kernels``)."""
    import torch

    from oymb.kernels import cpu, kernel_settings

    return {
        "git_commit": git_commit(),
        "versions": versions(),
        "python": platform.python_version(),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
            "cpu": cpu(),
        },
        "kernels": kernel_settings(),
    }

