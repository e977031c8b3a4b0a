"""Compiled solvers of the small Hermitian matrices of the link kernel (Sec. V-E): the top
eigenpair of a Gram matrix and the Cholesky factor of a regularized one.

Up to 3 x 3 the largest eigenvalue is in closed form (the trigonometric solution of the
characteristic cubic, Smith 1961) and its eigenvector is a cross product of two rows of
``G - lambda I``, residual-checked; beyond, cyclic Jacobi rotations (Golub and Van Loan,
Sec. 8.5; residual- and gap-checked). Each returns False (or NaN) where its answer is
ill-conditioned, so that the caller hands that realization to the NumPy reference
(:mod:`sagin.phy.linalg`). Every function writes into buffers its caller owns.
"""

from __future__ import annotations

import math

from sagin.phy.kernels.jit import jit
from sagin.phy.linalg import PIVOT_TOLERANCE

__all__ = [
    "JACOBI_GAP",
    "JACOBI_SWEEPS",
    "RESIDUAL_TOLERANCE",
    "cholesky",
    "column_gram",
    "jacobi_eigen",
    "largest_eigenvalue",
    "largest_eigenvalue_jacobi",
    "row_gram",
    "top_eigenvector",
    "top_eigenvector_jacobi",
]

RESIDUAL_TOLERANCE = 1e-10
"""Relative residual ``||G v - lambda v|| / lambda_1`` of a closed-form eigenvector above which
the realization is handed back (near-degenerate top eigenvalues)."""

JACOBI_SWEEPS = 30
"""Most cyclic sweeps of the Jacobi eigensolver (q > 3), which converges quadratically, far
within them for the Grams here (``docs/PERFORMANCE.md``). A Gram not diagonal to rounding
after them is handed back."""
JACOBI_GAP = 1e-6
"""Relative gap ``(lambda_1 - lambda_2) / lambda_1`` below which the Jacobi solver's top
eigenvector is handed back: its direction is then not determined by the channel (the closed
form declines the same near-double top eigenvalue)."""


@jit
def largest_eigenvalue(g):  # type: ignore[no-untyped-def]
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


@jit
def top_eigenvector(g, out):  # type: ignore[no-untyped-def]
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
    lam = largest_eigenvalue(g)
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


@jit
def jacobi_eigen(g, a, v):  # type: ignore[no-untyped-def]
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


@jit
def largest_eigenvalue_jacobi(g, a, v):  # type: ignore[no-untyped-def]
    """:func:`largest_eigenvalue` for q > 3 (:func:`jacobi_eigen`); NaN where it does not
    converge."""
    if not jacobi_eigen(g, a, v):
        return math.nan
    top = a[0, 0].real
    for i in range(1, g.shape[0]):
        top = max(top, a[i, i].real)
    return top


@jit
def top_eigenvector_jacobi(g, out, a, v):  # type: ignore[no-untyped-def]
    """:func:`top_eigenvector` for q > 3: the unit top eigenvector of ``g`` into ``out`` by
    :func:`jacobi_eigen`; False where it does not converge, the top eigenvalue is within
    :data:`JACOBI_GAP` of the next, or the residual exceeds :data:`RESIDUAL_TOLERANCE`."""
    q = g.shape[0]
    if not jacobi_eigen(g, a, v):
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


@jit
def column_gram(e, out):  # type: ignore[no-untyped-def]
    """``out = E^H E`` of the (M, q) ``e`` (the Gram whose top eigenpair gives sigma_max)."""
    m_rx, q = e.shape
    for i in range(q):
        for j in range(q):
            acc = 0j
            for m in range(m_rx):
                acc += e[m, i].conjugate() * e[m, j]
            out[i, j] = acc


@jit
def row_gram(e, out):  # type: ignore[no-untyped-def]
    """``out = E E^H`` of the (M, q) ``e``: the smaller Gram where M < q (same top eigenvalue
    as ``E^H E``, and its top eigenvector is E's dominant left singular vector)."""
    m_rx, q = e.shape
    for i in range(m_rx):
        for j in range(m_rx):
            acc = 0j
            for k in range(q):
                acc += e[i, k] * e[j, k].conjugate()
            out[i, j] = acc


@jit
def cholesky(a, n):  # type: ignore[no-untyped-def]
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
