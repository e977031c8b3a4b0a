"""Large-scale propagation, batched (Sec. II-B1, II-B2): the link elevation, the urban
LoS probability, the A2G and A2S path losses and the large-scale gain ``beta``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import ChannelConfig
from sagin.phy.units import db_to_linear

__all__ = [
    "a2g_path_loss_db",
    "a2s_path_loss_db",
    "elevation_angle_deg",
    "free_space_path_loss_db",
    "large_scale_gain",
    "los_probability",
]


def elevation_angle_deg(rx_positions_m: ArrayLike, tx_position_m: ArrayLike) -> NDArray[np.float64]:
    """Elevation ``theta_deg = (180/pi) arctan(|H_U - H_B| / d_h)`` of a link [deg].

    ``arctan2`` keeps it finite (90 deg) when the UAV is directly above the BS. The absolute
    height difference makes the GBS -> Eve link (Eve below the GBS) use the same model.

    :param rx_positions_m: (..., 3) receiver positions [m].
    :param tx_position_m: (..., 3) transmitter positions [m], broadcast.
    :return: (...,) float64 in [0, 90].
    """
    d = np.asarray(rx_positions_m, np.float64) - np.asarray(tx_position_m, np.float64)
    d_h = np.hypot(d[..., 0], d[..., 1])
    return np.degrees(np.arctan2(np.abs(d[..., 2]), d_h))


def los_probability(elevation_deg: ArrayLike, a: float, b: float) -> NDArray[np.float64]:
    """LoS probability ``P_LoS = 1 / (1 + a exp(-b (theta_deg - a)))`` (Sec. II-B1).

    :param elevation_deg: (...,) elevation [deg].
    :return: (...,) float64 in (0, 1), increasing in elevation.
    """
    theta = np.asarray(elevation_deg, dtype=np.float64)
    return 1.0 / (1.0 + a * np.exp(-b * (theta - a)))


def free_space_path_loss_db(distance_m: ArrayLike, wavelength_m: ArrayLike) -> NDArray[np.float64]:
    """Free-space path loss ``20 log10(4 pi d / lambda)`` [dB]."""
    d = np.asarray(distance_m, dtype=np.float64)
    return 20.0 * np.log10(4.0 * np.pi * d / np.asarray(wavelength_m, dtype=np.float64))


def a2g_path_loss_db(
    distance_m: ArrayLike, elevation_deg: ArrayLike, wavelength_m: float, ch: ChannelConfig
) -> NDArray[np.float64]:
    """Average A2G path loss ``PL(d, theta) = FSPL + P_LoS eta_LoS + P_NLoS eta_NLoS`` [dB]."""
    p_los = los_probability(elevation_deg, ch.los_a, ch.los_b)
    return (
        free_space_path_loss_db(distance_m, wavelength_m)
        + p_los * ch.eta_los_db
        + (1.0 - p_los) * ch.eta_nlos_db
    )


def a2s_path_loss_db(
    distance_m: ArrayLike, wavelength_m: float, eta_los_db: float
) -> NDArray[np.float64]:
    """A2S path loss ``PL = 20 log10(4 pi d / lambda) + eta_LoS`` [dB] (Sec. II-B2)."""
    return free_space_path_loss_db(distance_m, wavelength_m) + eta_los_db


def large_scale_gain(path_loss_db: ArrayLike) -> NDArray[np.float64]:
    """Large-scale channel power gain ``beta = 10^(-PL/10)`` (linear)."""
    return db_to_linear(-np.asarray(path_loss_db, dtype=np.float64))
