"""The link layer's linear algebra: the compiled kernel's closed-form small Hermitian
eigenproblems (sagin.phy.kernels.hermitian) against LAPACK, and the NumPy reference
(sagin.phy.linalg) against independent formulations (SVD, explicit solves)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.phy import linalg
from sagin.phy.kernels import hermitian

HYP = settings(derandomize=True, deadline=None, max_examples=80)


def _cn(rng: np.random.Generator, *shape: int) -> np.ndarray:
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)


def _psd(rng: np.random.Generator, p: int, d: int, rank: int, scale: float = 1.0) -> np.ndarray:
    x = _cn(rng, p, d, rank) * scale
    return x @ np.conj(np.swapaxes(x, -1, -2))


def _check_eigvecs(g: np.ndarray, v: np.ndarray) -> None:
    """v is a unit vector and the Rayleigh quotient is eigvalsh's largest eigenvalue."""
    lam = np.linalg.eigvalsh(g)[..., -1]
    np.testing.assert_allclose(np.linalg.norm(v, axis=-1), 1.0, rtol=1e-12)
    rq = np.einsum("...i,...ij,...j->...", np.conj(v), g, v).real
    np.testing.assert_allclose(rq, lam, rtol=1e-9, atol=1e-12 * np.max(np.abs(lam)))


def _closed_form(g: np.ndarray) -> tuple[float, np.ndarray | None]:
    """The kernel's largest eigenvalue and top eigenvector of one (d, d) Hermitian ``g``
    (d <= 3); the vector is None where the kernel hands the problem back."""
    g = np.ascontiguousarray(g, np.complex128)
    v = np.empty(g.shape[0], np.complex128)
    return hermitian.largest_eigenvalue(g), (v if hermitian.top_eigenvector(g, v) else None)


@pytest.mark.parametrize("d", [1, 2, 3])
@pytest.mark.parametrize("rank", [1, 2, 3, 6])
def test_closed_form_eigenpairs_match_lapack(rng, d, rank):
    """Random PSD matrices (rank-deficient too): the closed form answers and is exact."""
    for g in _psd(rng, 100, d, rank):
        lam, v = _closed_form(g)
        ref = np.linalg.eigvalsh(g)[-1]
        np.testing.assert_allclose(lam, ref, rtol=1e-10, atol=1e-12)
        assert v is not None
        _check_eigvecs(g[None], v[None])


@pytest.mark.parametrize("d", [2, 3])
def test_closed_form_hands_degenerate_matrices_back(d):
    """Multiple top eigenvalues (identity, diag(2, 2, 1)) and the zero matrix: the kernel
    declines (its realization goes to the NumPy reference), which answers them exactly."""
    eye = np.eye(d, dtype=complex)
    top2 = np.diag([2.0, 2.0, 1.0][:d]).astype(complex)
    zero = np.zeros((d, d), complex)
    for g in (eye, top2, 1e-20 * eye, zero):
        _, v = _closed_form(g)
        assert v is None
        ref = linalg.dominant_eigenvectors(g[None])
        assert np.all(np.isfinite(ref))
        lam = np.linalg.eigvalsh(g)[-1]
        rq = np.einsum("pi,pij,pj->p", np.conj(ref), g[None], ref).real
        np.testing.assert_allclose(rq, lam, rtol=1e-12, atol=1e-300)


@HYP
@given(
    d=st.integers(1, 3),
    log_scale=st.floats(-30.0, 10.0),
    gap=st.floats(1e-9, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_closed_form_with_prescribed_spectrum(d, log_scale, gap, seed):
    """Random unitary U, spectrum (1, 1 - gap, ...) at any scale: the top eigenvalue is exact
    however close the top two are, and a vector the residual check accepts is exact too (it
    rejects the ill-conditioned ones rather than answer badly)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(_cn(rng, d, d))
    spec = np.concatenate([[1.0], (1.0 - gap) * rng.uniform(0.0, 1.0, d - 1)])
    spec[1:2] = 1.0 - gap
    spec = spec[:d] * 10.0**log_scale
    g = (q * spec) @ np.conj(q.T)
    g = 0.5 * (g + np.conj(g.T))
    lam, v = _closed_form(g)
    if not np.isnan(lam):
        np.testing.assert_allclose(lam, spec[0], rtol=1e-9)
    if v is not None:
        np.testing.assert_allclose(np.linalg.norm(v), 1.0, rtol=1e-12)
        np.testing.assert_allclose((np.conj(v) @ g @ v).real, spec[0], rtol=1e-9)
    if gap > 1e-3:
        assert v is not None  # well separated: the closed form answers


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
def test_reference_eigenpairs(rng, d):
    g = _psd(rng, 50, d, 3)
    lam = linalg.largest_eigenvalues(g)
    np.testing.assert_allclose(lam, np.linalg.svd(g, compute_uv=False)[:, 0], rtol=1e-10)
    _check_eigvecs(g, linalg.dominant_eigenvectors(g))


@pytest.mark.parametrize(("m", "k"), [(4, 3), (4, 1), (1, 16), (3, 3), (64, 1), (4, 16)])
def test_dominant_left_singular_vectors_and_values(rng, m, k):
    h = _cn(rng, 7, m, k)
    s = np.linalg.svd(h, compute_uv=False)[:, 0]
    v = linalg.dominant_left_singular_vectors(h)
    np.testing.assert_allclose(
        np.linalg.norm(np.einsum("pm,pmk->pk", np.conj(v), h), axis=-1), s, rtol=1e-10
    )
    np.testing.assert_allclose(linalg.largest_singular_values_squared(h), s**2, rtol=1e-10)


def test_batch_shape_is_kept(rng):
    g = _psd(rng, 24, 3, 3).reshape(2, 3, 4, 3, 3)
    assert linalg.dominant_eigenvectors(g).shape == (2, 3, 4, 3)
    assert linalg.largest_eigenvalues(g).shape == (2, 3, 4)


@pytest.mark.parametrize("d", [1, 2, 3, 4, 6])
def test_inverse_quadratic_forms_match_solve(rng, d):
    """t^H Q^-1 t by Cholesky equals an LU solve, well and badly scaled."""
    for scale in (1.0, 1e6):
        x = _cn(rng, 50, d, 7) * scale
        q = np.eye(d) + x @ np.conj(np.swapaxes(x, -1, -2))
        t = _cn(rng, 50, d) * scale
        ref = np.sum(np.conj(t) * np.linalg.solve(q, t[..., None])[..., 0], axis=-1).real
        np.testing.assert_allclose(linalg.inverse_quadratic_forms(q, t), ref, rtol=1e-9)


def test_hermitian_solve_matches_solve_and_refuses_indefinite(rng):
    x = _cn(rng, 20, 4, 6)
    a = 1e-3 * np.eye(4) + x @ np.conj(np.swapaxes(x, -1, -2))
    b = _cn(rng, 20, 4, 2)
    np.testing.assert_allclose(linalg.hermitian_solve(a, b), np.linalg.solve(a, b), rtol=1e-9)
    with pytest.raises(np.linalg.LinAlgError):
        linalg.hermitian_solve(-a, b)


def test_psd_solve_is_cholesky_where_definite_and_the_pseudo_inverse_where_singular(rng):
    """A definite batch takes the Cholesky solve unchanged; a batch with one singular matrix
    (rank 2 of 4, as the zero-forcing Gram of 4 UAVs on 2 antennas) is solved by the
    pseudo-inverse, for every matrix of the batch, and stays finite."""
    b = _cn(rng, 6, 4, 3)
    definite = 1e-3 * np.eye(4) + _psd(rng, 6, 4, 6)
    np.testing.assert_array_equal(
        linalg.psd_solve(definite, b), linalg.hermitian_solve(definite, b)
    )
    mixed = definite.copy()
    mixed[2] = _psd(rng, 1, 4, 2)[0]
    with pytest.raises(np.linalg.LinAlgError):
        linalg.hermitian_solve(mixed, b)
    x = linalg.psd_solve(mixed, b)
    assert np.all(np.isfinite(x))
    np.testing.assert_allclose(x, np.linalg.pinv(mixed, hermitian=True) @ b, rtol=1e-8, atol=0)
