"""Provenance: the training-code fingerprint, the git commit and the versions a result was made with.

Run as a script (``python oymb/experiments/provenance.py``) it lists the training sources, one per
line, for the Makefile; that path imports nothing but the standard library.
"""

from __future__ import annotations

import ast
import hashlib
import os
import platform
import subprocess
import sys
from importlib import metadata
from pathlib import Path

PACKAGE_DIR = Path(__file__).resolve().parents[1]
TRAINING_ROOT = "training.trainer"
"""The module (its name under ``oymb``) whose code, with everything it imports from ``oymb``,
decides a training result."""
VERSIONED_PACKAGES = ("oymb", "torch", "gymnasium", "numpy", "pandas", "box2d")


def _source(name: str) -> Path | None:
    """The source of module ``oymb.<name>`` (a subpackage's ``__init__.py``), if it has one."""
    path = PACKAGE_DIR.joinpath(*name.split("."))
    return next((p for p in (path.with_name(f"{path.name}.py"), path / "__init__.py") if p.is_file()), None)


def _oymb_imports(path: Path) -> set[str]:
    """The ``oymb`` modules that the source file ``path`` imports (as module names under ``oymb``).
    A module it imports that has no source here (an old name, ``oymb/_aliases.py``) is an error:
    the walk would miss the code behind it."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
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
    return found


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


def training_sources() -> list[Path]:
    """The training root's sources (``module_sources``): the code that decides a result."""
    return module_sources(TRAINING_ROOT)


def sources_fingerprint(root: str, packages: tuple[str, ...] = ()) -> str:
    """A hash of ``module_sources(root)`` and the installed versions of ``packages``."""
    digest = hashlib.sha256()
    for source in module_sources(root):
        digest.update(source.relative_to(PACKAGE_DIR).as_posix().encode())
        digest.update(source.read_bytes())
    for package in packages:
        digest.update(f"{package}=={metadata.version(package)}".encode())
    return digest.hexdigest()[:16]


def code_fingerprint() -> str:
    """A hash of the training sources: results and checkpoints from other training code don't
    match, and editing anything else (reports, plots, the CLI) leaves it as it is."""
    return sources_fingerprint(TRAINING_ROOT)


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
    """Where and with what a result was made."""
    import torch

    return {
        "git_commit": git_commit(),
        "code_fingerprint": code_fingerprint(),
        "versions": versions(),
        "python": platform.python_version(),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpus": os.cpu_count(),
            "torch_threads": torch.get_num_threads(),
        },
    }


if __name__ == "__main__":
    root = PACKAGE_DIR.parent
    sys.stdout.write("".join(f"{p.relative_to(root).as_posix()}\n" for p in training_sources()))
