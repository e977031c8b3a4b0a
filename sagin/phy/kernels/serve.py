"""The compiled link kernel: what :func:`sagin.phy.link.serve_users` computes for one base
station serving ``n`` UAVs over multipath channels in path form
(:class:`~sagin.phy.lowrank.LowRankChannels`), one fast-fading realization at a time.

:func:`serve_paths` runs the steps of :func:`_serve` for every realization, each step named
after the link-layer function it stands in for (:func:`_dominant_left_singular_vector`,
:func:`_effective_channel`, :func:`_rzf_precoders`, :func:`_mmse_sinr`, :func:`_received_sinr`,
:func:`_eve_sinr`), so the two can be compared function by function.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy.kernels.hermitian import (
    cholesky,
    column_gram,
    row_gram,
    top_eigenvector,
    top_eigenvector_jacobi,
)
from sagin.phy.kernels.jit import jit, step

__all__ = ["serve_applies", "serve_paths"]


@step
def _dominant_left_singular_vector(rx, gains, r_tx, r, u, e, gram_e, y, v0, gram_m, wa, wv):  # type: ignore[no-untyped-def]
    """``v0`` of one UAV's ``H = A_r diag(g) A_t^H``
    (:func:`sagin.phy.beamforming.dominant_left_singular_vectors`).

    ``E = A_r diag(g) R_t^H`` (M x q), the top eigenvector ``y`` of ``E^H E`` in closed form
    (q <= 3), ``v0 = E y`` into ``v0`` *unnormalized*; returns ``1 / ||E y||``, or NaN where
    the eigenproblem is ill-conditioned or the channel is zero (q = 1 has no eigenproblem to
    catch it). With more than 3 effective paths the smaller Gram: for M < q the top
    eigenvector of ``E E^H`` (M x M, in ``gram_m``) is ``v0`` itself (returns 1), else that of
    ``E^H E``; closed form up to 3 x 3, Jacobi rotations (work buffers ``wa``, ``wv``) beyond.
    """
    n_paths, m_rx, q = gains.shape[2], rx.shape[2], r_tx.shape[1]
    for m in range(m_rx):
        for j in range(q):
            acc = 0j
            for p in range(n_paths):
                acc += rx[u, p, m] * gains[r, u, p] * r_tx[u, j, p].conjugate()
            e[m, j] = acc
    if q > 3 and m_rx < q:  # more paths than antennas: the (M, M) Gram E E^H gives v0
        row_gram(e, gram_m)
        if m_rx <= 3:
            ok = top_eigenvector(gram_m, v0)
        else:
            ok = top_eigenvector_jacobi(gram_m, v0, wa, wv)
        return 1.0 if ok else math.nan  # v0 is a unit vector already
    column_gram(e, gram_e)
    if q <= 3:
        if not top_eigenvector(gram_e, y):
            return math.nan
    elif not top_eigenvector_jacobi(gram_e, y, wa, wv):
        return math.nan
    nrm = 0.0
    for m in range(m_rx):
        acc = 0j
        for j in range(q):
            acc += e[m, j] * y[j]
        v0[m] = acc
        nrm += acc.real**2 + acc.imag**2
    if not nrm > 0.0:
        return math.nan
    return 1.0 / math.sqrt(nrm)


@step
def _effective_channel(v0, inv_norm, rx, gains, tx, r, u, c, h_eff):  # type: ignore[no-untyped-def]
    """``h_u = v0^H H_u`` (:func:`sagin.phy.beamforming.effective_channels`) into row ``u`` of
    ``h_eff``: the L path coefficients first, then the K elements."""
    n_paths, m_rx, k_tx = gains.shape[2], rx.shape[2], tx.shape[2]
    for p in range(n_paths):
        acc = 0j
        for m in range(m_rx):
            acc += v0[m].conjugate() * rx[u, p, m]
        c[p] = acc * inv_norm * gains[r, u, p]
    for k in range(k_tx):
        acc = 0j
        for p in range(n_paths):
            acc += c[p] * tx[u, p, k].conjugate()
        h_eff[u, k] = acc


@step
def _rzf_precoders(h_eff, alpha, gram, xw):  # type: ignore[no-untyped-def]
    """RZF/MMSE precoders (:func:`sagin.phy.beamforming.rzf_precoders`): the rows of ``xw``
    (n, K) are the conjugated unit-norm columns of ``W = Heff^H (Heff Heff^H + alpha I)^-1``,
    by a Cholesky factorization of the regularized Gram in ``gram``; False where it is not
    numerically positive definite."""
    n, k_tx = h_eff.shape
    for i in range(n):
        for j in range(i + 1):
            acc = 0j
            for k in range(k_tx):
                acc += h_eff[i, k] * h_eff[j, k].conjugate()
            gram[i, j] = acc
        gram[i, i] += alpha
    if not cholesky(gram, n):
        return False
    for k in range(k_tx):
        for i in range(n):  # forward: L z = h
            acc = h_eff[i, k]
            for p in range(i):
                acc -= gram[i, p] * xw[p, k]
            xw[i, k] = acc / gram[i, i].real
        for i in range(n - 1, -1, -1):  # backward: L^H x = z
            acc = xw[i, k]
            for p in range(i + 1, n):
                acc -= gram[p, i].conjugate() * xw[p, k]
            xw[i, k] = acc / gram[i, i].real
    for i in range(n):
        s = 0.0
        for k in range(k_tx):
            s += xw[i, k].real ** 2 + xw[i, k].imag ** 2
        s = 1.0 / math.sqrt(s)
        for k in range(k_tx):
            xw[i, k] *= s
    return True


@step
def _mmse_sinr(u, tx, gains, r_rx, r, xw, sp, x, t, qm, z):  # type: ignore[no-untyped-def]
    """UAV ``u``'s SINR with MMSE combining (:func:`sagin.phy.beamforming.mmse_sinr`) in its
    q-dimensional receive subspace, ``t_u^H (I + sum_{k != u} t_k t_k^H)^-1 t_u`` with
    ``t_k = sqrt(P_k / sigma^2) R_r diag(g) A_t^H w_k``; NaN where the Cholesky step fails."""
    n_paths, k_tx = tx.shape[1], tx.shape[2]
    n, q_rx = xw.shape[0], r_rx.shape[1]
    for p in range(n_paths):
        for k2 in range(n):
            acc = 0j
            for k in range(k_tx):
                acc += tx[u, p, k] * xw[k2, k]
            x[p, k2] = gains[r, u, p] * acc.conjugate()
    for k2 in range(n):
        for j in range(q_rx):
            acc = 0j
            for p in range(n_paths):
                acc += r_rx[u, j, p] * x[p, k2]
            t[k2, j] = acc * sp[k2]
    for i in range(q_rx):
        for j in range(i + 1):
            acc = 1.0 + 0j if i == j else 0j
            for k2 in range(n):
                if k2 != u:
                    acc += t[k2, i] * t[k2, j].conjugate()
            qm[i, j] = acc
    if not cholesky(qm, q_rx):
        return math.nan
    tot = 0.0
    for i in range(q_rx):  # t_u^H Q^-1 t_u = ||L^-1 t_u||^2
        acc = t[u, i]
        for p in range(i):
            acc -= qm[i, p] * z[p]
        z[i] = acc / qm[i, i].real
        tot += z[i].real ** 2 + z[i].imag ** 2
    return tot


@step
def _received_sinr(u, h_eff, xw, power, noise):  # type: ignore[no-untyped-def]
    """UAV ``u``'s SINR with its ``v0`` as combiner (:func:`sagin.phy.beamforming.received_sinr`,
    ``combining: svd``): ``v0^H H_u w_k = h_eff,u w_k``."""
    n, k_tx = xw.shape
    desired = 0.0
    interference = 0.0
    for k2 in range(n):
        acc = 0j
        for k in range(k_tx):
            acc += h_eff[u, k] * xw[k2, k].conjugate()
        g2 = (acc.real**2 + acc.imag**2) * power[k2]
        if k2 == u:
            desired = g2
        else:
            interference += g2
    return desired / (interference + noise)


@step
def _eve_sinr(g_eve, r, xw, power, eve_noise, eve_rx, esinr):  # type: ignore[no-untyped-def]
    """Eve's SINR for every message (:func:`sagin.phy.secrecy.eve_sinr`) into row ``r`` of
    ``esinr``."""
    n, k_tx = xw.shape
    for k2 in range(n):
        acc = 0j
        for k in range(k_tx):
            acc += g_eve[r, k] * xw[k2, k].conjugate()
        eve_rx[k2] = (acc.real**2 + acc.imag**2) * power[k2]
    for k2 in range(n):
        others = 0.0  # summed without k2's own term (no total - own cancellation)
        for j in range(n):
            if j != k2:
                others += eve_rx[j]
        esinr[r, k2] = eve_rx[k2] / (others + eve_noise)


@jit
def _serve(  # type: ignore[no-untyped-def]
    rx, gains, tx, r_rx, r_tx, power, noise, alpha, g_eve, eve_noise, mmse, sinr, esinr, solved
):
    """The kernel of :func:`serve_paths`, one realization at a time; ``solved[r]`` False where
    a step is ill-conditioned (that realization's outputs are then undefined)."""
    n_r, n, n_paths = gains.shape
    m_rx, k_tx = rx.shape[2], tx.shape[2]
    q, q_rx = r_tx.shape[1], r_rx.shape[1]
    e = np.empty((m_rx, q), np.complex128)
    gram_e = np.empty((q, q), np.complex128)
    y = np.empty(q, np.complex128)
    d = min(m_rx, q)  # the smaller Gram's size (used for q > 3 only)
    gram_m = np.empty((m_rx, m_rx), np.complex128)
    wa = np.empty((d, d), np.complex128)  # Jacobi work buffers
    wv = np.empty((d, d), np.complex128)
    v0 = np.empty(m_rx, np.complex128)
    c = np.empty(n_paths, np.complex128)
    h_eff = np.empty((n, k_tx), np.complex128)
    gram = np.empty((n, n), np.complex128)
    xw = np.empty((n, k_tx), np.complex128)  # rows: conj of the precoders w_k
    x = np.empty((n_paths, n), np.complex128)
    t = np.empty((n, q_rx), np.complex128)
    qm = np.empty((q_rx, q_rx), np.complex128)
    z = np.empty(q_rx, np.complex128)
    eve_rx = np.empty(n)
    sp = np.sqrt(power / noise)
    has_eve = g_eve.shape[0] > 0
    for r in range(n_r):
        solved[r] = False
        ok = True
        for u in range(n):  # 1-2. v0 and the effective channel of every UAV
            inv_norm = _dominant_left_singular_vector(
                rx, gains, r_tx, r, u, e, gram_e, y, v0, gram_m, wa, wv
            )
            if math.isnan(inv_norm):
                ok = False
                break
            _effective_channel(v0, inv_norm, rx, gains, tx, r, u, c, h_eff)
        if not ok or not _rzf_precoders(h_eff, alpha, gram, xw):  # 3.
            continue
        for u in range(n):  # 4. SINR of every UAV
            if mmse:
                g = _mmse_sinr(u, tx, gains, r_rx, r, xw, sp, x, t, qm, z)
                if math.isnan(g):
                    ok = False
                    break
                sinr[r, u] = g
            else:
                sinr[r, u] = _received_sinr(u, h_eff, xw, power, noise)
        if not ok:
            continue
        if has_eve:  # 5.
            _eve_sinr(g_eve, r, xw, power, eve_noise, eve_rx, esinr)
        solved[r] = True


def serve_applies(
    rx: NDArray[np.complex128],
    gains: NDArray[np.complex128],
    tx: NDArray[np.complex128],
    g_eve: ArrayLike | None = None,
) -> bool:
    """Whether :func:`serve_paths` covers these channels: the path form with one factor set
    per UAV, gains (R, n, L) not broadcast (any number of paths: the closed-form eigenproblem
    for ``min(K, L) <= 3``, Jacobi rotations beyond) and Eve's channel (R, K) where she
    listens."""
    if np.ndim(gains) != 3 or np.ndim(rx) != 3 or np.ndim(tx) != 3:
        return False
    n_r, n, n_paths = gains.shape
    k_tx = tx.shape[-1]
    return (
        rx.shape[:2] == (n, n_paths)
        and tx.shape[:2] == (n, n_paths)
        and n >= 1
        and (g_eve is None or np.shape(g_eve) == (n_r, k_tx))
    )


def serve_paths(
    rx: NDArray[np.complex128],
    gains: NDArray[np.complex128],
    tx: NDArray[np.complex128],
    total_power_w: float,
    noise_w: float,
    alpha: float,
    combining: str,
    g_eve: ArrayLike | None = None,
    eve_noise_w: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None, NDArray[np.bool_]]:
    """``(sinr, eve_sinr, solved)`` of one BS serving ``n`` UAVs with equal power split.

    :param rx: (n, L, M), ``gains`` (R, n, L), ``tx`` (n, L, K): the path form.
    :param alpha: RZF regularization (``n sigma^2 / P``, or 0 for zero forcing).
    :param combining: ``"mmse"`` or ``"svd"``.
    :return: (R, n) SINRs, Eve's (R, n) SINRs (None without ``g_eve``) and (R,) ``solved``:
        False for a realization where a closed form or a Cholesky step is ill-conditioned,
        whose values the caller must compute otherwise (:func:`sagin.phy.link.serve_users`
        uses the NumPy reference).
    :raises ValueError: channels :func:`serve_applies` refuses.
    """
    if not serve_applies(rx, gains, tx, g_eve):
        raise ValueError(
            "serve_paths covers the path form (n, L, M), (R, n, L), (n, L, K) and Eve's "
            f"channel (R, K); got {np.shape(rx)}, {np.shape(gains)}, "
            f"{np.shape(tx)}, {None if g_eve is None else np.shape(g_eve)}"
        )
    n_r, n, _ = gains.shape
    k_tx = tx.shape[-1]
    rx = np.ascontiguousarray(rx, np.complex128)
    tx = np.ascontiguousarray(tx, np.complex128)
    gains = np.ascontiguousarray(gains, np.complex128)
    r_tx = np.ascontiguousarray(np.linalg.qr(np.swapaxes(tx, -1, -2), mode="r"))  # (n, q, L)
    r_rx = np.ascontiguousarray(np.linalg.qr(np.swapaxes(rx, -1, -2), mode="r"))  # (n, q', L)
    power = np.full(n, total_power_w / n)
    eve = (
        np.empty((0, k_tx), np.complex128)
        if g_eve is None
        else np.ascontiguousarray(g_eve, np.complex128)
    )
    sinr = np.empty((n_r, n))
    esinr = np.empty((n_r, n) if g_eve is not None else (0, n))
    solved = np.empty(n_r, np.bool_)
    _serve(
        rx,
        gains,
        tx,
        r_rx,
        r_tx,
        power,
        float(noise_w),
        float(alpha),
        eve,
        float(eve_noise_w if eve_noise_w is not None else 1.0),
        combining == "mmse",
        sinr,
        esinr,
        solved,
    )
    return sinr, (esinr if g_eve is not None else None), solved
