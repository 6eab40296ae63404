"""The variant registry: one entry per variant, in the order tables and figures show them.

A variant is what a job trains besides the shared DQN + HER machinery: the sampler that picks
its minibatches (docs/design.md, "Samplers"), and where it has one its Stable-Baselines3 replay
buffer. The trainer, the SB3 runners, the reference agent's tests, the study, the reports and
the plots ask this table; nothing else names a variant. This file holds the entries and the
lookups over them (which decide no number): a result's fingerprint holds its own variants' entries,
not the file (docs/design.md, "Adding a sampler").
"""

from oymb.core.registry import Variant, lookup

ENTRIES = (
    Variant("her", "HER", "oymb.core.samplers.her:UniformSampler",
            sb3_buffer="stable_baselines3.her.her_replay_buffer:HerReplayBuffer"),
    Variant("oymb", "HER + OYMB", "oymb.core.samplers.oymb:OYMBSampler",
            sb3_buffer="oymb.integrations.sb3:OYMBReplayBuffer",
            sb3_settings=("lam", "delta", "lam_limit", "real_split")),
    Variant("per", "HER + PER", "oymb.core.samplers.per:PrioritisedSampler"),
    Variant("oymb-per", "HER + OYMB + PER", "oymb.core.samplers.oymb_per:OYMBPrioritisedSampler"),
    Variant("oymb-goals", "HER + OYMB per goal", "oymb.core.samplers.oymb_goals:OYMBGoalsSampler"),
    Variant("oymb-real", "HER + OYMB, real pool only", "oymb.core.samplers.oymb_real:OYMBRealSampler",
            sb3_buffer="oymb.integrations.sb3_pools:OYMBRealReplayBuffer",
            sb3_settings=("lam", "delta", "lam_limit", "real_split")),
    Variant("oymb-her", "HER + OYMB, relabelled pool only", "oymb.core.samplers.oymb_her:OYMBHerSampler",
            sb3_buffer="oymb.integrations.sb3_pools:OYMBHerReplayBuffer",
            sb3_settings=("lam", "delta", "lam_limit")),
    Variant("oymb-capped", "HER + OYMB, capped at 2x HER's share",
            "oymb.core.samplers.oymb_capped:OYMBCappedSampler",
            sb3_buffer="oymb.integrations.sb3_capped:OYMBCappedReplayBuffer",
            sb3_settings=("lam", "delta", "lam_limit", "real_split")),
)
DEFAULT_VARIANTS = ("her", "oymb")
BASELINE = "her"
"""The variant every other one is compared against unless a comparison names another."""

VARIANTS: dict[str, Variant] = {v.name: v for v in ENTRIES}


def get_variant(name: str) -> Variant:
    """The variant called ``name``; an unknown name raises ``ValueError`` listing the valid ones."""
    return lookup(VARIANTS, name)


def register(variant: Variant) -> None:
    """Add ``variant`` to the registry at run time (a sampler of one's own package or notebook,
    reading settings that are declared already; a new setting needs an entry in ``ENTRIES``)."""
    if variant.name in VARIANTS:
        raise ValueError(f"variant {variant.name!r} is registered already")
    unknown = [o.name for o in variant.options if o.name not in _declared()]
    if unknown:
        raise ValueError(f"variant {variant.name!r} declares setting {unknown[0]!r}, which no entry of "
                         "oymb/core/variants.py declares: add its entry there")
    VARIANTS[variant.name] = variant


def _declared() -> set[str]:
    return {o.name for v in ENTRIES for o in v.options}
