"""Unit conversions and physical constants, in one place.

Names carry their unit (``_db``, ``_dbm``, ``_w``, ``_m``, ``_hz``): see ``STYLE.md``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

SPEED_OF_LIGHT_MPS = 299_792_458.0  # [m/s], exact (SI)
BOLTZMANN_DBM_PER_HZ = -174.0  # thermal noise PSD at 290 K [dBm/Hz], kT = -173.98 dBm/Hz


def db_to_linear(x_db: ArrayLike) -> NDArray[np.float64]:
    """Power ratio in dB to linear: ``10 ** (x_db / 10)``."""
    return np.power(10.0, np.asarray(x_db, dtype=np.float64) / 10.0)


def linear_to_db(x: ArrayLike) -> NDArray[np.float64]:
    """Linear power ratio to dB: ``10 log10(x)``."""
    return 10.0 * np.log10(np.asarray(x, dtype=np.float64))


def dbm_to_w(p_dbm: ArrayLike) -> NDArray[np.float64]:
    """Power in dBm to watts."""
    return db_to_linear(p_dbm) * 1e-3


def w_to_dbm(p_w: ArrayLike) -> NDArray[np.float64]:
    """Power in watts to dBm."""
    return linear_to_db(np.asarray(p_w, dtype=np.float64) * 1e3)


def dbw_to_dbm(p_dbw: ArrayLike) -> NDArray[np.float64]:
    """Power in dBW to dBm (+30 dB)."""
    return np.asarray(p_dbw, dtype=np.float64) + 30.0


def wavelength_m(carrier_hz: ArrayLike) -> NDArray[np.float64]:
    """Carrier wavelength ``lambda = c / f`` [m]."""
    return SPEED_OF_LIGHT_MPS / np.asarray(carrier_hz, dtype=np.float64)


def noise_power_w(bandwidth_hz: float, noise_figure_db: float) -> float:
    """Thermal noise power ``sigma^2 = kTB * NF`` [W] over ``bandwidth_hz`` at 290 K."""
    p_dbm = BOLTZMANN_DBM_PER_HZ + 10.0 * np.log10(bandwidth_hz) + noise_figure_db
    return float(dbm_to_w(p_dbm))
