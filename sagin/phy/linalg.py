"""Batched small Hermitian eigenproblems of the link layer (the SVD step of Sec. V-E).

The link layer needs, for every served UAV and fast-fading realization, the dominant left
singular vector of its channel (the receive beam that defines the effective channel of the
RZF precoder) and, for the observations, the largest singular value of every candidate
channel. The link layer solves ~10^3 of these tiny problems per slot, where batched LAPACK
(``numpy.linalg.eigh``) pays a per-matrix cost (``docs/PERFORMANCE.md``), so this module uses
exact closed forms where the problem is small:

- ``d <= 3``: the largest eigenvalue of a Hermitian matrix from its characteristic polynomial
  (the trigonometric solution of the cubic, Smith 1961), its eigenvector as the null vector
  of ``G - lambda_1 I`` (a cross product of two of its rows, the best-conditioned pair);
- ``d >= 4``: repeated squaring (small ``d``) or power iteration (large, rank-one ``d``).

Every eigenvector is checked by its residual ``||G v - lambda v|| <= 1e-10 lambda_1``;
entries that fail (near-degenerate top eigenvalues, where no method is well conditioned) are
recomputed by ``numpy.linalg.eigh``. The path form of the channels (:class:`sagin.phy.channel.
LowRankChannels`) brings the A2G problems down to ``d = L = 3`` paths and the A2S ones to
``d = 1``.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "dominant_eigenvectors",
    "dominant_left_singular_vectors",
    "inverse_quadratic_forms",
    "largest_eigenvalues",
    "largest_singular_values_squared",
    "norms",
]


def norms(x: ArrayLike, axis: int = -1, keepdims: bool = False) -> NDArray[np.float64]:
    """Euclidean norms of complex vectors along ``axis``: ``sqrt(sum(re^2 + im^2))``.

    ``numpy.linalg.norm`` takes ``abs`` of each complex entry first, twice as slow here.
    """
    x = np.asarray(x)
    return np.sqrt(np.sum(x.real**2 + x.imag**2, axis=axis, keepdims=keepdims))


RESIDUAL_TOLERANCE = 1e-10
"""Relative residual ``||G v - lambda v|| / lambda_1`` above which ``eigh`` recomputes."""


def _largest_eigenvalue_3(g: NDArray[np.complex128]) -> NDArray[np.float64]:
    """Largest eigenvalue of each (P, 3, 3) Hermitian matrix, in closed form.

    ``lambda_1 = q + 2 p cos(phi)`` with ``q = tr G / 3``, ``p = ||G - q I||_F / sqrt 6``,
    ``phi = arccos(det((G - q I) / p) / 2) / 3``: the trigonometric solution of the
    characteristic cubic, whose three roots are real for a Hermitian matrix. Where the top
    two eigenvalues (nearly) coincide the formula is ill-conditioned and LAPACK answers.
    """
    a00, a11, a22 = g[:, 0, 0].real, g[:, 1, 1].real, g[:, 2, 2].real
    a01, a02, a12 = g[:, 0, 1], g[:, 0, 2], g[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    b00, b11, b22 = a00 - q, a11 - q, a22 - q
    s01, s02, s12 = (
        a01.real**2 + a01.imag**2,
        a02.real**2 + a02.imag**2,
        a12.real**2 + a12.imag**2,
    )
    p = np.sqrt((b00**2 + b11**2 + b22**2 + 2.0 * (s01 + s02 + s12)) / 6.0)
    # det(G - qI) of a Hermitian matrix: real.
    det = (
        b00 * b11 * b22 + 2.0 * (a01 * a12 * np.conj(a02)).real - b00 * s12 - b11 * s02 - b22 * s01
    )
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.clip(det / (2.0 * p**3), -1.0, 1.0)
    r = np.where(p > 0.0, r, 1.0)  # G = qI: every eigenvalue is q
    lam = q + 2.0 * p * np.cos(np.arccos(r) / 3.0)
    # r -> -1 is a double top eigenvalue, where arccos turns rounding e into sqrt(e): LAPACK.
    near = r < -1.0 + 1e-6
    if near.any():
        lam[near] = np.linalg.eigvalsh(g[near])[:, -1]
    return lam


def largest_eigenvalues(g: ArrayLike) -> NDArray[np.float64]:
    """Largest eigenvalue of each (..., d, d) Hermitian matrix (closed form for d <= 3).

    :return: (...,) float64; equals ``numpy.linalg.eigvalsh(g)[..., -1]`` to rounding.
    """
    g = np.asarray(g)
    batch, d = g.shape[:-2], g.shape[-1]
    flat = g.reshape(-1, d, d)
    if d == 1:
        out = flat[:, 0, 0].real.copy()
    elif d == 2:
        a, c, b = flat[:, 0, 0].real, flat[:, 1, 1].real, flat[:, 0, 1]
        out = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + np.abs(b) ** 2)
    elif d == 3:
        out = _largest_eigenvalue_3(flat.astype(np.complex128, copy=False))
    else:
        out = np.linalg.eigvalsh(flat)[:, -1]
    return out.reshape(batch)


def _null_vectors_3(a: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """A null vector of each (P, 3, 3) matrix of rank 2: the largest of its rows' cross products.

    With the bilinear cross product ``x = r_i x r_j``, ``r_i . x = r_j . x = 0``, so ``A x``
    vanishes when the third row depends on the first two.
    """
    # Rows i, j -> cross product of the pairs (0, 1), (0, 2), (1, 2), component-wise.
    i, j = np.array([0, 0, 1]), np.array([1, 2, 2])
    ri, rj = a[:, i], a[:, j]  # (P, 3 pairs, 3)
    c = np.empty_like(ri)
    c[..., 0] = ri[..., 1] * rj[..., 2] - ri[..., 2] * rj[..., 1]
    c[..., 1] = ri[..., 2] * rj[..., 0] - ri[..., 0] * rj[..., 2]
    c[..., 2] = ri[..., 0] * rj[..., 1] - ri[..., 1] * rj[..., 0]
    norms = np.sum(c.real**2 + c.imag**2, axis=-1)
    return c[np.arange(a.shape[0]), np.argmax(norms, axis=1)]


def _squaring_eigenvectors(g: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Dominant directions of (P, d, d) Hermitian PSD matrices, ``d >= 4`` (unchecked).

    Small ``d``: repeated squaring ``G^(2^7)`` with traces normalized; its largest column is
    the dominant direction up to ``(l2/l1)^128``. Large ``d`` (the A2S Grams, rank one): power
    iteration from the largest column, exact at once for rank one.
    """
    p, d = g.shape[0], g.shape[-1]
    rows = np.arange(p)
    if d < 16:
        a = g / np.maximum(np.einsum("pii->p", g).real, 1e-300)[:, None, None]
        for _ in range(7):  # G^128
            a = a @ a
            a /= np.maximum(np.einsum("pii->p", a).real, 1e-300)[:, None, None]
        return a[rows, :, np.argmax(norms(a, axis=-2), axis=-1)]
    v = g[rows, :, np.argmax(norms(g, axis=-2), axis=-1)]
    for _ in range(3):
        v = v / np.maximum(norms(v, keepdims=True), 1e-300)
        v = np.einsum("pij,pj->pi", g, v)
    return v


def dominant_eigenvectors(g: ArrayLike) -> NDArray[np.complex128]:
    """Unit eigenvector of the largest eigenvalue of each (..., d, d) Hermitian PSD matrix.

    Closed form for ``d <= 3``, repeated squaring / power iteration above; every result whose
    residual ``||G v - (v^H G v) v||`` is not below 1e-10 of ``lambda_1`` (near-degenerate top
    eigenvalues) is recomputed by ``numpy.linalg.eigh``. The phase of each vector is arbitrary.

    :return: (..., d) complex128 with unit norm.
    """
    g = np.asarray(g, dtype=np.complex128)
    batch, d = g.shape[:-2], g.shape[-1]
    g = g.reshape(-1, d, d)
    if d == 1:
        return np.ones((*batch, 1), np.complex128)
    if d == 2:
        a, c, b = g[:, 0, 0].real, g[:, 1, 1].real, g[:, 0, 1]
        lam = 0.5 * (a + c) + np.sqrt(0.25 * (a - c) ** 2 + np.abs(b) ** 2)
        # (lam - c, conj b) and (b, lam - a) both solve (G - lam I) v = 0; the first is the
        # larger where a >= c (then lam - c >= |b|).
        v = np.where(
            (a >= c)[:, None],
            np.stack([lam - c, np.conj(b)], axis=-1),
            np.stack([b, lam - a], axis=-1),
        )
    elif d == 3:
        lam = _largest_eigenvalue_3(g)
        # The cast: g is declared ArrayLike, so to mypy its dtype is lost (numpy's stubs then
        # pick their float64 overload for the difference).
        v = _null_vectors_3(cast(NDArray[np.complex128], g - lam[:, None, None] * np.eye(3)))
    else:
        v = _squaring_eigenvectors(g)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = v / norms(v, keepdims=True)
        gv = (g @ v[..., None])[..., 0]
        lam_v = np.sum(np.conj(v) * gv, axis=-1)
        residual = norms(gv - lam_v[:, None] * v)
        bad = ~(residual <= RESIDUAL_TOLERANCE * np.abs(lam_v))
    if bad.any():
        v[bad] = np.linalg.eigh(g[bad])[1][..., :, -1]
    return v.reshape((*batch, d))


SMALL = 4
"""Systems up to this size are solved entry by entry (vectorized over the batch): LAPACK's
per-matrix call cost dominates such sizes (``docs/PERFORMANCE.md``)."""


def _gram(h: NDArray[np.complex128], left: bool) -> NDArray[np.complex128]:
    """``H H^H`` (left) or ``H^H H`` of each (..., M, K) matrix, on BLAS (contiguous operands:
    a transposed operand drops complex128 matmul to a slow generic loop)."""
    hh = np.ascontiguousarray(np.conj(np.swapaxes(h, -1, -2)))
    return h @ hh if left else hh @ h


def inverse_quadratic_forms(q: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """``t^H Q^-1 t`` for each (..., d, d) Hermitian positive definite ``Q`` and (..., d) ``t``.

    Small ``d``: a Cholesky factorization ``Q = L L^H`` written out entry by entry and one
    forward substitution ``L z = t``, so the form is ``||z||^2`` (backward stable, no explicit
    inverse); larger ``d``: ``numpy.linalg.solve``.

    :return: (...,) float64.
    """
    q = np.asarray(q, dtype=np.complex128)
    t = np.asarray(t, dtype=np.complex128)
    d = q.shape[-1]
    if d > SMALL:
        x = np.linalg.solve(q, t[..., None])[..., 0]
        return np.sum(np.conj(t) * x, axis=-1).real
    low = np.zeros(q.shape, np.complex128)
    diag = np.empty(q.shape[:-1])
    for j in range(d):
        s = q[..., j, j].real - np.sum(low[..., j, :j].real ** 2 + low[..., j, :j].imag ** 2, -1)
        diag[..., j] = np.sqrt(s)
        for i in range(j + 1, d):
            acc = q[..., i, j] - np.sum(low[..., i, :j] * np.conj(low[..., j, :j]), axis=-1)
            low[..., i, j] = acc / diag[..., j]
    z = np.empty(t.shape, np.complex128)
    for i in range(d):
        acc = t[..., i] - np.sum(low[..., i, :i] * z[..., :i], axis=-1) if i else t[..., i]
        z[..., i] = acc / diag[..., i]
    return np.sum(z.real**2 + z.imag**2, axis=-1)


def dominant_left_singular_vectors(h: ArrayLike) -> NDArray[np.complex128]:
    """Unit dominant left singular vector ``v0`` of each (..., M, K) matrix.

    The dominant eigenvector of the smaller Gram matrix (``H H^H`` or ``H^H H``), by
    :func:`dominant_eigenvectors`.

    :return: (..., M) complex128 with ``||v0|| = 1``; ``|v0^H H|`` is the largest singular value.
    """
    h = np.ascontiguousarray(h, dtype=np.complex128)
    m, k = h.shape[-2:]
    left = m <= k
    v = dominant_eigenvectors(_gram(h, left))  # (..., d)
    if left:
        return v
    u = (h @ v[..., None])[..., 0]
    return u / norms(u, keepdims=True)


def largest_singular_values_squared(h: ArrayLike) -> NDArray[np.float64]:
    """Squared largest singular value ``sigma_max^2`` of each (..., M, K) matrix.

    The largest eigenvalue of the smaller Gram matrix (closed form when that is <= 3 x 3).
    """
    h = np.ascontiguousarray(h, dtype=np.complex128)
    m, k = h.shape[-2:]
    return largest_eigenvalues(_gram(h, m <= k))
