"""Compiled (numba) kernels of the A2G link layer's hot path (Sec. II-C, Sec. V-E).

:func:`static_gains`: the observations' candidate gains ``sigma_max^2`` of every MA
configuration (:func:`sagin.phy.channel.static_channel_gain`), with the MA steering vectors.

:func:`serve_paths` computes what :func:`sagin.phy.link.serve_users` computes for one base
station serving ``n`` UAVs over multipath channels in path form
(:class:`~sagin.phy.channel.LowRankChannels`), one fast-fading realization at a time, with
every intermediate in a few registers-sized buffers:

1. ``E = A_r diag(g) R_t^H`` (``A_t = Q_t R_t``, :meth:`LowRankChannels.compressed`), the top
   eigenvector ``y`` of its (q x q, q <= 3) Gram in closed form (the trigonometric solution of
   the characteristic cubic, Smith 1961, and a cross product, residual-checked), and the
   dominant left singular vector ``v0 = E y / ||E y||`` (the SVD step). With more than 3
   effective paths the smaller of the two Grams, ``E E^H`` (M x M, whose top eigenvector is
   ``v0``) where M < q: in closed form up to 3 x 3, by cyclic Jacobi rotations beyond (Golub
   and Van Loan, Sec. 8.5; residual- and gap-checked);
2. the effective channel ``h_u = v0^H H_u`` (eq. received signal after combining);
3. RZF/MMSE precoders ``W = Heff^H (Heff Heff^H + alpha I)^-1`` with unit-norm columns, by a
   Cholesky factorization of the (Hermitian positive definite) regularized Gram;
4. the SINR (eq. received_sinr) with MMSE combining in each UAV's q-dimensional receive
   subspace (``A_r = Q_r R_r``, :meth:`LowRankChannels.receive_views`),
   ``gamma_u = t_u^H (I + sum_{k != u} t_k t_k^H)^-1 t_u``, or with ``v0`` (SVD combining);
5. Eve's SINR for every message (eq. for gamma_e).

The functions are named after the link layer's (:func:`_dominant_left_singular_vector`,
:func:`_effective_channel`, :func:`_rzf_precoders`, :func:`_mmse_sinr`, :func:`_received_sinr`,
:func:`_eve_sinr`), so the two can be compared function by function. The NumPy side
(:mod:`sagin.phy.link` on :mod:`sagin.phy.linalg`) is the plain dense formulation on LAPACK,
batched over realizations: the oracle the tests compare the kernel with (to rounding, and both
with the expanded matrices and a 40-digit reference), and the answer for the rare realization
where a closed form here is ill-conditioned (near-equal top singular values, a Gram that is not
numerically positive definite): :func:`serve_paths` reports those realizations as unsolved and
:func:`sagin.phy.link.serve_users` recomputes them. Which one runs is decided in one place per
kernel (:func:`sagin.phy.link.serve_users`, :func:`sagin.phy.channel.static_channel_gain`):
:data:`ENABLED` and the shapes the kernel covers (:func:`serve_applies`,
:func:`static_gains_apply`). ``SAGIN_NUMBA=0`` in the environment (or :data:`ENABLED` set to
False) turns the kernels off. Speed: ``docs/PERFORMANCE.md``.
"""

from __future__ import annotations

import math
import os
from types import ModuleType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.phy.linalg import PIVOT_TOLERANCE

__all__ = ["ENABLED", "serve_applies", "serve_paths", "static_gains", "static_gains_apply"]

numba: ModuleType | None
try:  # numba is a dependency; a broken install still leaves the NumPy path working
    import numba
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None

ENABLED = numba is not None and os.environ.get("SAGIN_NUMBA", "1") != "0"
"""Whether the link layer uses the compiled kernels (read at every dispatch, so tests can
switch it)."""

RESIDUAL_TOLERANCE = 1e-10
"""Relative residual ``||G v - lambda v|| / lambda_1`` of a closed-form eigenvector above which
the realization is handed back (near-degenerate top eigenvalues)."""

JACOBI_SWEEPS = 30
"""Most cyclic sweeps of the Jacobi eigensolver (q > 3); it converges quadratically, in 4-8
sweeps for the Grams here. A Gram not diagonal to rounding after them is handed back."""
JACOBI_GAP = 1e-6
"""Relative gap ``(lambda_1 - lambda_2) / lambda_1`` below which the Jacobi solver's top
eigenvector is handed back: its direction is then not determined by the channel (the closed
form declines the same near-double top eigenvalue)."""


def _jit(fn):  # type: ignore[no-untyped-def]
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True)(fn)


def _step(fn):  # type: ignore[no-untyped-def]
    """A step of :func:`_serve`, called per UAV and realization. Compiled without numba's
    reference counting (``_nrt=False``: the steps only read and write the caller's buffers,
    never allocate), whose atomic increments on every array argument made the split kernel
    ~9 % slower than the monolithic one; without them 4 % (numba's IR inlining: 9 %)."""
    if numba is None:  # pragma: no cover
        return fn
    return numba.njit(cache=True, nogil=True, _nrt=False)(fn)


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

    Closed form (the largest eigenvalue, then the null vector of ``G - lambda I`` as the
    largest cross product of two of its rows); returns False where the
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
def _jacobi_eigen(g, a, v):  # type: ignore[no-untyped-def]
    """Eigendecomposition of the (q, q) Hermitian ``g`` by cyclic Jacobi rotations (Golub and
    Van Loan, Algorithm 8.5.3, each complex pair first made real by a diagonal phase): on
    return the diagonal of ``a`` holds the eigenvalues, the columns of ``v`` the unit
    eigenvectors; False where ``g`` is zero or the sweeps do not converge. ``g`` is not
    changed; ``a`` and ``v`` are (q, q) work buffers."""
    q = g.shape[0]
    scale = 0.0
    for i in range(q):
        for j in range(q):
            a[i, j] = g[i, j]
            v[i, j] = 0j
            scale += g[i, j].real ** 2 + g[i, j].imag ** 2
        v[i, i] = 1.0 + 0j
        a[i, i] = a[i, i].real + 0j
    if not scale > 0.0:
        return False
    for _sweep in range(JACOBI_SWEEPS):
        off = 0.0
        for i in range(q):
            for j in range(i + 1, q):
                off += a[i, j].real ** 2 + a[i, j].imag ** 2
        if off <= 1e-32 * scale:  # diagonal to rounding
            return True
        for p in range(q - 1):
            for r in range(p + 1, q):
                apr = a[p, r]
                mag = math.sqrt(apr.real**2 + apr.imag**2)
                if not mag > 0.0:
                    continue
                e = apr / mag  # D = diag(1, conj(e)) makes the pair real: (D^H A D)_pr = mag
                tau = (a[r, r].real - a[p, p].real) / (2.0 * mag)
                if abs(tau) > 1e150:
                    t = 0.5 / tau
                else:
                    t = (1.0 if tau >= 0.0 else -1.0) / (abs(tau) + math.sqrt(1.0 + tau * tau))
                c = 1.0 / math.sqrt(1.0 + t * t)
                s = t * c
                # U = D J on (p, r): U_pp = c, U_pr = s, U_rp = -s conj(e), U_rr = c conj(e)
                u_pp, u_pr = c + 0j, s + 0j
                u_rp, u_rr = -s * e.conjugate(), c * e.conjugate()
                for k in range(q):  # A <- A U
                    akp, akr = a[k, p], a[k, r]
                    a[k, p] = akp * u_pp + akr * u_rp
                    a[k, r] = akp * u_pr + akr * u_rr
                for k in range(q):  # A <- U^H A
                    apk, ark = a[p, k], a[r, k]
                    a[p, k] = u_pp.conjugate() * apk + u_rp.conjugate() * ark
                    a[r, k] = u_pr.conjugate() * apk + u_rr.conjugate() * ark
                a[p, r] = 0j
                a[r, p] = 0j
                a[p, p] = a[p, p].real + 0j
                a[r, r] = a[r, r].real + 0j
                for k in range(q):  # V <- V U
                    vkp, vkr = v[k, p], v[k, r]
                    v[k, p] = vkp * u_pp + vkr * u_rp
                    v[k, r] = vkp * u_pr + vkr * u_rr
    return False


@_jit
def _largest_eigenvalue_jacobi(g, a, v):  # type: ignore[no-untyped-def]
    """:func:`_largest_eigenvalue` for q > 3 (:func:`_jacobi_eigen`); NaN where it does not
    converge."""
    if not _jacobi_eigen(g, a, v):
        return math.nan
    top = a[0, 0].real
    for i in range(1, g.shape[0]):
        top = max(top, a[i, i].real)
    return top


@_jit
def _top_eigenvector_jacobi(g, out, a, v):  # type: ignore[no-untyped-def]
    """:func:`_top_eigenvector` for q > 3: the unit top eigenvector of ``g`` into ``out`` by
    :func:`_jacobi_eigen`; False where it does not converge, the top eigenvalue is within
    :data:`JACOBI_GAP` of the next, or the residual exceeds :data:`RESIDUAL_TOLERANCE`."""
    q = g.shape[0]
    if not _jacobi_eigen(g, a, v):
        return False
    top = 0
    for i in range(1, q):
        if a[i, i].real > a[top, top].real:
            top = i
    lam = a[top, top].real
    second = -math.inf
    for i in range(q):
        if i != top:
            second = max(second, a[i, i].real)
    if not lam > 0.0 or lam - second <= JACOBI_GAP * lam:
        return False
    for i in range(q):
        out[i] = v[i, top]
    res = 0.0
    lam_v = 0j
    for i in range(q):  # v^H G v
        acc = 0j
        for j in range(q):
            acc += g[i, j] * out[j]
        lam_v += out[i].conjugate() * acc
    for i in range(q):  # ||G v - (v^H G v) v||
        acc = 0j
        for j in range(q):
            acc += g[i, j] * out[j]
        d = acc - lam_v * out[i]
        res += d.real**2 + d.imag**2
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
def _row_gram(e, out):  # type: ignore[no-untyped-def]
    """``out = E E^H`` of the (M, q) ``e``: the smaller Gram where M < q (same top eigenvalue
    as ``E^H E``, and its top eigenvector is E's dominant left singular vector)."""
    m_rx, q = e.shape
    for i in range(m_rx):
        for j in range(m_rx):
            acc = 0j
            for k in range(q):
                acc += e[i, k] * e[j, k].conjugate()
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


@_step
def _dominant_left_singular_vector(rx, gains, r_tx, r, u, e, gram_e, y, v0, gram_m, wa, wv):  # type: ignore[no-untyped-def]
    """``v0`` of one UAV's ``H = A_r diag(g) A_t^H``
    (:func:`sagin.phy.link.dominant_left_singular_vectors`).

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
        _row_gram(e, gram_m)
        if m_rx <= 3:
            ok = _top_eigenvector(gram_m, v0)
        else:
            ok = _top_eigenvector_jacobi(gram_m, v0, wa, wv)
        return 1.0 if ok else math.nan  # v0 is a unit vector already
    _column_gram(e, gram_e)
    if q <= 3:
        if not _top_eigenvector(gram_e, y):
            return math.nan
    elif not _top_eigenvector_jacobi(gram_e, y, wa, wv):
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


@_step
def _effective_channel(v0, inv_norm, rx, gains, tx, r, u, c, h_eff):  # type: ignore[no-untyped-def]
    """``h_u = v0^H H_u`` (:func:`sagin.phy.link.effective_channels`) into row ``u`` of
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


@_step
def _rzf_precoders(h_eff, alpha, gram, xw):  # type: ignore[no-untyped-def]
    """RZF/MMSE precoders (:func:`sagin.phy.link.rzf_precoders`): the rows of ``xw`` (n, K) are
    the conjugated unit-norm columns of ``W = Heff^H (Heff Heff^H + alpha I)^-1``, by a
    Cholesky factorization of the regularized Gram in ``gram``; False where it is not
    numerically positive definite."""
    n, k_tx = h_eff.shape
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
    return True


@_step
def _mmse_sinr(u, tx, gains, r_rx, r, xw, sp, x, t, qm, z):  # type: ignore[no-untyped-def]
    """UAV ``u``'s SINR with MMSE combining (:func:`sagin.phy.link.mmse_sinr`) in its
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
    if not _cholesky(qm, q_rx):
        return math.nan
    tot = 0.0
    for i in range(q_rx):  # t_u^H Q^-1 t_u = ||L^-1 t_u||^2
        acc = t[u, i]
        for p in range(i):
            acc -= qm[i, p] * z[p]
        z[i] = acc / qm[i, i].real
        tot += z[i].real ** 2 + z[i].imag ** 2
    return tot


@_step
def _received_sinr(u, h_eff, xw, power, noise):  # type: ignore[no-untyped-def]
    """UAV ``u``'s SINR with its ``v0`` as combiner (:func:`sagin.phy.link.received_sinr`,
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


@_step
def _eve_sinr(g_eve, r, xw, power, eve_noise, eve_rx, esinr):  # type: ignore[no-untyped-def]
    """Eve's SINR for every message (:func:`sagin.phy.link.eve_sinr`) into row ``r`` of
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


@_jit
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


@_jit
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
                _column_gram(e, g)
                out[u, s] = _largest_eigenvalue(g)
            elif m_rx < q:  # more paths than antennas: the (M, M) Gram E E^H
                _row_gram(e, g_m)
                if m_rx <= 3:
                    out[u, s] = _largest_eigenvalue(g_m)
                else:
                    out[u, s] = _largest_eigenvalue_jacobi(g_m, wa, wv)
            else:
                _column_gram(e, g)
                out[u, s] = _largest_eigenvalue_jacobi(g, wa, wv)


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
