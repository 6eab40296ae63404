"""What a variant is: its entry in the registry (``oymb/core/variants.py``) and the settings its
sampler declares.

An entry names its sampler by import path (``"module:Class"``, as Gymnasium's ``entry_point``
does), so the registry imports no sampler and a result's code fingerprint holds its own
variant's sampler alone (``oymb.experiments.provenance``; docs/design.md, "Adding a sampler").
A sampler declares its settings (``Option``) on its class; the config's fields, the command
line's flags, a study cell's keys and their checks are made from those declarations.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache

TASK = "task"
"""An ``Option``'s default meaning "the task table's value of the same name"."""


@dataclass(frozen=True)
class Option:
    """A setting a sampler reads: ``kind`` is ``number`` (a finite float; 8 and 8.0 are one
    value), ``positive``, ``count`` or ``choice`` (of ``choices``); ``check`` is what else its
    value must satisfy, ``accepts`` says it in words after "must" ("lie in [0, 1]")."""

    name: str
    kind: str
    default: object
    doc: str
    check: Callable[[object], bool] | None = None
    accepts: str = ""
    choices: tuple | None = None

    def validate(self, value) -> None:
        """``ValueError`` naming the value and what is accepted, unless ``value`` is one."""
        if self.kind == "number":
            if not isinstance(value, int | float) or isinstance(value, bool) or not math.isfinite(value):
                raise ValueError(f"{self.name} must be a finite number, got {value!r}")
        elif self.kind in ("positive", "count"):
            least = 1 if self.kind == "positive" else 0
            if not isinstance(value, int) or isinstance(value, bool) or value < least:
                raise ValueError(f"{self.name} must be a {'positive' if least else 'non-negative'} "
                                 f"integer, got {value!r}")
        elif self.kind == "choice" and value not in self.choices:
            raise ValueError(f"{self.name} must be one of {self.choices}, got {value!r}")
        if self.check is not None and not self.check(value):
            raise ValueError(f"{self.name} must {self.accepts}, got {value!r}")

    def canonical(self, value):
        """The value as an identity holds it: a number as a float."""
        return float(value) if self.kind == "number" and value is not None else value


@dataclass(frozen=True)
class Variant:
    """One entry of the registry."""

    name: str
    label: str
    """How figures and tables name it."""
    sampler: str | None
    """Its lockstep sampler, ``"module:Class"`` (None: it has no lockstep form)."""
    sb3_buffer: str | None = None
    """Its Stable-Baselines3 replay buffer, ``"module:Class"`` (None: no SB3 form)."""
    sb3_settings: tuple[str, ...] = ()
    """The ``SB3Config`` settings its SB3 buffer reads (the others do not enter its identity)."""
    reference: str = ""
    """Why the reference agent does not implement it, if it does not (tests/test_reference.py
    requires a reference case or this)."""

    @property
    def sampler_class(self):
        if self.sampler is None:
            raise ValueError(f"variant {self.name!r} has no lockstep sampler (it runs in "
                             "Stable-Baselines3 cells only)")
        return load(self.sampler)

    @property
    def options(self) -> tuple[Option, ...]:
        """The settings its lockstep sampler declares."""
        return tuple(self.sampler_class.settings) if self.sampler else ()

    @property
    def settings(self) -> tuple[str, ...]:
        """The names of ``options``: the only sampler settings its runs depend on."""
        return tuple(o.name for o in self.options)

    @property
    def prioritised(self) -> bool:
        """Whether its minibatches carry importance weights (and its rows their mean and beta)."""
        return bool(self.sampler) and self.sampler_class.prioritised

    @property
    def module(self) -> str | None:
        """Its sampler's module, as a name under ``oymb`` where it is one of the package's."""
        return self.sampler.partition(":")[0] if self.sampler else None


@cache
def load(entry_point: str):
    """The object an entry point ``"package.module:Name"`` names."""
    module, _, name = entry_point.partition(":")
    return getattr(importlib.import_module(module), name)


def all_options(variants) -> dict[str, Option]:
    """Every setting the lockstep samplers of ``variants`` declare, by name, in registry order;
    ``ValueError`` where two declare one name differently."""
    found: dict[str, Option] = {}
    for variant in variants:
        for option in variant.options:
            if found.setdefault(option.name, option) != option:
                raise ValueError(f"setting {option.name!r} is declared differently by variant "
                                 f"{variant.name!r} and another sampler; declare it once and share it")
    return found


def lookup(table: dict[str, Variant], name: str) -> Variant:
    try:
        return table[name]
    except (KeyError, TypeError):
        raise ValueError(f"unknown variant {name!r}; expected one of: {', '.join(table)}") from None
