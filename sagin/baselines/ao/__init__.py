"""The AO baselines with perfect CSI (Sec. V-B): :mod:`.policy` (the per-slot alternating
optimization and its variants) and ``python -m sagin.baselines.ao`` (:mod:`.__main__`)."""

from sagin.baselines.ao.policy import (
    AO_VARIANTS,
    AOCounters,
    AOPolicy,
    AOVariant,
    evaluate_ao,
    get_ao_variant,
    link_layer_multiplications,
)

__all__ = [
    "AO_VARIANTS",
    "AOCounters",
    "AOPolicy",
    "AOVariant",
    "evaluate_ao",
    "get_ao_variant",
    "link_layer_multiplications",
]
