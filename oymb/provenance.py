"""Provenance: the training-code fingerprint, the git commit and the versions a result was made with.

Run as a script (``python oymb/provenance.py``) it lists the training sources, one per line,
for the Makefile; that path imports nothing but the standard library.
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

PACKAGE_DIR = Path(__file__).resolve().parent
TRAINING_ROOT = "trainer"
"""The module whose code, with everything it imports from ``oymb``, decides a training result."""
VERSIONED_PACKAGES = ("oymb", "torch", "gymnasium", "numpy", "pandas", "box2d")


def _oymb_imports(path: Path) -> set[str]:
    """The ``oymb`` modules that the source file ``path`` imports (as module names)."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        found.update(n.split(".", 1)[1] for n in names if n.startswith("oymb.") and
                     (PACKAGE_DIR / f"{n.split('.', 1)[1]}.py").exists())
    return found


def module_sources(root: str) -> list[Path]:
    """The package's ``__init__`` (run on every import) and module ``root`` with every ``oymb``
    module it imports, directly or not."""
    seen, todo = set(), [root, "__init__"]
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(_oymb_imports(PACKAGE_DIR / f"{name}.py"))
    return sorted(PACKAGE_DIR / f"{name}.py" for name in seen)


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
