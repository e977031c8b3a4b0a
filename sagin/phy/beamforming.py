"""Receive combining, transmit precoding and the SINR of one base station's served UAVs
(Sec. II-C, Sec. V-B), batched over realizations: the plain dense formulation on LAPACK that
:func:`sagin.phy.link.serve_users` composes (and its compiled twin,
:mod:`sagin.phy.kernels.serve`, mirrors step by step).

1. Each UAV's *effective channel* ``h_u = v0_u^H H_u`` uses the dominant left singular vector
   ``v0_u`` (the SVD step of the paper's complexity analysis, Sec. V-E).
2. The BS precodes with RZF over the effective channels, ``W = Heff^H (Heff Heff^H + alpha I)^-1``
   with ``alpha = n sigma^2 / P_b`` (the MMSE precoder) and unit-norm columns.
3. Each UAV combines with the MMSE receiver given all precoders (Sec. V-B: MMSE transmit and
   receive processing), or with ``v0_u``; its SINR is eq. received_sinr.

Shapes are batch-first: ``...`` (typically realizations ``R``), ``n`` served UAVs.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy import linalg
from sagin.phy.lowrank import LowRankChannels

__all__ = [
    "beamformed_channels",
    "dominant_left_singular_vectors",
    "effective_channels",
    "mmse_combiners",
    "mmse_sinr",
    "received_sinr",
    "rzf_precoders",
    "rzf_regularization",
]


def dominant_left_singular_vectors(h: ArrayLike | LowRankChannels) -> NDArray[np.complex128]:
    """Unit dominant left singular vector ``v0`` of each channel matrix.

    The dominant eigenvector of the smaller Gram matrix (``H H^H`` or ``H^H H``), computed by
    :func:`sagin.phy.linalg.dominant_eigenvectors` (LAPACK ``eigh``). Channels in path form
    are first compressed to ``E`` (M x L, same left singular vectors;
    :meth:`~sagin.phy.lowrank.LowRankChannels.compressed`), which puts the A2G problems at
    L = 3 and the A2S ones at L = 1.

    :param h: (..., M, K) channels, or a :class:`~sagin.phy.lowrank.LowRankChannels` (R, n).
    :return: (..., M) complex128 with ``||v0|| = 1``; ``|v0^H H|`` equals the largest
        singular value.
    """
    if isinstance(h, LowRankChannels):
        return linalg.dominant_left_singular_vectors(h.compressed())
    return linalg.dominant_left_singular_vectors(h)


def effective_channels(h: ArrayLike | LowRankChannels, v: ArrayLike) -> NDArray[np.complex128]:
    """Effective (combined) channel rows ``v^H H``.

    :param h: (..., M, K), or a :class:`~sagin.phy.lowrank.LowRankChannels` (R, n) with ``v``
        (R, n, M). :param v: (..., M). :return: (..., K) complex128.
    """
    if isinstance(h, LowRankChannels):
        # v^H A_r diag(g) A_t^H: the path coefficients first (L per UAV), then the K elements
        # (matmul, on BLAS, where einsum would not be).
        v = np.asarray(v)[..., None, :]  # (R, n, 1, M)
        c = (np.conj(v) @ np.swapaxes(h.rx, -1, -2)) * h.gains[..., None, :]  # (R, n, 1, L)
        return (c @ np.conj(h.tx))[..., 0, :]
    return np.einsum("...m,...mk->...k", np.conj(np.asarray(v)), np.asarray(h))


def rzf_regularization(
    n: int, noise_w: float, total_power_w: float, regularization: str = "mmse"
) -> float:
    """``alpha`` of the RZF precoder: ``n sigma^2 / P`` (``mmse``) or 0 (``zf``)."""
    if regularization == "mmse":
        return n * noise_w / total_power_w
    if regularization == "zf":
        return 0.0
    raise ValueError(f"regularization must be 'mmse' or 'zf', got {regularization!r}")


def rzf_precoders(
    h_eff: ArrayLike, noise_w: float, total_power_w: float, regularization: str = "mmse"
) -> NDArray[np.complex128]:
    """RZF / MMSE transmit precoders with unit-norm columns.

    ``W = Heff^H (Heff Heff^H + alpha I)^-1``, ``alpha = n sigma^2 / P`` (``mmse``) or 0 (``zf``).
    For one user this is maximum-ratio transmission, ``w = h^H / ||h||``. Zero forcing on
    linearly dependent rows (a singular Gram: more UAVs than antennas, several UAVs on one
    satellite) is ``W = Heff^+``, the limit of RZF as ``alpha -> 0`` (:func:`linalg.psd_solve
    <sagin.phy.linalg.psd_solve>`); a column it leaves at zero stays zero (that UAV gets no
    signal).

    :param h_eff: (..., n, K) effective channel rows of the served UAVs.
    :return: (..., K, n) complex128; column ``k`` is ``w_k``.
    """
    h = np.asarray(h_eff)
    n = h.shape[-2]
    alpha = rzf_regularization(n, noise_w, total_power_w, regularization)
    gram = h @ np.conj(np.swapaxes(h, -1, -2)) + alpha * np.eye(n)  # (..., n, n)
    # W^H = (Heff Heff^H + alpha I)^-1 Heff: a Cholesky solve, as Sionna's RZF precoder.
    w = np.conj(np.swapaxes(linalg.psd_solve(gram, h), -1, -2))  # (..., K, n)
    norm = linalg.norms(w, axis=-2, keepdims=True)
    return np.divide(w, norm, out=np.zeros_like(w), where=norm > 0)


def beamformed_channels(h: ArrayLike | LowRankChannels, w: ArrayLike) -> NDArray[np.complex128]:
    """``T[u, :, k] = H_u w_k``: every served UAV's view of every precoder.

    :param h: (..., n, M, K), or a :class:`~sagin.phy.lowrank.LowRankChannels` (R, n) with ``w``
        (R, K, n). :param w: (..., K, n). :return: (..., n, M, n) complex128.
    """
    if isinstance(h, LowRankChannels):
        # A_r diag(g) (A_t^H w_k): each precoder projected on the L departure directions.
        n, paths, k = h.tx.shape
        w = np.asarray(w)
        x = (np.conj(h.tx).reshape(n * paths, k) @ w).reshape(w.shape[0], n, paths, w.shape[-1])
        x = x * h.gains[..., None]  # (R, n, L, n)
        # sum over the L paths of a_r,l x_l^T (a broadcast matmul would leave BLAS)
        t = h.rx[:, 0, :, None] * x[:, :, 0, None, :]
        for p in range(1, paths):
            t += h.rx[:, p, :, None] * x[:, :, p, None, :]
        return t  # (R, n, M, n)
    return np.asarray(h) @ np.asarray(w)[..., None, :, :]


def received_sinr(
    t: ArrayLike, v: ArrayLike, power_w: ArrayLike, noise_w: float | NDArray[np.float64]
) -> NDArray[np.float64]:
    """SINR of eq. (received_sinr) for given unit-norm combiners.

    ``gamma_u = P_u |v_u^H H_u w_u|^2 / (sum_{k != u} P_k |v_u^H H_u w_k|^2 + sigma^2)``.

    :param t: (..., n, M, n) from :func:`beamformed_channels`.
    :param v: (..., n, M) combiners. :param power_w: (n,) per-UAV powers [W].
    :param noise_w: noise power [W], or (n,) per UAV (noise plus other transmitters).
    :return: (..., n) float64.
    """
    g = np.abs(np.einsum("...um,...umk->...uk", np.conj(np.asarray(v)), np.asarray(t))) ** 2
    rx = g * np.asarray(power_w, dtype=np.float64)  # (..., n, n) received powers
    desired = np.diagonal(rx, axis1=-2, axis2=-1)
    # The interference summed without the desired term: (total - desired) would lose
    # eps * SINR of it at high SNR (tests/test_kernels.py checks a 40-digit reference).
    n = rx.shape[-1]
    interference = np.einsum("...uk,uk->...u", rx, 1.0 - np.eye(n))
    return desired / (interference + noise_w)


def mmse_combiners(t: ArrayLike, power_w: ArrayLike, noise_w: float) -> NDArray[np.complex128]:
    """Unit-norm MMSE (max-SINR) combiners ``v_u ∝ Q_u^-1 H_u w_u``.

    ``Q_u = sum_{k != u} P_k H_u w_k w_k^H H_u^H + sigma^2 I`` (an M x M Cholesky solve; the
    closed-form SINR is :func:`mmse_sinr`).

    :return: (..., n, M) complex128.
    """
    t = np.asarray(t)
    p = np.asarray(power_w, dtype=np.float64)
    m = t.shape[-2]
    desired = np.diagonal(t, axis1=-3, axis2=-1)  # (..., M, n)
    desired = np.swapaxes(desired, -1, -2)  # (..., n, M)
    full = np.einsum("...umk,k,...ulk->...uml", t, p, np.conj(t))  # (..., n, M, M)
    own = p[:, None, None] * desired[..., :, None] * np.conj(desired)[..., None, :]
    q = full - own + noise_w * np.eye(m)
    v = linalg.hermitian_solve(q, desired[..., None])[..., 0]
    return v / linalg.norms(v, keepdims=True)


def mmse_sinr(t: ArrayLike, power_w: ArrayLike, noise_w: float) -> NDArray[np.float64]:
    """SINR with MMSE combining, ``gamma_u = P_u g_u^H Q_u^-1 g_u``, in closed form.

    With the SNR-scaled views ``t_k = sqrt(P_k / sigma^2) H_u w_k`` of UAV ``u``,
    ``gamma_u = t_u^H (I_M + sum_{k != u} t_k t_k^H)^-1 t_u`` (an M x M solve per UAV; the
    interference-plus-noise matrix is built without UAV u's term, so nothing cancels at high
    SNR). When ``M > n`` (A2S links) the same
    quantity comes from the n x n Gram ``C_u = T_u^H T_u``:
    ``gamma_u = [C_u (I + C_u)^-1]_uu / [(I + C_u)^-1]_uu``. Equals :func:`received_sinr` with
    :func:`mmse_combiners`.

    :param t: (..., n, M, n) from :func:`beamformed_channels`.
    :return: (..., n) float64.
    """
    t = np.asarray(t)
    sp = np.sqrt(np.asarray(power_w, dtype=np.float64) / noise_w)
    ts = t * sp  # column k scaled by sqrt(P_k / sigma^2): (..., n_u, M, n)
    n, m = t.shape[-1], t.shape[-2]
    idx = np.arange(n)
    own = ts[..., idx, :, idx]  # (n, ..., M): t_u of each UAV u
    own = np.moveaxis(own, 0, -2)  # (..., n, M)
    if m <= n:
        interferers = ts * (1.0 - np.eye(n))[:, None, :]  # UAV u's own column removed
        q_u = np.eye(m) + interferers @ np.conj(np.swapaxes(interferers, -1, -2))  # (..., n, M, M)
        return linalg.inverse_quadratic_forms(q_u, own)  # t_u^H Q_u^-1 t_u
    c = np.conj(np.swapaxes(ts, -1, -2)) @ ts  # (..., n, n, n) per UAV u
    # x_u = (I + C_u)^-1 e_u, column u of the inverse: [(I + C)^-1]_uu = x_u[u] and
    # [C (I + C)^-1]_uu = C_u[u, :] x_u.
    e = np.zeros((n, n, 1))
    e[idx, idx, 0] = 1.0
    x = linalg.hermitian_solve(np.eye(n) + c, e)[..., 0]  # (..., n, n)
    num = np.einsum("...j,...j->...", c[..., idx, idx, :], x).real
    den = x[..., idx, idx].real
    return num / den
