"""The paper's geometric multipath of an A2G link (Sec. II-B1), batched.

Path 1 is the direct path; paths 2..L bounce once off static scatterers of the scenario, so
every path's direction and length is a deterministic function of the receiver position (the
quasi-static world the CKM maps, Sec. III-A). The static part of the complex gain of path
``l`` is ``sqrt(p_l) exp(-j 2 pi d_l / lambda)``: a power fraction ``p_l`` (the direct path
carries ``P_LoS(theta)``, the scattered paths share ``1 - P_LoS`` equally, so
``sum_l p_l = 1`` and ``beta`` keeps the paper's average path loss) and the propagation phase
of the path length ``d_l``; the fast fading multiplies it (:mod:`sagin.phy.fading`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import ChannelConfig
from sagin.phy.pathloss import elevation_angle_deg, los_probability

__all__ = ["PathGeometry", "a2g_path_geometry", "path_power_fractions", "static_path_gains"]


class PathGeometry(NamedTuple):
    """Geometry of the ``L`` paths of an A2G link (batch dims ``...``)."""

    distance_m: NDArray[np.float64]
    """(...,) direct distance d [m]."""
    elevation_deg: NDArray[np.float64]
    """(...,) link elevation [deg]."""
    path_length_m: NDArray[np.float64]
    """(..., L) total length of each path [m]."""
    tx_directions: NDArray[np.float64]
    """(..., L, 3) departure directions u_{t,l} at the BS (unit)."""
    rx_directions: NDArray[np.float64]
    """(..., L, 3) arrival propagation directions u_{r,l} at the receiver (unit)."""


def a2g_path_geometry(
    rx_positions_m: ArrayLike, tx_position_m: ArrayLike, scatterers_m: ArrayLike
) -> PathGeometry:
    """Directions and lengths of the direct path and the single-bounce scattered paths.

    :param rx_positions_m: (..., 3) receiver positions (UAVs or Eve) [m].
    :param tx_position_m: (3,) BS array reference point [m].
    :param scatterers_m: (L-1, 3) static scatterers of this BS [m].
    """
    rx = np.asarray(rx_positions_m, dtype=np.float64)
    tx = np.asarray(tx_position_m, dtype=np.float64)
    sc = np.asarray(scatterers_m, dtype=np.float64).reshape(-1, 3)
    direct = rx - tx  # (..., 3)
    d = np.linalg.norm(direct, axis=-1)
    to_sc = sc - tx  # (L-1, 3) BS -> scatterer
    d1 = np.linalg.norm(to_sc, axis=-1)  # (L-1,)
    from_sc = rx[..., None, :] - sc  # (..., L-1, 3) scatterer -> rx
    d2 = np.linalg.norm(from_sc, axis=-1)
    tx_dirs = np.concatenate(
        [
            (direct / d[..., None])[..., None, :],
            np.broadcast_to(to_sc / d1[:, None], from_sc.shape),
        ],
        axis=-2,
    )
    rx_dirs = np.concatenate([(direct / d[..., None])[..., None, :], from_sc / d2[..., None]], -2)
    lengths = np.concatenate([d[..., None], d1 + d2], axis=-1)
    return PathGeometry(d, elevation_angle_deg(rx, tx), lengths, tx_dirs, rx_dirs)


def path_power_fractions(elevation_deg: ArrayLike, ch: ChannelConfig) -> NDArray[np.float64]:
    """Power fractions ``p_l`` of the L paths: ``P_LoS`` on the direct path, the rest split.

    :return: (..., L) float64 summing to 1 over the last axis.
    """
    p_los = los_probability(elevation_deg, ch.los_a, ch.los_b)
    if ch.num_paths == 1:
        return np.ones((*p_los.shape, 1))
    rest = np.repeat(((1.0 - p_los) / (ch.num_paths - 1))[..., None], ch.num_paths - 1, -1)
    return np.concatenate([p_los[..., None], rest], axis=-1)


def static_path_gains(
    geometry: PathGeometry, wavelength_m: float, ch: ChannelConfig
) -> NDArray[np.complex128]:
    """Static part of ``alpha_l``: ``sqrt(p_l) exp(-j 2 pi d_l / lambda)``; (..., L) complex."""
    p = path_power_fractions(geometry.elevation_deg, ch)
    return np.sqrt(p) * np.exp(-2j * np.pi / wavelength_m * geometry.path_length_m)
