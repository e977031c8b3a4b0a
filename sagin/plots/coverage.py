"""What the scenario figure (:func:`sagin.plots.render.plot_scenario`) shows, as data: the
coverage map of every BS over the area and the satellites' sky tracks.

The coverage map uses the true static channel (:meth:`sagin.ckm.csi.PerfectCSI.candidate_gains`
with the nominal MA configuration, fast fading set to 1): ``SNR_b = sigma_max^2 P_b / sigma^2``
is what one UAV alone would get from BS ``b`` at full power with the best beams, no
interference, no eavesdropper. Satellites below the horizon give ``-inf`` dB (drawn as the
colour map's floor).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.ckm.csi import PerfectCSI
from sagin.phy.scenario import Scenario

__all__ = ["CoverageMap", "coverage_map", "sky_tracks_deg"]


class CoverageMap(NamedTuple):
    """Single-UAV SNR of every BS on a grid at the flight altitude."""

    x_m: NDArray[np.float64]
    """(W,) grid abscissae [m]."""
    y_m: NDArray[np.float64]
    """(H,) grid ordinates [m]."""
    snr_db: NDArray[np.float64]
    """(B, H, W) ``sigma_max^2 P_b / sigma^2`` [dB]; ``-inf`` where a satellite is below the
    horizon."""

    @property
    def best_bs(self) -> NDArray[np.int64]:
        """(H, W) index of the BS with the highest SNR."""
        return np.argmax(self.snr_db, axis=0)

    @property
    def best_snr_db(self) -> NDArray[np.float64]:
        """(H, W) highest SNR over the BSs [dB]."""
        return np.max(self.snr_db, axis=0)


def coverage_map(scenario: Scenario, slot: int = 0, grid_points_per_axis: int = 101) -> CoverageMap:
    """The single-UAV SNR of every BS on a square grid over the area (nominal MA array).

    :param slot: slot instant of the satellite positions, ``0 .. N``.
    :param grid_points_per_axis: grid points along x and along y (>= 2).
    """
    n_slots = scenario.sat_positions_m.shape[1]
    if not 0 <= slot < n_slots:
        raise ValueError(f"slot must be in 0..{n_slots - 1}, got {slot}")
    if grid_points_per_axis < 2:
        raise ValueError(f"grid_points_per_axis must be >= 2, got {grid_points_per_axis}")
    a = scenario.config.area
    x = np.linspace(a.x_min_m, a.x_max_m, grid_points_per_axis)
    y = np.linspace(a.y_min_m, a.y_max_m, grid_points_per_axis)
    pts = np.stack(np.meshgrid(x, y), -1).reshape(-1, 2)  # (H*W, 2), row-major in y
    gains = PerfectCSI(scenario).candidate_gains(pts, slot, scenario.ma_nominal_m[None], agents=[])[
        :, :, 0
    ]  # (H*W, B)
    snr = gains * scenario.tx_power_w[None] / scenario.uav_noise_w
    with np.errstate(divide="ignore"):
        snr_db = 10.0 * np.log10(snr)
    return CoverageMap(x, y, snr_db.T.reshape(scenario.num_bs, y.size, x.size))


def sky_tracks_deg(scenario: Scenario) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Azimuth (clockwise from north) and elevation of every satellite at every slot instant.

    Seen from the centre of the area at the flight altitude.

    :return: ``(azimuth_deg, elevation_deg)``, each (S, N+1) [deg].
    """
    a = scenario.config.area
    obs = np.array(
        [(a.x_min_m + a.x_max_m) / 2, (a.y_min_m + a.y_max_m) / 2, scenario.uav_altitude_m]
    )
    d = scenario.sat_positions_m - obs  # (S, N+1, 3) ENU
    az = np.degrees(np.arctan2(d[..., 0], d[..., 1])) % 360.0
    el = np.degrees(np.arctan2(d[..., 2], np.hypot(d[..., 0], d[..., 1])))
    return az, el
