"""The changing-swarm levels of ``sweep-churn``: UAVs that take off late or land early.

At level ``k`` every mission has ``k`` late joiners and ``k`` early leavers
(``scenario.mission.late_joiners`` and ``early_leavers``, drawn per mission from its seed;
MODEL.md "A changing swarm"). MAPPO-RBHR-CKM trained on the whole swarm (the paper's
missions) flies its selected and final models at every level without retraining
(``Experiment.transfers``); a second MAPPO-RBHR-CKM arm trains at the heavy level
(:data:`TRAINED_LEVEL`) and flies at every other level too; AO-Joint-CSI flies each level as
an arm of its own (the results: :mod:`.churn`). An arm's label is ``<method>:churn<k>``
(the whole swarm, ``k = 0``, is the method's plain label). This module imports nothing of
the registry, which builds the arms from :func:`arm_specs`.
"""

from __future__ import annotations

import re

__all__ = [
    "CHURN_TRAINED",
    "LEVELS",
    "TRAINED_LEVEL",
    "WHOLE",
    "arm_specs",
    "churn_overrides",
    "level_of",
    "parse_label",
    "trained_label",
    "transfers",
]

LEVELS: dict[str, tuple[int, ...]] = {
    "paper": (0, 2, 4, 8),
    "swarm20": (0, 2, 4, 8),
    "quick": (0, 1, 2),
}
"""The levels ``k`` of each configuration profile: ``k`` joiners and ``k`` leavers per
mission (20 UAVs: up to 16 of them change; 5 UAVs: up to 4)."""

TRAINED_LEVEL: dict[str, int] = {"paper": 4, "swarm20": 4, "quick": 1}
"""The level the churn-trained arm trains at (8 of 20 UAVs change in every mission)."""

WHOLE = "mappo-rbhr-ckm"
"""The arm trained on the whole swarm, flown at every level."""
CHURN_TRAINED = "mappo-rbhr-ckm:churn"
"""The prefix of the arm trained at :data:`TRAINED_LEVEL` (``mappo-rbhr-ckm:churn4``)."""
_AO = "ao-joint-csi"
_LABEL = re.compile(r"^(?P<method>[a-z0-9-]+):churn(?P<k>\d+)$")


def churn_overrides(level: int) -> tuple[str, ...]:
    """``key=value`` overrides of ``level`` joiners and ``level`` leavers per mission.

    :raises ValueError: a negative level (the message names the keys).
    """
    if level < 0:
        raise ValueError(
            f"scenario.mission.late_joiners, early_leavers: a level must be >= 0, got {level}"
        )
    return (f"scenario.mission.late_joiners={level}", f"scenario.mission.early_leavers={level}")


def trained_label(profile: str) -> str:
    """The label of the arm trained at :data:`TRAINED_LEVEL` (``mappo-rbhr-ckm:churn4``)."""
    return f"{CHURN_TRAINED}{TRAINED_LEVEL[profile]}"


def transfers(profile: str, label: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``(suffix, overrides)`` of the levels a learned run ``label`` also flies its models at
    (``Experiment.transfers``): ``churn<k>`` for every level of :data:`LEVELS` but its own."""
    own = level_of(label)
    return tuple((f"churn{k}", churn_overrides(k)) for k in LEVELS[profile] if k != own)


def arm_specs(profile: str) -> tuple[tuple[str, str, str, tuple[str, ...]], ...]:
    """``(label, variant, kind, overrides)``: the whole-swarm and the churn-trained learned
    arms, then AO-Joint-CSI at every level."""
    k_train = TRAINED_LEVEL[profile]
    learned = (
        (WHOLE, WHOLE, "learned", ()),
        (trained_label(profile), WHOLE, "learned", churn_overrides(k_train)),
    )
    ao = tuple(
        (_AO if k == 0 else f"{_AO}:churn{k}", _AO, "ao", churn_overrides(k) if k else ())
        for k in LEVELS[profile]
    )
    return learned + ao


def level_of(label: str) -> int:
    """The level an arm's own runs fly at: ``k`` of ``:churn<k>``, 0 for a plain label."""
    parsed = parse_label(label)
    return 0 if parsed is None else parsed[1]


def parse_label(label: str) -> tuple[str, int] | None:
    """``ao-joint-csi:churn4`` -> ``("ao-joint-csi", 4)``; None for another label."""
    m = _LABEL.match(label)
    return None if m is None else (m.group("method"), int(m.group("k")))
