"""Propulsion energy and secrecy energy efficiency (Sec. II-C, problem P1, eq. reward_sec).

Only the propulsion power is kept, as in the paper (MA actuation and communication energy
are neglected, its footnote on the energy model).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import PropulsionConfig

__all__ = ["propulsion_power_w", "secrecy_energy_efficiency", "swarm_secrecy_energy_efficiency"]


def propulsion_power_w(speed_mps: ArrayLike, p: PropulsionConfig) -> NDArray[np.float64]:
    """Rotary-wing propulsion power of Zeng, Xu and Zhang (2019), eq. P_u of Sec. II-C.

    ``P(V) = P0 (1 + 3 V^2 / U_tip^2) + P1 (sqrt(1 + V^4 / (4 v0^4)) - V^2 / (2 v0^2))^(1/2)
    + 1/2 d0 rho s A V^3``; in hover ``P(0) = P0 + P1``.

    :param speed_mps: (...,) horizontal speed V [m/s], >= 0.
    :return: (...,) float64 power [W].
    """
    v = np.asarray(speed_mps, dtype=np.float64)
    if np.any(v < 0) or not np.all(np.isfinite(v)):
        raise ValueError(f"speed must be finite and >= 0 m/s, got {v}")
    blade = p.blade_profile_power_w * (1.0 + 3.0 * v**2 / p.tip_speed_mps**2)
    v0 = p.induced_velocity_mps
    induced = p.induced_power_w * np.sqrt(
        np.sqrt(1.0 + v**4 / (4.0 * v0**4)) - v**2 / (2.0 * v0**2)
    )
    parasite_coef = 0.5 * p.fuselage_drag_ratio * p.air_density_kgpm3 * p.rotor_solidity
    parasite = parasite_coef * p.rotor_disk_area_m2 * v**3
    return blade + induced + parasite


def secrecy_energy_efficiency(
    secrecy_rate_bps_hz: ArrayLike, bandwidth_hz: float, power_w: ArrayLike
) -> NDArray[np.float64]:
    """Per-UAV, per-slot SEE ``eta_u = B R_u^sec / P_u^tot`` [bit/J] (eq. reward_sec).

    The paper's eq. reward_sec divides a spectral efficiency by a power; multiplying by the
    bandwidth gives bits per joule (``docs/MODEL.md``).
    """
    return (
        bandwidth_hz * np.asarray(secrecy_rate_bps_hz, np.float64) / np.asarray(power_w, np.float64)
    )


def swarm_secrecy_energy_efficiency(
    secrecy_rate_bps_hz: ArrayLike, power_w: ArrayLike, bandwidth_hz: float, slot_s: float
) -> float:
    """Swarm SEE, the objective of P1 (eq. problem_obj) [bit/J].

    ``sum_n sum_u B R_u^sec[n] delta_D / sum_n sum_u P_u^tot[n] delta_D``.

    :param secrecy_rate_bps_hz: (N, U) achieved (ergodic) secrecy rates [bit/s/Hz].
    :param power_w: (N, U) propulsion powers [W] (broadcast).
    """
    r = np.asarray(secrecy_rate_bps_hz, dtype=np.float64)
    p = np.broadcast_to(np.asarray(power_w, dtype=np.float64), r.shape)
    bits = bandwidth_hz * slot_s * r.sum()
    joules = slot_s * p.sum()
    return float(bits / joules)
