"""The variant registry: each variant's name, its sampler and the settings it depends on.

A variant is what a job trains besides the shared DQN + HER machinery: the sampler that picks
its minibatches (docs/design.md, "Samplers"). The trainer, the reference agent, the study, the
reports and the plots ask this table; nothing else names a variant. Adding a sampler is a new
class (``oymb.core.sampler`` shows the interface) and one entry here (docs/design.md, "Adding a
sampler").
"""

from __future__ import annotations

from dataclasses import dataclass

from oymb.core.per import OYMBPrioritisedSampler, PrioritisedSampler
from oymb.core.sampler import OYMBGoalsSampler, OYMBSampler, Sampler, UniformSampler

SAMPLER_SETTINGS = ("lam", "delta", "lam_limit", "per_alpha", "per_beta", "per_eps")
"""The config fields that only some samplers read; a variant lists the ones it depends on."""


@dataclass(frozen=True)
class Variant:
    name: str
    label: str
    """How figures and tables name it."""
    sampler: type[Sampler]
    settings: tuple[str, ...]
    """The entries of ``SAMPLER_SETTINGS`` its runs depend on (a study shares an arm's runs
    between cells that differ only in the others)."""

    @property
    def prioritised(self) -> bool:
        """Whether its minibatches carry importance weights (and its rows their mean and beta)."""
        return self.sampler.prioritised


_LAMBDA = ("lam", "delta", "lam_limit")
_PER = ("per_alpha", "per_beta", "per_eps")

VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("her", "HER", UniformSampler, ()),
        Variant("oymb", "HER + OYMB", OYMBSampler, _LAMBDA),
        Variant("per", "HER + PER", PrioritisedSampler, _PER),
        Variant("oymb-per", "HER + OYMB + PER", OYMBPrioritisedSampler, _LAMBDA + _PER),
        Variant("oymb-goals", "HER + OYMB per goal", OYMBGoalsSampler, _LAMBDA),
    )
}
"""Every variant, in the order tables and figures show them."""

DEFAULT_VARIANTS: tuple[str, ...] = ("her", "oymb")
BASELINE = "her"
"""The variant every other one is compared against unless a comparison names another."""


def get_variant(name: str) -> Variant:
    """The variant called ``name``; an unknown name raises ``ValueError`` listing the valid ones."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown variant {name!r}; expected one of: {', '.join(VARIANTS)}") from None
