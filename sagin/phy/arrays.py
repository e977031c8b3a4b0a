"""Array geometries and steering vectors (Sec. II-B).

All positions are in metres in the local ENU frame (x east, y north, z up) relative to an
array's reference point; directions are unit vectors of *propagation* (from transmitter to
receiver). A plane wave travelling along ``u`` has, at element position ``t``, the phase
``exp(-j 2 pi / lambda * u^T t)`` relative to the reference point; this is the convention of
the paper's ``a_t``, ``a_r``, ``a_s`` and ``a_u``.

Shapes are batch-first; ``K`` transmit elements, ``M`` receive elements.
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.config import MAConfig

__all__ = [
    "ma_candidate_grid_m",
    "ma_positions_3d",
    "ma_steering_vector",
    "nadir_upa_positions_m",
    "nominal_ma_positions_m",
    "planar_array_positions_m",
    "rigid_body_shifts_m",
    "steering_vector",
    "tilted_upa_positions_m",
    "ula_positions_m",
    "unit",
]


def unit(v: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Normalize vectors along ``axis`` to unit length (zero vectors raise)."""
    v = np.asarray(v, dtype=np.float64)
    n = np.linalg.norm(v, axis=axis, keepdims=True)
    if np.any(n == 0):
        raise ValueError("cannot normalize a zero-length vector")
    return v / n


def planar_array_positions_m(
    shape: tuple[int, int], spacing_m: float, axis_rows: ArrayLike, axis_cols: ArrayLike
) -> NDArray[np.float64]:
    """Element positions of a uniform planar array centred on its reference point.

    :param shape: (rows, cols); element (i, j) is at index ``i * cols + j``.
    :param spacing_m: element spacing [m].
    :param axis_rows: (3,) unit vector along which the rows advance.
    :param axis_cols: (3,) unit vector along which the columns advance.
    :return: (rows*cols, 3) float64 positions [m].
    """
    rows, cols = shape
    i = (np.arange(rows) - (rows - 1) / 2.0) * spacing_m
    j = (np.arange(cols) - (cols - 1) / 2.0) * spacing_m
    ii, jj = np.meshgrid(i, j, indexing="ij")
    ar = np.asarray(axis_rows, dtype=np.float64)
    ac = np.asarray(axis_cols, dtype=np.float64)
    return ii.reshape(-1, 1) * ar + jj.reshape(-1, 1) * ac


def tilted_upa_positions_m(
    shape: tuple[int, int], spacing_m: float, boresight_azimuth_rad: float, tilt_rad: float
) -> NDArray[np.float64]:
    """UPA on a panel whose normal points at (azimuth, tilt) (Table I: down/uptilted BS arrays).

    The array normal is ``n = (cos t cos az, cos t sin az, sin t)``; columns advance along the
    horizontal ``h = (-sin az, cos az, 0)`` and rows along ``v = n x h`` rotated into the panel,
    i.e. ``v = (-sin t cos az, -sin t sin az, cos t)``. With tilt 0 the panel is vertical.

    :return: (rows*cols, 3) float64 element positions [m].
    """
    ca, sa = math.cos(boresight_azimuth_rad), math.sin(boresight_azimuth_rad)
    ct, st = math.cos(tilt_rad), math.sin(tilt_rad)
    h = np.array([-sa, ca, 0.0])
    v = np.array([-st * ca, -st * sa, ct])
    return planar_array_positions_m(shape, spacing_m, v, h)


def nadir_upa_positions_m(
    shape: tuple[int, int], spacing_m: float, nadir: ArrayLike
) -> NDArray[np.float64]:
    """Nadir-pointing UPA of a satellite: the panel is perpendicular to ``nadir``.

    :param nadir: (..., 3) unit vectors from the satellite towards the Earth's centre.
    :return: (..., K, 3) float64 positions [m]; the in-plane axes are the projections of
        east (or north, if nadir is parallel to east) onto the panel.
    """
    n = unit(nadir)
    east = np.broadcast_to(np.array([1.0, 0.0, 0.0]), n.shape)
    north = np.broadcast_to(np.array([0.0, 1.0, 0.0]), n.shape)
    ref = np.where(np.abs(np.sum(n * east, -1, keepdims=True)) > 0.99, north, east)
    a1 = unit(ref - np.sum(ref * n, -1, keepdims=True) * n)
    a2 = np.cross(n, a1)
    grid = planar_array_positions_m(shape, spacing_m, [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    # grid[:, 0] along a1 (rows), grid[:, 1] along a2 (cols)
    return grid[:, 0, None] * a1[..., None, :] + grid[:, 1, None] * a2[..., None, :]


def ula_positions_m(
    num_elements: int, spacing_m: float, axis: ArrayLike = (1.0, 0.0, 0.0)
) -> NDArray[np.float64]:
    """Uniform linear array centred on its reference point; (N, 3) positions [m]."""
    k = (np.arange(num_elements) - (num_elements - 1) / 2.0) * spacing_m
    return cast(NDArray[np.float64], k[:, None] * np.asarray(axis, dtype=np.float64))


def steering_vector(
    directions: ArrayLike, positions_m: ArrayLike, wavelength_m: float
) -> NDArray[np.complex128]:
    """Array response ``[exp(-j 2 pi/lambda u^T t_1), ..., exp(-j 2 pi/lambda u^T t_K)]``.

    This is ``a_t(u_{t,l})`` (Sec. II-B1), ``a_s`` and ``a_u`` (Sec. II-B2).

    :param directions: (..., 3) unit propagation directions.
    :param positions_m: (..., K, 3) element positions [m]; broadcast against ``directions``.
    :param wavelength_m: carrier wavelength [m].
    :return: (..., K) complex128.
    """
    u = np.asarray(directions, dtype=np.float64)
    t = np.asarray(positions_m, dtype=np.float64)
    phase = np.sum(u[..., None, :] * t, axis=-1)
    return np.exp(-2j * np.pi / wavelength_m * phase)


def ma_positions_3d(positions_2d_m: ArrayLike) -> NDArray[np.float64]:
    """Extend MA positions ``r = [x, y]`` to ``r_bar = [x, y, 0]`` (Sec. II-B1).

    :param positions_2d_m: (..., M, 2) [m].
    :return: (..., M, 3) [m].
    """
    r = np.asarray(positions_2d_m, dtype=np.float64)
    return np.concatenate([r, np.zeros((*r.shape[:-1], 1))], axis=-1)


def ma_steering_vector(
    directions: ArrayLike, ma_positions_2d_m: ArrayLike, wavelength_m: float
) -> NDArray[np.complex128]:
    """MA steering vector ``a_r(R_u, u_{r,l})`` (eq. for a_r in Sec. II-B1).

    The MA panel lies in the UAV's horizontal plane, so only the horizontal components of
    the arrival direction matter.

    :param directions: (..., 3) unit propagation directions arriving at the UAV.
    :param ma_positions_2d_m: (..., M, 2) MA positions relative to the panel centre [m].
    :return: (..., M) complex128.
    """
    u = np.asarray(directions, dtype=np.float64)
    r = np.asarray(ma_positions_2d_m, dtype=np.float64)
    # u^T r_bar with r_bar = [x, y, 0]: the two horizontal terms (no padded third coordinate).
    phase = u[..., None, 0] * r[..., 0] + u[..., None, 1] * r[..., 1]
    return np.exp(-2j * np.pi / wavelength_m * phase)


def nominal_ma_positions_m(ma: MAConfig, reference_wavelength_m: float) -> NDArray[np.float64]:
    """Nominal positions ``r_bar_m`` of the MA array: a centred (rows x cols) grid.

    :return: (M, 2) float64 [m]; element (i, j) at index ``i * cols + j``, rows along y.
    """
    grid = planar_array_positions_m(
        ma.nominal_shape,
        ma.nominal_spacing_wavelengths * reference_wavelength_m,
        [0.0, 1.0, 0.0],
        [1.0, 0.0, 0.0],
    )
    return grid[:, :2]


def rigid_body_shifts_m(ma: MAConfig, reference_wavelength_m: float) -> NDArray[np.float64]:
    """Candidate rigid-body translations ``Delta r_i`` (eq. ma_shift_action).

    A ``k x k`` grid (``k = sqrt(N_sh)``) over ``[-S, S]^2`` with ``S =
    max_shift_wavelengths * lambda``; for odd ``k`` the middle shift is zero (the nominal
    array). Shift ``i`` is at row ``i // k`` (y) and column ``i % k`` (x).

    :return: (N_sh, 2) float64 [m].
    """
    k = math.isqrt(ma.num_shifts)
    s = ma.max_shift_wavelengths * reference_wavelength_m
    axis = np.linspace(-s, s, k) if k > 1 else np.zeros(1)
    yy, xx = np.meshgrid(axis, axis, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel()], axis=-1)


def ma_candidate_grid_m(ma: MAConfig, reference_wavelength_m: float) -> NDArray[np.float64]:
    """Per-antenna candidate positions: an ``n x n`` grid over the region ``[-D, D]^2``.

    Used by the per-antenna (HR ablation, "full" actors) MA mode and by AO's MA search;
    the paper's 49-point grid is ``n = 7``.

    :return: (n*n, 2) float64 [m]; point ``g`` at row ``g // n`` (y), column ``g % n`` (x).
    """
    n = ma.grid_points_per_axis
    d = ma.region_half_width_wavelengths * reference_wavelength_m
    axis = np.linspace(-d, d, n)
    yy, xx = np.meshgrid(axis, axis, indexing="ij")
    return np.stack([xx.ravel(), yy.ravel()], axis=-1)
