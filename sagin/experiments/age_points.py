"""The changes of the world in ``sweep-map-age`` (a map that ages; :mod:`.map_age`).

The learned arms train in the world the map was measured in, then fly their selected and
final models after the world changed (``scenario.world_change``): a share of the scatterers
moved (``moved0.5``), or new buildings stand on some direct paths (``blocked8w1``). The CKM arm
flies on its old map ("aged"), on a map measured again after the change ("remapped", the
offline refresh) and on its old map corrected online by the swarm's own measurements
("refreshed", ``ckm.refresh``), the CSI arm on the true channel as always. AO-Joint-CSI flies
each changed world as an arm of its own (``ao-joint-csi:moved0.5``, ``ao-joint-csi:blocked8w1``).
This module imports nothing of the registry, which builds the arms from :func:`arm_specs`.
"""

from __future__ import annotations

import re
from typing import Literal, NamedTuple

__all__ = [
    "AGED",
    "BLOCKER_WORLDS",
    "MOVED_FRACTIONS",
    "NEW_BLOCKERS",
    "PERFECT",
    "REFRESH",
    "REFRESH_OVERRIDES",
    "REFRESH_SAMPLES",
    "REMAP",
    "Change",
    "arm_specs",
    "change_overrides",
    "changes",
    "parse_label",
    "transfers",
]

MOVED_FRACTIONS: tuple[float, ...] = (0.25, 0.5, 0.75, 1.0)
"""Shares of the A2G scatterers redrawn after the map was measured (four scatterers at the
default L = 3 and two A2G BSs: 1, 2, 3 and 4 of them)."""

AGED = ("mappo-rbhr-ckm", "mappo-rbhr-csi")
"""The learned arms that fly their models in every changed world (``Experiment.transfers``)."""

REMAP = "remap"
"""The suffix of the evaluations on a map measured again after the change."""
REFRESH = "refresh"
"""The suffix of the evaluations with the map's online refresh (``ckm.refresh``)."""
PERFECT = "perfect"
"""The suffix of the evaluations on a map without error (``ckm.perfect``): what knowing the
world exactly is worth to the CKM arm's policy, in the map's world (``perfect``) and in
each changed one (``moved0.5-perfect``)."""
REFRESH_SAMPLES = 2
"""Measurements per slot of the online refresh: 80 per 40-slot mission, under 1 % of
AO-Joint-CSI's 8 819 acquisitions per mission at its default budget (swarm20)."""
REFRESH_OVERRIDES = (
    f"ckm.refresh.samples_per_slot={REFRESH_SAMPLES}",
    "ckm.refresh.change_threshold=3",
    "ckm.refresh.prior_weight=0.1",
)
"""The refresh of the study: 2 measurements per slot; a residual within 3 noise stds is noise
(the change test); the map's prior weight 0.1 against a measurement's 1. Chosen on
development missions 20000-20005 with the shipped paper model and 8 new blockers (MODEL.md,
"A map that ages"); the claim's table flies the sealed test block (``--missions test``)."""

NEW_BLOCKERS: tuple[int, ...] = (4, 8, 16, 32)
"""Counts of buildings put up after the map was measured (``world_change.new_blockers``, each
of the defaults' 25 m radius and 60 m height, 20 dB off the direct path). Nested within a
world: the first k of a larger count stand where the k of the smaller one do (the same
seeded draws)."""

BLOCKER_WORLDS: tuple[int, ...] = (0, 1, 2)
"""The change seeds (``world_change.seed``) each count of :data:`NEW_BLOCKERS` is flown
with: where the blockers stand. The share of the area a count shadows depends on where its
first draws fall far more than on the count (with world 0, one blocker 28 m from the GBS
shadows half the area from 2 blockers on; with world 1, 2 to 16 blockers shadow 6 to 41 %),
so one layout gives no graded change; the study pools each count over these worlds."""

_AO = "ao-joint-csi"
_LABEL = re.compile(
    r"^(?P<method>[a-z0-9-]+):(?P<kind>moved|blocked)(?P<x>[0-9.]+)(?:w(?P<w>[0-9]+))?$"
)


class Change(NamedTuple):
    """One changed world: ``moved`` (a share of the scatterers redrawn) or ``blocked`` (a
    number of new blockers), with the change's seed ``world``."""

    kind: Literal["moved", "blocked"]
    amount: float
    """The share moved, or the number of blockers."""
    world: int = 0
    """The change's seed (``world_change.seed``): which scatterers move and where to, or where
    the blockers stand."""

    @property
    def tag(self) -> str:
        """``moved0.5`` / ``blocked8w1``: the change in an arm's label and an evaluation's (a
        blocked world always names its seed; a moved one only where it is not 0)."""
        world = f"w{self.world}" if self.kind == "blocked" or self.world else ""
        return f"{self.kind}{self.amount:g}{world}"

    @property
    def level(self) -> tuple[str, float]:
        """``(kind, amount)``: the change without its seed, what the study pools over worlds."""
        return self.kind, self.amount

    def overrides(self, remap: bool = False) -> tuple[str, ...]:
        """The change's ``key=value`` overrides; with ``remap`` the map measured again after."""
        if self.kind == "moved":
            sets = change_overrides(self.amount)
        else:
            sets = (f"scenario.world_change.new_blockers={int(self.amount)}",)
        # the change's seed always, so that an experiment-wide --set of it cannot make world 0
        # another world
        sets += (f"scenario.world_change.seed={self.world}",)
        return sets + (("scenario.world_change.remap=true",) if remap else ())


def changes() -> tuple[Change, ...]:
    """Every changed world of the study: each share of :data:`MOVED_FRACTIONS` (one world),
    then each count of :data:`NEW_BLOCKERS` in each of :data:`BLOCKER_WORLDS`."""
    return (*(Change("moved", f) for f in MOVED_FRACTIONS),
            *(Change("blocked", n, w) for n in NEW_BLOCKERS for w in BLOCKER_WORLDS))  # fmt: skip


def change_overrides(fraction: float, remap: bool = False) -> tuple[str, ...]:
    """``key=value`` overrides of a world where ``fraction`` of the scatterers moved since
    the map was measured (redrawn), and with ``remap`` the map measured again after."""
    sets = (f"scenario.world_change.moved_fraction={fraction:g}",)
    return sets + (("scenario.world_change.remap=true",) if remap else ())


def transfers(profile: str, label: str) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """``(suffix, overrides)`` of the changed worlds the :data:`AGED` run ``label`` flies in:
    each of :func:`changes` (``moved0.5``, ``blocked8w1``); the CKM arm also on a map measured
    again (``moved0.5-remap``), with the online refresh (``moved0.5-refresh``,
    :data:`REFRESH_SAMPLES` measurements per slot) and on a map without error
    (``moved0.5-perfect``, and ``perfect`` in the map's own world)."""
    perfect = ("ckm.perfect=true",)
    out: list[tuple[str, tuple[str, ...]]] = [(PERFECT, perfect)] if label == AGED[0] else []
    for c in changes():
        out.append((c.tag, c.overrides()))
        if label == AGED[0]:
            out.append((f"{c.tag}-{REMAP}", c.overrides(remap=True)))
            out.append((f"{c.tag}-{REFRESH}", (*c.overrides(), *REFRESH_OVERRIDES)))
            out.append((f"{c.tag}-{PERFECT}", (*c.overrides(), *perfect)))
    return tuple(out)


def arm_specs(profile: str) -> tuple[tuple[str, str, str, tuple[str, ...]], ...]:
    """``(label, variant, kind, overrides)``: the learned arms and AO-Joint-CSI in the map's
    world, then AO-Joint-CSI in each changed one."""
    base = (*((v, v, "learned", ()) for v in AGED), (_AO, _AO, "ao", ()))
    return base + tuple((f"{_AO}:{c.tag}", _AO, "ao", c.overrides()) for c in changes())


def parse_label(label: str) -> tuple[str, Change | None] | None:
    """``ao-joint-csi:blocked8w1`` -> ``("ao-joint-csi", Change("blocked", 8.0, 1))``; an arm
    of the map's world -> ``(label, None)``; None for another label."""
    if label in (*AGED, _AO):
        return label, None
    m = _LABEL.match(label)
    if m is None:
        return None
    kind, world = m.group("kind"), int(m.group("w") or 0)
    return m.group("method"), Change(kind, float(m.group("x")), world)  # type: ignore[arg-type]
