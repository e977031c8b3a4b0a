"""Closed-form small Hermitian eigenproblems (sagin.phy.linalg) against LAPACK (numpy.linalg)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.phy import linalg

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


@pytest.mark.parametrize("d", [1, 2, 3, 4, 5])
@pytest.mark.parametrize("rank", [1, 2, 3, 6])
def test_largest_eigenvalue_and_vector_match_lapack(rng, d, rank):
    g = _psd(rng, 200, d, rank)
    np.testing.assert_allclose(
        linalg.largest_eigenvalues(g), np.linalg.eigvalsh(g)[:, -1], rtol=1e-10, atol=1e-12
    )
    _check_eigvecs(g, linalg.dominant_eigenvectors(g))


@pytest.mark.parametrize("d", [2, 3])
def test_degenerate_and_zero_matrices(d):
    """Multiple top eigenvalues (identity, diag(2, 2, 1)) and the zero matrix: finite and exact
    (these go to the eigh fallback)."""
    eye = np.eye(d, dtype=complex)[None]
    top2 = np.diag([2.0, 2.0, 1.0][:d]).astype(complex)[None]
    zero = np.zeros((1, d, d), complex)
    for g in (eye, top2, 1e-20 * eye, zero):
        v = linalg.dominant_eigenvectors(g)
        assert np.all(np.isfinite(v))
        np.testing.assert_allclose(np.linalg.norm(v, axis=-1), 1.0, rtol=1e-12)
        lam = np.linalg.eigvalsh(g)[:, -1]
        np.testing.assert_allclose(linalg.largest_eigenvalues(g), lam, rtol=1e-12, atol=1e-300)
        np.testing.assert_allclose(
            np.einsum("pi,pij,pj->p", np.conj(v), g, v).real, lam, rtol=1e-12, atol=1e-300
        )


@HYP
@given(
    d=st.integers(1, 4),
    log_scale=st.floats(-30.0, 10.0),
    gap=st.floats(1e-9, 1.0),
    seed=st.integers(0, 2**32 - 1),
)
def test_hermitian_with_prescribed_spectrum(d, log_scale, gap, seed):
    """Random unitary U, spectrum (1, 1 - gap, ...) at any scale: the top pair is exact,
    however close the top two eigenvalues are (the residual check sends the bad ones to eigh)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(_cn(rng, d, d))
    spec = np.concatenate([[1.0], (1.0 - gap) * rng.uniform(0.0, 1.0, d - 1)])
    spec[1:2] = 1.0 - gap
    spec = spec[:d] * 10.0**log_scale
    g = (q * spec) @ np.conj(q.T)
    g = 0.5 * (g + np.conj(g.T))
    lam = linalg.largest_eigenvalues(g[None])[0]
    np.testing.assert_allclose(lam, spec[0], rtol=1e-9)
    v = linalg.dominant_eigenvectors(g[None])[0]
    np.testing.assert_allclose(np.linalg.norm(v), 1.0, rtol=1e-12)
    rq = (np.conj(v) @ g @ v).real
    np.testing.assert_allclose(rq, spec[0], rtol=1e-9)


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
    """t^H Q^-1 t by the written-out Cholesky equals LAPACK's solve, well and badly scaled."""
    for scale in (1.0, 1e6):
        x = _cn(rng, 50, d, 7) * scale
        q = np.eye(d) + x @ np.conj(np.swapaxes(x, -1, -2))
        t = _cn(rng, 50, d) * scale
        ref = np.sum(np.conj(t) * np.linalg.solve(q, t[..., None])[..., 0], axis=-1).real
        np.testing.assert_allclose(linalg.inverse_quadratic_forms(q, t), ref, rtol=1e-9)
