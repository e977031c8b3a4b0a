"""How much a rigid-body shift of the MA array can gain over the nominal array (Sec. II-B1).

The static MA gain of a UAV position and an A2G BS is the beamforming gain of the best
rigid-body shift (eq. ma_shift_action) over the zero shift's, both with matched transmit and
receive beams on the MA-enabled channel (eq. H^A2G). It is what the MA action can buy at that
position before any interference or power split: where it is 0 dB the MA has nothing to offer.

=======================  ===============================================================
:func:`shift_candidates_m`  the MA positions of every shift (eq. ma_shift_action)
:func:`static_shift_gains`  ``sigma_max^2`` of the static channel per shift (fading 1)
:func:`ergodic_shift_gains` ``E_f sigma_max^2`` per shift over fast-fading realizations
:func:`best_shift_gain_db`  the best shift's gain over the zero shift's [dB]
=======================  ===============================================================

Two closed forms the tests check: with one path (``L = 1``) a shift multiplies ``a_r`` by one
phase, ``H`` keeps its singular values and the gain is 0 dB; with two paths the nonzero
eigenvalues of ``H H^H`` are those of a 2 x 2 matrix whose determinant does not depend on the
shift, and whose trace does only through ``Re(rho_r e^{j psi} c_1^* c_2 rho_t^*)`` with
``psi = 2 pi / lambda (u_{r,1} - u_{r,2})^T Delta r`` (``tests/test_ma_gain.py``).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy import arrays, linalg
from sagin.phy.channel import static_channel_gain
from sagin.phy.channel_models import A2GPaths

__all__ = [
    "best_shift_gain_db",
    "ergodic_shift_gains",
    "shift_candidates_m",
    "static_shift_gains",
]


def shift_candidates_m(nominal_m: ArrayLike, shifts_m: ArrayLike) -> NDArray[np.float64]:
    """MA positions ``r_bar_m + Delta r_i`` of every rigid-body shift (eq. ma_shift_action).

    :param nominal_m: (M, 2) nominal MA positions [m].
    :param shifts_m: (S, 2) rigid-body shifts [m].
    :return: (S, M, 2) float64 [m].
    """
    nominal = np.asarray(nominal_m, np.float64)
    shifts = np.asarray(shifts_m, np.float64)
    if nominal.ndim != 2 or nominal.shape[-1] != 2 or shifts.ndim != 2 or shifts.shape[-1] != 2:
        raise ValueError(
            f"nominal_m must be (M, 2) and shifts_m (S, 2); got {nominal.shape}, {shifts.shape}"
        )
    return nominal[None] + shifts[:, None, :]


def static_shift_gains(
    paths: A2GPaths,
    candidates_m: ArrayLike,
    tx_elements_m: ArrayLike,
    wavelength_m: float,
) -> NDArray[np.float64]:
    """Beamforming gain ``sigma_max^2(H(R_s))`` of the static channel for every candidate.

    ``H(R_s) = sum_l sqrt(beta p_l) exp(-j 2 pi d_l / lambda) a_r(R_s, u_{r,l}) a_t^H(u_{t,l})``
    (eq. H^A2G with the fast fading set to 1, eq. for a_r): the per-candidate feature the
    observations and AO's MA block use (:func:`sagin.phy.channel.static_channel_gain`), here
    for the same candidates at every position.

    :param paths: path parameters with batch shape (P,) (positions).
    :param candidates_m: (S, M, 2) MA configurations [m] (:func:`shift_candidates_m`).
    :param tx_elements_m: (K, 3) BS element offsets [m].
    :return: (P, S) float64, linear power gain.
    """
    cand = np.asarray(candidates_m, np.float64)
    n = paths.power.shape[0]
    return static_channel_gain(
        paths, np.broadcast_to(cand, (n, *cand.shape)), tx_elements_m, wavelength_m
    )


def ergodic_shift_gains(
    paths: A2GPaths,
    candidates_m: ArrayLike,
    tx_elements_m: ArrayLike,
    wavelength_m: float,
    fading: ArrayLike,
) -> NDArray[np.float64]:
    """Mean beamforming gain ``E_f sigma_max^2(H(R_s, f))`` over fast-fading realizations.

    ``H(R_s, f) = sum_l alpha_l f_l a_r(R_s, u_{r,l}) a_t^H(u_{t,l})`` (eq. H^A2G, the Rician
    factors ``f_l`` of docs/MODEL.md); the same realizations for every candidate, as in a slot
    of the simulator (the fading is per path, the MA positions do not change it). In path form:
    ``sigma_max(H) = sigma_max(A_r diag(alpha f) R_t^H)`` with ``A_t = Q_t R_t``, an (M x q)
    matrix per realization and candidate (:meth:`LowRankChannels.compressed`).

    :param paths: path parameters with batch shape (P,).
    :param candidates_m: (S, M, 2) MA configurations [m].
    :param tx_elements_m: (K, 3) BS element offsets [m].
    :param fading: (R, P, L) complex fast-fading factors.
    :return: (P, S) float64, linear power gain averaged over the R realizations.
    """
    cand = np.asarray(candidates_m, np.float64)
    f = np.asarray(fading, np.complex128)
    if f.ndim != 3 or f.shape[1:] != paths.power.shape:
        raise ValueError(f"fading must be (R, P, L) = (R, {paths.power.shape}); got {f.shape}")
    a_t = arrays.steering_vector(paths.tx_directions, tx_elements_m, wavelength_m)  # (P, L, K)
    r_t = np.linalg.qr(np.swapaxes(a_t, -1, -2), mode="r")  # (P, q, L)
    static = np.sqrt(paths.power) * np.exp(-2j * np.pi / wavelength_m * paths.phase_length_m)
    x = (static * f)[..., None] * np.conj(np.swapaxes(r_t, -1, -2))  # (R, P, L, q)
    # a_r(R_s, u_{r,l}): (P, S, L, M); only the horizontal arrival components act (Sec. II-B1)
    a_r = arrays.ma_steering_vector(paths.rx_directions[:, None], cand[None, :, None], wavelength_m)
    e = np.einsum("pslm,rplq->rpsmq", a_r, x)  # (R, P, S, M, q)
    return linalg.largest_singular_values_squared(e).mean(axis=0)


def best_shift_gain_db(
    gains: ArrayLike, zero_shift: int, choose_by: ArrayLike | None = None
) -> NDArray[np.float64]:
    """Gain of the best shift over the zero shift, ``10 log10(g[s*] / g[0])`` [dB].

    :param gains: (P, S) linear gains per position and shift.
    :param zero_shift: the index of the zero shift (the nominal array) along S.
    :param choose_by: (P, S) the gains that choose ``s*`` (default ``gains``): e.g. the static
        gains, to score on the ergodic gains the shift a map would pick.
    :return: (P,) float64 [dB]; >= 0 where ``choose_by`` is ``gains``.
    """
    g = np.asarray(gains, np.float64)
    if g.ndim != 2 or not 0 <= zero_shift < g.shape[1]:
        raise ValueError(f"gains must be (P, S) with 0 <= zero_shift < S; got {g.shape}, "
                         f"zero_shift={zero_shift}")  # fmt: skip
    by = g if choose_by is None else np.asarray(choose_by, np.float64)
    if by.shape != g.shape:
        raise ValueError(f"choose_by must have the shape of gains {g.shape}; got {by.shape}")
    best = np.take_along_axis(g, np.argmax(by, axis=1)[:, None], axis=1)[:, 0]
    return 10.0 * np.log10(best / g[:, zero_shift])
