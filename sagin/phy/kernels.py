"""Compiled (numba) kernels of the A2G link layer's hot path (Sec. II-C, Sec. V-E).

:func:`static_gains`: the observations' candidate gains ``sigma_max^2`` of every MA
configuration (:func:`sagin.phy.channel.static_channel_gain`), with the MA steering vectors.

:func:`serve_paths` computes what :func:`sagin.phy.link.serve_users` computes for one base
station serving ``n`` UAVs over multipath channels in path form
(:class:`~sagin.phy.channel.LowRankChannels`), one fast-fading realization at a time, with
every intermediate in a few registers-sized buffers:

1. ``E = A_r diag(g) R_t^H`` (``A_t = Q_t R_t``, :meth:`LowRankChannels.compressed`), the top
   eigenvector ``y`` of its (q x q, q <= 3) Gram in closed form (the trigonometric cubic of
   :func:`sagin.phy.linalg.largest_eigenvalues` and a cross product, residual-checked), and the
   dominant left singular vector ``v0 = E y / ||E y||`` (the SVD step);
2. the effective channel ``h_u = v0^H H_u`` (eq. received signal after combining);
3. RZF/MMSE precoders ``W = Heff^H (Heff Heff^H + alpha I)^-1`` with unit-norm columns, by a
   Cholesky factorization of the (Hermitian positive definite) regularized Gram;
4. the SINR (eq. received_sinr) with MMSE combining in each UAV's q-dimensional receive
   subspace (``A_r = Q_r R_r``, :meth:`LowRankChannels.receive_views`),
   ``gamma_u = t_u^H (I + sum_{k != u} t_k t_k^H)^-1 t_u``, or with ``v0`` (SVD combining);
5. Eve's SINR for every message (eq. for gamma_e).

The NumPy implementation in :mod:`sagin.phy.link` does the same batched over realizations, ~60
array operations per BS whose cost is their memory traffic, which the kernel avoids by keeping
each realization's intermediates in small buffers (its speed: ``docs/PERFORMANCE.md``). It is
the reference's twin, not a replacement: the tests
compare the two (and both with the expanded matrices) to rounding, and any entry where the
closed forms are ill-conditioned (near-equal top singular values, a Gram that is not
numerically positive definite) hands the whole call back to NumPy, which falls back to
LAPACK for those entries. ``SAGIN_NUMBA=0`` in the environment (or :data:`ENABLED` set to
False) turns the kernel off.
"""

from __future__ import annotations

import math
import os
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["ENABLED", "serve_paths", "static_gains"]

numba: ModuleType | None
try:  # numba is a dependency; a broken install still leaves the NumPy path working
    import numba
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None

ENABLED = numba is not None and os.environ.get("SAGIN_NUMBA", "1") != "0"
"""Whether :func:`sagin.phy.link.serve_users` uses the compiled kernel."""

RESIDUAL_TOLERANCE = 1e-10
"""As :data:`sagin.phy.linalg.RESIDUAL_TOLERANCE`: relative eigenvector residual accepted."""

PIVOT_TOLERANCE = 8 * np.finfo(np.float64).eps
"""A Cholesky pivot must exceed this times the matrix size times its diagonal entry."""


def _jit(fn):  # type: ignore[no-untyped-def]
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True)(fn)


@_jit
def _largest_eigenvalue(g):  # type: ignore[no-untyped-def]
    """Largest eigenvalue of the (q, q) Hermitian ``g``, q <= 3, in closed form; NaN where the
    cubic's solution is ill-conditioned (a double top eigenvalue)."""
    q = g.shape[0]
    if q == 1:
        return g[0, 0].real
    if q == 2:
        a, c, b = g[0, 0].real, g[1, 1].real, g[0, 1]
        return 0.5 * (a + c) + math.sqrt(0.25 * (a - c) ** 2 + b.real**2 + b.imag**2)
    a00, a11, a22 = g[0, 0].real, g[1, 1].real, g[2, 2].real
    a01, a02, a12 = g[0, 1], g[0, 2], g[1, 2]
    mean = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - mean, a11 - mean, a22 - mean
    s01 = a01.real**2 + a01.imag**2
    s02 = a02.real**2 + a02.imag**2
    s12 = a12.real**2 + a12.imag**2
    p = math.sqrt((b00**2 + b11**2 + b22**2 + 2.0 * (s01 + s02 + s12)) / 6.0)
    if not p > 0.0:
        return mean
    det = (
        b00 * b11 * b22
        + 2.0 * (a01 * a12 * a02.conjugate()).real
        - b00 * s12
        - b11 * s02
        - b22 * s01
    )
    r = min(max(det / (2.0 * p**3), -1.0), 1.0)
    if r < -1.0 + 1e-6:
        return math.nan
    return mean + 2.0 * p * math.cos(math.acos(r) / 3.0)


@_jit
def _top_eigenvector(g, out):  # type: ignore[no-untyped-def]
    """Unit top eigenvector of the (q, q) Hermitian ``g`` (q <= 3) into ``out``.

    Closed form (as :func:`sagin.phy.linalg.dominant_eigenvectors`); returns False where the
    residual ``||g v - (v^H g v) v||`` exceeds :data:`RESIDUAL_TOLERANCE` of ``v^H g v``
    (near-degenerate top eigenvalues), leaving ``out`` undefined.
    """
    q = g.shape[0]
    if q == 1:
        out[0] = 1.0
        return True
    lam = _largest_eigenvalue(g)
    if math.isnan(lam):  # double top eigenvalue: the closed form is ill-conditioned
        return False
    if q == 2:
        a, c, b = g[0, 0].real, g[1, 1].real, g[0, 1]
        if a >= c:
            out[0] = lam - c
            out[1] = b.conjugate()
        else:
            out[0] = b
            out[1] = lam - a
    else:
        a00, a11, a22 = g[0, 0].real, g[1, 1].real, g[2, 2].real
        a01, a02, a12 = g[0, 1], g[0, 2], g[1, 2]
        # Null vector of G - lam I: the largest cross product of two of its rows.
        m00, m11, m22 = a00 - lam + 0j, a11 - lam + 0j, a22 - lam + 0j
        best = -1.0
        for pair in range(3):
            if pair == 0:  # rows 0, 1
                x0, x1, x2 = m00, a01, a02
                y0, y1, y2 = a01.conjugate(), m11, a12
            elif pair == 1:  # rows 0, 2
                x0, x1, x2 = m00, a01, a02
                y0, y1, y2 = a02.conjugate(), a12.conjugate(), m22
            else:  # rows 1, 2
                x0, x1, x2 = a01.conjugate(), m11, a12
                y0, y1, y2 = a02.conjugate(), a12.conjugate(), m22
            c0 = x1 * y2 - x2 * y1
            c1 = x2 * y0 - x0 * y2
            c2 = x0 * y1 - x1 * y0
            nn = c0.real**2 + c0.imag**2 + c1.real**2 + c1.imag**2 + c2.real**2 + c2.imag**2
            if nn > best:
                best = nn
                out[0], out[1], out[2] = c0, c1, c2
    nrm = 0.0
    for i in range(q):
        nrm += out[i].real ** 2 + out[i].imag ** 2
    if not nrm > 0.0:
        return False
    nrm = 1.0 / math.sqrt(nrm)
    for i in range(q):
        out[i] *= nrm
    g0 = g[0, 0] * out[0]
    g1 = 0j
    g2 = 0j
    for j in range(1, q):
        g0 += g[0, j] * out[j]
    for j in range(q):
        g1 += g[1, j] * out[j]
        if q == 3:
            g2 += g[2, j] * out[j]
    # G v (q <= 3 entries), then the residual ||G v - (v^H G v) v||
    lam_v = out[0].conjugate() * g0 + out[1].conjugate() * g1
    if q == 3:
        lam_v += out[2].conjugate() * g2
    res = abs(g0 - lam_v * out[0]) ** 2 + abs(g1 - lam_v * out[1]) ** 2
    if q == 3:
        res += abs(g2 - lam_v * out[2]) ** 2
    return math.sqrt(res) <= RESIDUAL_TOLERANCE * abs(lam_v)


@_jit
def _column_gram(e, out):  # type: ignore[no-untyped-def]
    """``out = E^H E`` of the (M, q) ``e`` (the Gram whose top eigenpair gives sigma_max)."""
    m_rx, q = e.shape
    for i in range(q):
        for j in range(q):
            acc = 0j
            for m in range(m_rx):
                acc += e[m, i].conjugate() * e[m, j]
            out[i, j] = acc


@_jit
def _cholesky(a, n):  # type: ignore[no-untyped-def]
    """In-place lower Cholesky factor of the leading (n, n) Hermitian block of ``a`` (upper
    triangle ignored); False where a pivot is not above :data:`PIVOT_TOLERANCE` times its
    diagonal entry (not numerically definite: e.g. zero forcing with more UAVs than
    antennas, whose Gram is singular but whose rounding may leave a tiny positive pivot)."""
    for j in range(n):
        s = a[j, j].real
        floor = PIVOT_TOLERANCE * n * s
        for p in range(j):
            s -= a[j, p].real ** 2 + a[j, p].imag ** 2
        if not s > floor:
            return False
        d = math.sqrt(s)
        a[j, j] = d
        for i in range(j + 1, n):
            acc = a[i, j]
            for p in range(j):
                acc -= a[i, p] * a[j, p].conjugate()
            a[i, j] = acc / d
    return True


@_jit
def _serve(rx, gains, tx, r_rx, r_tx, power, noise, alpha, g_eve, eve_noise, mmse, sinr, esinr):  # type: ignore[no-untyped-def]
    """The kernel of :func:`serve_paths`; False (outputs incomplete) where NumPy must answer."""
    n_r, n, n_paths = gains.shape
    m_rx, k_tx = rx.shape[2], tx.shape[2]
    q, q_rx = r_tx.shape[1], r_rx.shape[1]
    e = np.empty((m_rx, q), np.complex128)
    gram_e = np.empty((q, q), np.complex128)
    y = np.empty(q, np.complex128)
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
        # 1-2. v0 and the effective channel of every UAV.
        for u in range(n):
            for m in range(m_rx):
                for j in range(q):
                    acc = 0j
                    for p in range(n_paths):
                        acc += rx[u, p, m] * gains[r, u, p] * r_tx[u, j, p].conjugate()
                    e[m, j] = acc
            _column_gram(e, gram_e)
            if not _top_eigenvector(gram_e, y):
                return False
            nrm = 0.0
            for m in range(m_rx):
                acc = 0j
                for j in range(q):
                    acc += e[m, j] * y[j]
                v0[m] = acc
                nrm += acc.real**2 + acc.imag**2
            if not nrm > 0.0:  # a zero channel (q = 1 has no eigenproblem to catch it)
                return False
            nrm = 1.0 / math.sqrt(nrm)
            for p in range(n_paths):
                acc = 0j
                for m in range(m_rx):
                    acc += v0[m].conjugate() * rx[u, p, m]
                c[p] = acc * nrm * gains[r, u, p]
            for k in range(k_tx):
                acc = 0j
                for p in range(n_paths):
                    acc += c[p] * tx[u, p, k].conjugate()
                h_eff[u, k] = acc
        # 3. RZF: W^H = (Heff Heff^H + alpha I)^-1 Heff, columns of W normalized.
        for i in range(n):
            for j in range(i + 1):
                acc = 0j
                for k in range(k_tx):
                    acc += h_eff[i, k] * h_eff[j, k].conjugate()
                gram[i, j] = acc
            gram[i, i] += alpha
        if not _cholesky(gram, n):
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
        # 4. SINR of every UAV.
        for u in range(n):
            if mmse:
                # t_k = sqrt(P_k / sigma^2) R_r diag(g) A_t^H w_k (receive subspace of u)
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
                if not _cholesky(qm, q_rx):
                    return False
                tot = 0.0
                for i in range(q_rx):  # t_u^H Q^-1 t_u = ||L^-1 t_u||^2
                    acc = t[u, i]
                    for p in range(i):
                        acc -= qm[i, p] * z[p]
                    z[i] = acc / qm[i, i].real
                    tot += z[i].real ** 2 + z[i].imag ** 2
                sinr[r, u] = tot
            else:
                # v0 combining: h_eff,u w_k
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
                sinr[r, u] = desired / (interference + noise)
        # 5. Eve's SINR for every message.
        if has_eve:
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
    return True


@_jit
def _static_gains(rx_dirs, ma, k0, x, out):  # type: ignore[no-untyped-def]
    """The kernel of :func:`static_gains`."""
    n, n_cand, m_rx = ma.shape[0], ma.shape[1], ma.shape[2]
    n_paths, q = x.shape[1], x.shape[2]
    e = np.empty((m_rx, q), np.complex128)
    g = np.empty((q, q), np.complex128)
    a = np.empty((n_paths, m_rx), np.complex128)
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
            _column_gram(e, g)
            out[u, s] = _largest_eigenvalue(g)


def static_gains(
    rx_directions: NDArray[np.float64],
    ma_positions_m: NDArray[np.float64],
    wavelength_m: float,
    x: NDArray[np.complex128],
) -> NDArray[np.float64] | None:
    """``sigma_max^2`` of ``E = A_r(candidate) X`` for every UAV and MA candidate, or None
    where the kernel does not apply (numba off, more than 3 effective paths).

    The compiled twin of :func:`sagin.phy.channel.static_channel_gain` after its QR step; NaN
    marks an entry whose closed form is ill-conditioned (the caller recomputes it).

    :param rx_directions: (n, L, 3) arrival directions. :param ma_positions_m: (n, S, M, 2).
    :param x: (n, L, q) ``diag(alpha) R_t^H`` of each UAV's static paths.
    :return: (n, S) float64.
    """
    if not ENABLED or x.ndim != 3 or x.shape[-1] > 3 or ma_positions_m.ndim != 4:
        return None
    n, n_cand = ma_positions_m.shape[:2]
    if rx_directions.shape != (n, x.shape[1], 3) or x.shape[0] != n:
        return None
    out = np.empty((n, n_cand))
    _static_gains(
        np.ascontiguousarray(rx_directions, np.float64),
        np.ascontiguousarray(ma_positions_m, np.float64),
        2.0 * np.pi / wavelength_m,
        np.ascontiguousarray(x, np.complex128),
        out,
    )
    return out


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
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None] | None:
    """``(sinr, eve_sinr)`` (R, n) of one BS serving ``n`` UAVs with equal power split, or
    None where the kernel does not apply (numba off, more than 3 effective paths, Eve's
    channel not (R, K)) or hands back to NumPy (an ill-conditioned entry).

    :param rx: (n, L, M), ``gains`` (R, n, L), ``tx`` (n, L, K): the path form.
    :param alpha: RZF regularization (``n sigma^2 / P``, or 0 for zero forcing).
    :param combining: ``"mmse"`` or ``"svd"``.
    """
    if not ENABLED or np.ndim(gains) != 3 or np.ndim(rx) != 3 or np.ndim(tx) != 3:
        return None
    n_r, n, n_paths = gains.shape
    k_tx = tx.shape[-1]
    if rx.shape[:2] != (n, n_paths) or tx.shape[:2] != (n, n_paths):
        return None  # broadcast gains or mismatched factors: NumPy's broadcasting answers
    if min(k_tx, n_paths) > 3 or n < 1:
        return None
    if g_eve is not None and np.shape(g_eve) != (n_r, k_tx):
        return None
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
    ok = _serve(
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
    )
    if not ok:
        return None
    return sinr, (esinr if g_eve is not None else None)
