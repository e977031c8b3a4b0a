"""Dense linear algebra of the link layer's NumPy reference (the SVD step of Sec. V-E).

The link layer needs, for every served UAV and fast-fading realization, the dominant left
singular vector of its channel (the receive beam that defines the effective channel of the
RZF precoder), for the observations the largest singular value of every candidate channel,
and Hermitian positive definite solves (the RZF precoder, MMSE combining). Here they are the
plain dense formulations on LAPACK, batched over every leading axis: ``numpy.linalg.eigh`` /
``eigvalsh`` of the smaller Gram matrix, and a Cholesky factorization followed by two
triangular solves (as Sionna's RZF precoder), never an explicit inverse. A Gram that may be
singular (zero forcing, :func:`psd_solve`) falls back to the pseudo-inverse.

This is the reference and the fallback: the hot path is the compiled kernel
(:mod:`sagin.phy.kernels`, closed forms for the tiny problems of the path form), which the
tests compare with these functions to rounding.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "PIVOT_TOLERANCE",
    "dominant_eigenvectors",
    "dominant_left_singular_vectors",
    "hermitian_solve",
    "inverse_quadratic_forms",
    "largest_eigenvalues",
    "largest_singular_values_squared",
    "norms",
    "psd_solve",
]

PIVOT_TOLERANCE = 8 * np.finfo(np.float64).eps
"""A Cholesky pivot must exceed this times the matrix size times its diagonal entry for the
matrix to count as numerically definite (here and in the compiled kernel's Cholesky)."""


def norms(x: ArrayLike, axis: int = -1, keepdims: bool = False) -> NDArray[np.float64]:
    """Euclidean norms of complex vectors along ``axis``: ``sqrt(sum(re^2 + im^2))``.

    ``numpy.linalg.norm`` takes ``abs`` of each complex entry first, twice as slow here.
    """
    x = np.asarray(x)
    return np.sqrt(np.sum(x.real**2 + x.imag**2, axis=axis, keepdims=keepdims))


def largest_eigenvalues(g: ArrayLike) -> NDArray[np.float64]:
    """Largest eigenvalue of each (..., d, d) Hermitian matrix (``numpy.linalg.eigvalsh``).

    :return: (...,) float64.
    """
    return np.linalg.eigvalsh(np.asarray(g))[..., -1]


def dominant_eigenvectors(g: ArrayLike) -> NDArray[np.complex128]:
    """Unit eigenvector of the largest eigenvalue of each (..., d, d) Hermitian matrix
    (``numpy.linalg.eigh``); the phase of each vector is arbitrary.

    :return: (..., d) complex128 with unit norm.
    """
    return np.linalg.eigh(np.asarray(g, dtype=np.complex128))[1][..., :, -1]


def _cholesky_solve(
    low: NDArray[np.complex128], b: NDArray[np.complex128]
) -> NDArray[np.complex128]:
    """``x = (L L^H)^-1 b`` from the lower Cholesky factor ``L``: ``L z = b``, ``L^H x = z``.

    NumPy has no triangular solver; ``numpy.linalg.solve`` on a triangular matrix needs no
    pivoting and is exact to rounding (SciPy's batched ``solve_triangular`` loops in Python).
    """
    z = np.linalg.solve(low, b)
    return cast(NDArray[np.complex128], np.linalg.solve(np.conj(np.swapaxes(low, -1, -2)), z))


def hermitian_solve(a: ArrayLike, b: ArrayLike) -> NDArray[np.complex128]:
    """``A^-1 B`` for each (..., d, d) Hermitian positive definite ``A`` and (..., d, c) ``B``,
    by a Cholesky factorization and two triangular solves.

    :raises numpy.linalg.LinAlgError: an ``A`` that is not positive definite (e.g. the zero
        forcing Gram of more UAVs than antennas).
    """
    a = np.asarray(a, dtype=np.complex128)
    return _cholesky_solve(np.linalg.cholesky(a), np.asarray(b, dtype=np.complex128))


def psd_solve(a: ArrayLike, b: ArrayLike) -> NDArray[np.complex128]:
    """``A^+ B`` for each (..., d, d) Hermitian positive semidefinite ``A`` and (..., d, c) ``B``.

    Where every ``A`` of the batch is numerically definite (each Cholesky pivot above
    :data:`PIVOT_TOLERANCE` ``d`` times its diagonal entry, the compiled kernel's test) this is
    :func:`hermitian_solve`. Otherwise the batch takes the pseudo-inverse (``eigh``; eigenvalues
    at or below :data:`PIVOT_TOLERANCE` ``d`` times the largest count as zero), the
    minimum-norm least-squares solution: for the zero-forcing Gram ``Heff Heff^H`` of UAVs
    whose effective channels are linearly dependent (more UAVs than antennas, or several on one
    satellite, whose single-path channels are nearly parallel) no precoder nulls every other
    UAV, and ``Heff^+`` is the limit of the RZF precoder as its regularization goes to 0.
    A matrix with a NaN or infinite entry gives NaN, as the Cholesky solve does.

    :return: (..., d, c) complex128.
    """
    a = np.asarray(a, dtype=np.complex128)
    b = np.asarray(b, dtype=np.complex128)
    d = a.shape[-1]
    try:
        low = np.linalg.cholesky(a)
    except np.linalg.LinAlgError:
        low = None
    if low is not None:
        pivots = np.diagonal(low, axis1=-2, axis2=-1).real ** 2
        # NaN compares False: a matrix of NaNs (a zero channel upstream) stays NaN, as before.
        if not np.any(pivots <= PIVOT_TOLERANCE * d * np.diagonal(a, axis1=-2, axis2=-1).real):
            return _cholesky_solve(low, b)
    batch = np.broadcast_shapes(a.shape[:-2], b.shape[:-2])
    a, b = np.broadcast_to(a, (*batch, d, d)), np.broadcast_to(b, (*batch, *b.shape[-2:]))
    out = np.full(b.shape, np.nan, dtype=np.complex128)
    finite = np.all(np.isfinite(a), axis=(-2, -1))
    lam, vec = np.linalg.eigh(a[finite])
    keep = lam > PIVOT_TOLERANCE * d * lam[..., -1:]
    inv = np.where(keep, 1.0 / np.where(keep, lam, 1.0), 0.0)
    vh = np.conj(np.swapaxes(vec, -1, -2))
    out[finite] = vec @ (inv[..., None] * (vh @ b[finite]))
    return out


def inverse_quadratic_forms(q: ArrayLike, t: ArrayLike) -> NDArray[np.float64]:
    """``t^H Q^-1 t`` for each (..., d, d) Hermitian positive definite ``Q`` and (..., d) ``t``:
    with ``Q = L L^H`` it is ``||L^-1 t||^2`` (one triangular solve; backward stable).

    :return: (...,) float64.
    """
    low = np.linalg.cholesky(np.asarray(q, dtype=np.complex128))
    z = np.linalg.solve(low, np.asarray(t, dtype=np.complex128)[..., None])[..., 0]
    return np.sum(z.real**2 + z.imag**2, axis=-1)


def _gram(h: NDArray[np.complex128], left: bool) -> NDArray[np.complex128]:
    """``H H^H`` (left) or ``H^H H`` of each (..., M, K) matrix, on BLAS (contiguous operands:
    a transposed operand drops complex128 matmul to a slow generic loop)."""
    hh = np.ascontiguousarray(np.conj(np.swapaxes(h, -1, -2)))
    return h @ hh if left else hh @ h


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
    """Squared largest singular value ``sigma_max^2`` of each (..., M, K) matrix: the largest
    eigenvalue of the smaller Gram matrix."""
    h = np.ascontiguousarray(h, dtype=np.complex128)
    m, k = h.shape[-2:]
    return largest_eigenvalues(_gram(h, m <= k))
