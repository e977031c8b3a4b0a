"""The compiled candidate gains of the observations: ``sigma_max^2`` of the static channel
for every MA configuration (:func:`sagin.phy.channel.static_channel_gain`), with the MA
steering vectors computed in the kernel.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sagin.phy.kernels.hermitian import (
    column_gram,
    largest_eigenvalue,
    largest_eigenvalue_jacobi,
    row_gram,
)
from sagin.phy.kernels.jit import jit

__all__ = ["static_gains", "static_gains_apply"]


@jit
def _static_gains(rx_dirs, ma, k0, x, out):  # type: ignore[no-untyped-def]
    """The kernel of :func:`static_gains`."""
    n, n_cand, m_rx = ma.shape[0], ma.shape[1], ma.shape[2]
    n_paths, q = x.shape[1], x.shape[2]
    e = np.empty((m_rx, q), np.complex128)
    g = np.empty((q, q), np.complex128)
    a = np.empty((n_paths, m_rx), np.complex128)
    d = min(m_rx, q)  # the smaller Gram's size (used for q > 3 only)
    g_m = np.empty((m_rx, m_rx), np.complex128)
    wa = np.empty((d, d), np.complex128)  # Jacobi work buffers
    wv = np.empty((d, d), np.complex128)
    for u in range(n):
        for s in range(n_cand):
            for p in range(n_paths):  # a_r(R, u_r,l): the MA steering vector of each path
                for m in range(m_rx):
                    phase = rx_dirs[u, p, 0] * ma[u, s, m, 0] + rx_dirs[u, p, 1] * ma[u, s, m, 1]
                    a[p, m] = complex(math.cos(k0 * phase), -math.sin(k0 * phase))
            for m in range(m_rx):
                for j in range(q):
                    acc = 0j
                    for p in range(n_paths):
                        acc += a[p, m] * x[u, p, j]
                    e[m, j] = acc
            if q <= 3:
                column_gram(e, g)
                out[u, s] = largest_eigenvalue(g)
            elif m_rx < q:  # more paths than antennas: the (M, M) Gram E E^H
                row_gram(e, g_m)
                if m_rx <= 3:
                    out[u, s] = largest_eigenvalue(g_m)
                else:
                    out[u, s] = largest_eigenvalue_jacobi(g_m, wa, wv)
            else:
                column_gram(e, g)
                out[u, s] = largest_eigenvalue_jacobi(g, wa, wv)


def static_gains_apply(
    rx_directions: NDArray[np.float64],
    ma_positions_m: NDArray[np.float64],
    x: NDArray[np.complex128],
) -> bool:
    """Whether :func:`static_gains` covers these shapes: one (n, L, 3) direction set and
    (n, S, M, 2) candidates per UAV (any number of effective paths ``q``: the closed form for
    q <= 3, Jacobi rotations beyond)."""
    return (
        x.ndim == 3
        and ma_positions_m.ndim == 4
        and x.shape[0] == ma_positions_m.shape[0]
        and rx_directions.shape == (x.shape[0], x.shape[1], 3)
    )


def static_gains(
    rx_directions: NDArray[np.float64],
    ma_positions_m: NDArray[np.float64],
    wavelength_m: float,
    x: NDArray[np.complex128],
) -> NDArray[np.float64]:
    """``sigma_max^2`` of ``E = A_r(candidate) X`` for every UAV and MA candidate.

    The compiled twin of :func:`sagin.phy.channel.static_channel_gain` after its QR step; NaN
    marks an entry whose closed form is ill-conditioned (the caller recomputes it).

    :param rx_directions: (n, L, 3) arrival directions. :param ma_positions_m: (n, S, M, 2).
    :param x: (n, L, q) ``diag(alpha) R_t^H`` of each UAV's static paths.
    :return: (n, S) float64.
    :raises ValueError: shapes :func:`static_gains_apply` refuses.
    """
    if not static_gains_apply(rx_directions, ma_positions_m, x):
        raise ValueError(
            f"static_gains covers (n, L, 3) directions, (n, S, M, 2) candidates and (n, L, q) "
            f"paths; got {rx_directions.shape}, {ma_positions_m.shape}, {x.shape}"
        )
    n, n_cand = ma_positions_m.shape[:2]
    out = np.empty((n, n_cand))
    _static_gains(
        np.ascontiguousarray(rx_directions, np.float64),
        np.ascontiguousarray(ma_positions_m, np.float64),
        2.0 * np.pi / wavelength_m,
        np.ascontiguousarray(x, np.complex128),
        out,
    )
    return out
