"""The modules' old names, from when the package was one folder: ``oymb.config`` is
``oymb.training.config``, the same module object, imported only when first asked for.

``install`` (run by ``oymb/__init__.py``) puts a finder first on ``sys.meta_path`` that answers
for the old dotted names alone, so ``from oymb.config import TrainConfig`` and
``import oymb.run`` keep working; ``attribute`` is the package's ``__getattr__``, so
``oymb.trainer`` after ``import oymb`` does too. The package's own code uses the new names
(tests/test_aliases.py checks), which the training fingerprint's walk of imports
(``oymb.experiments.provenance``) reads. Standard library only: ``import oymb`` stays light.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from types import ModuleType

OLD_NAMES = {
    "robo": "envs.robo", "goal_envs": "envs.goal_envs", "tasks": "envs.tasks",
    "buffer": "core.buffer", "sampler": "core.sampler", "per": "core.per", "variants": "core.variants",
    "schedules": "core.schedules", "dqn_stack": "core.agent",
    "config": "training.config", "trainer": "training.trainer", "env_group": "training.env_group",
    "episodes": "training.episodes", "divergence": "training.divergence", "heap": "training.heap",
    "reference": "training.reference",
    "run": "experiments.run", "checkpoint": "experiments.checkpoint", "lock": "experiments.lock",
    "study": "experiments.study", "result_files": "experiments.result_files",
    "provenance": "experiments.provenance", "jobs": "experiments.jobs",
    "sb3_runner": "experiments.sb3_runner", "freshness": "experiments.freshness",
    "report": "analysis.report", "stats": "analysis.stats", "plots": "analysis.plots",
    "paper": "analysis.paper", "study_report": "analysis.study_report",
    "diagnostics": "analysis.diagnostics", "sb3_plots": "analysis.sb3_plots",
    "sb3": "integrations.sb3",
}
"""Each old module name (under ``oymb``) and the module it now is (under ``oymb``)."""


class OldNames(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports ``oymb.<old name>`` as the module it now is."""

    def find_spec(self, fullname: str, path=None, target=None):
        package, _, name = fullname.partition(".")
        if package == "oymb" and name in OLD_NAMES:
            return importlib.util.spec_from_loader(fullname, self)
        return None

    def create_module(self, spec):
        return None  # a placeholder, replaced by the module itself in exec_module

    def exec_module(self, module: ModuleType) -> None:
        # the import system hands back what sys.modules holds under the name once this returns
        new = OLD_NAMES[module.__name__.partition(".")[2]]
        sys.modules[module.__name__] = importlib.import_module(f"oymb.{new}")


def install() -> None:
    if not any(isinstance(finder, OldNames) for finder in sys.meta_path):
        sys.meta_path.insert(0, OldNames())


def attribute(name: str) -> ModuleType:
    """``oymb.<old name>`` as an attribute of the package (its module ``__getattr__``)."""
    if name in OLD_NAMES:
        return importlib.import_module(f"oymb.{name}")
    raise AttributeError(f"module 'oymb' has no attribute {name!r}")
