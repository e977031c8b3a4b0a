"""The points and arms of the channel-richness study (``sweep-channel``; :mod:`.channel`).

Axes: the number of paths ``L`` (``scenario.channel.num_paths``), the Rician factor ``K``
(``scenario.channel.rician_k_db``) and the MA region half-width ``D``
(``scenario.ma.region_half_width_wavelengths``), with the largest rigid-body shift
``scenario.ma.max_shift_wavelengths`` set to ``D`` minus half the nominal aperture, so that the
outer shifts touch the region edge as at the default (3.75 = 4 - 1/4). An arm's label is
``<method>:L<L>:K<K>:D<D>`` (``ao-joint-csi:L3:K10:D4``); this module imports nothing of the
registry, which builds its arms from :func:`arm_specs`.
"""

from __future__ import annotations

from typing import NamedTuple

from sagin.config import load_config

__all__ = [
    "CHANNEL_K_DB",
    "CHANNEL_PATHS",
    "CHANNEL_REGIONS",
    "PAIRS",
    "ChannelPoint",
    "arm_specs",
    "channel_points",
    "half_aperture_wavelengths",
    "parse_label",
]

CHANNEL_PATHS: tuple[int, ...] = (1, 3, 6, 10)
"""L of the study (the default is 3)."""
CHANNEL_K_DB: tuple[float, ...] = (0.0, 10.0)
"""Rician K [dB] of the study (the default is 10)."""
CHANNEL_REGIONS: tuple[float, ...] = (2.0, 4.0)
"""MA region half-width D [reference wavelengths] (the default, the paper's, is 4)."""

PAIRS: tuple[tuple[str, str, str], ...] = (
    ("ao", "ao-joint-csi", "ao-fpa-csi"),
    ("learned", "mappo-rbhr-csi", "mappo-rbhr-csi-noma"),
)
"""(run kind, method with MA, the same without MA): compared paired on the same missions."""


class ChannelPoint(NamedTuple):
    """One point of the study."""

    num_paths: int
    """L."""
    rician_k_db: float
    """K [dB]."""
    region_wavelengths: float
    """D [reference wavelengths]."""

    @property
    def tag(self) -> str:
        """``L3:K10:D4``: the point in an arm's label."""
        return f"L{self.num_paths}:K{self.rician_k_db:g}:D{self.region_wavelengths:g}"

    def overrides(self, half_aperture: float) -> tuple[str, ...]:
        """The point's ``key=value`` overrides; ``half_aperture`` in reference wavelengths
        (:func:`half_aperture_wavelengths`).

        :raises ValueError: ``D`` below the half aperture (no shift fits the region).
        """
        shift = self.region_wavelengths - half_aperture
        if shift < 0:
            raise ValueError(
                f"scenario.ma.region_half_width_wavelengths: D = {self.region_wavelengths:g} "
                f"is below the nominal array's half aperture {half_aperture:g}"
            )
        return (
            f"scenario.channel.num_paths={self.num_paths}",
            f"scenario.channel.rician_k_db={self.rician_k_db:g}",
            f"scenario.ma.region_half_width_wavelengths={self.region_wavelengths:g}",
            f"scenario.ma.max_shift_wavelengths={shift:g}",
        )


def channel_points() -> tuple[ChannelPoint, ...]:
    """Every (L, K, D) of the study, L fastest, then K, then D (16 points)."""
    return tuple(
        ChannelPoint(n, k, d) for d in CHANNEL_REGIONS for k in CHANNEL_K_DB for n in CHANNEL_PATHS
    )


def half_aperture_wavelengths(profile: str) -> float:
    """Half the nominal MA array's aperture of configuration ``profile`` [reference
    wavelengths] (0.25 for the paper's 2 x 2 array at lambda/2)."""
    ma = load_config(profile).scenario.ma
    return 0.5 * (max(ma.nominal_shape) - 1) * ma.nominal_spacing_wavelengths


def arm_specs(profile: str) -> tuple[tuple[str, str, str, tuple[str, ...]], ...]:
    """``(label, variant, kind, overrides)`` of every arm: AO-Joint-CSI and AO-FPA-CSI at
    every point, then MAPPO-RBHR-CSI and its NoMA variant at every point."""
    half = half_aperture_wavelengths(profile)
    return tuple(
        (f"{m}:{p.tag}", m, kind, p.overrides(half))
        for kind, *pair in PAIRS
        for p in channel_points()
        for m in pair
    )


def parse_label(label: str) -> tuple[str, ChannelPoint] | None:
    """``ao-joint-csi:L3:K10:D4`` -> ``("ao-joint-csi", ChannelPoint(3, 10.0, 4.0))``; None
    for a label of another form."""
    parts = label.split(":")
    if len(parts) != 4 or [p[:1] for p in parts[1:]] != ["L", "K", "D"]:
        return None
    try:
        return parts[0], ChannelPoint(int(parts[1][1:]), float(parts[2][1:]), float(parts[3][1:]))
    except ValueError:
        return None
