"""The static MA gain (sagin.phy.ma_gain) against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from sagin.phy import arrays, channel, ma_gain
from sagin.phy.channel_models import A2GPaths
from sagin.phy.fading import rician_fading

LAMBDA_M = 0.0638  # the ABS wavelength that sizes the MA region [m]


def _random_paths(rng: np.random.Generator, n: int, num_paths: int) -> A2GPaths:
    """(n,) positions, each with ``num_paths`` random plane waves."""
    return A2GPaths(
        power=rng.uniform(0.2, 1.0, (n, num_paths)) * 1e-9,
        phase_length_m=rng.uniform(50.0, 400.0, (n, num_paths)),
        tx_directions=arrays.unit(rng.standard_normal((n, num_paths, 3))),
        rx_directions=arrays.unit(rng.standard_normal((n, num_paths, 3))),
    )


def _arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    nominal = arrays.planar_array_positions_m((2, 2), LAMBDA_M / 2, [0.0, 1.0, 0.0],
                                              [1.0, 0.0, 0.0])[:, :2]  # fmt: skip
    axis = np.linspace(-3.75, 3.75, 3) * LAMBDA_M
    yy, xx = np.meshgrid(axis, axis, indexing="ij")
    shifts = np.stack([xx.ravel(), yy.ravel()], -1)  # zero shift at index 4
    tx = arrays.planar_array_positions_m((4, 4), LAMBDA_M / 2, [1.0, 0.0, 0.0], [0.0, 0.0, 1.0])
    return nominal, shifts, tx


def test_shift_candidates_are_nominal_plus_shift():
    nominal, shifts, _ = _arrays()
    cand = ma_gain.shift_candidates_m(nominal, shifts)
    assert cand.shape == (9, 4, 2)
    np.testing.assert_array_equal(cand[4], nominal)
    np.testing.assert_allclose(cand - nominal[None], np.repeat(shifts[:, None], 4, 1))
    with pytest.raises(ValueError, match="nominal_m must be"):
        ma_gain.shift_candidates_m(nominal[:, :1], shifts)


def test_one_plane_wave_gains_nothing_from_a_shift(rng):
    """L = 1: a rigid shift multiplies a_r by exp(-j k u_r . Delta), a common phase, so
    sigma_max^2 = beta M K for every shift and the best shift's gain is 0 dB."""
    nominal, shifts, tx = _arrays()
    paths = _random_paths(rng, 50, 1)
    g = ma_gain.static_shift_gains(paths, ma_gain.shift_candidates_m(nominal, shifts), tx,
                                   LAMBDA_M)  # fmt: skip
    np.testing.assert_allclose(g, np.broadcast_to(paths.power * 4 * 16, g.shape), rtol=1e-12)
    np.testing.assert_allclose(ma_gain.best_shift_gain_db(g, 4), 0.0, atol=1e-10)


def _two_path_closed_form(paths: A2GPaths, shifts: np.ndarray, nominal: np.ndarray,
                          tx: np.ndarray) -> np.ndarray:  # fmt: skip
    """sigma_max^2 of H = A_s C B^H (two paths) per shift: the larger eigenvalue of the 2 x 2
    (A_s^H A_s)(C B^H B C^H), ``T/2 + sqrt(T^2/4 - det)`` with
    ``T = M K (|c_1|^2 + |c_2|^2) + 2 Re(rho_r e^{j psi} c_2 c_1^* rho_t^*)`` and the
    shift-free ``det = (M^2 - |rho_r|^2) |c_1 c_2|^2 (K^2 - |rho_t|^2)``, where
    ``psi = k (u_{r,1} - u_{r,2})^T Delta``, ``rho_r = a_r,1^H a_r,2`` at the nominal array and
    ``rho_t = a_t,1^H a_t,2``."""
    k0 = 2 * np.pi / LAMBDA_M
    m, kk = len(nominal), len(tx)
    a_r = arrays.ma_steering_vector(paths.rx_directions, nominal[None, None], LAMBDA_M)
    a_t = arrays.steering_vector(paths.tx_directions, tx, LAMBDA_M)  # (n, 2, K)
    rho_r = np.sum(np.conj(a_r[:, 0]) * a_r[:, 1], -1)  # (n,)
    rho_t = np.sum(np.conj(a_t[:, 0]) * a_t[:, 1], -1)
    c = np.sqrt(paths.power) * np.exp(-1j * k0 * paths.phase_length_m)  # (n, 2)
    du = paths.rx_directions[:, 0, :2] - paths.rx_directions[:, 1, :2]  # (n, 2)
    psi = k0 * du @ shifts.T  # (n, S)
    c1, c2 = c[:, :1], c[:, 1:]
    trace = m * kk * (abs(c1) ** 2 + abs(c2) ** 2) + 2 * np.real(
        rho_r[:, None] * np.exp(1j * psi) * c2 * np.conj(c1) * np.conj(rho_t[:, None])
    )
    det = (m**2 - abs(rho_r) ** 2) * abs(c[:, 0] * c[:, 1]) ** 2 * (kk**2 - abs(rho_t) ** 2)
    return np.asarray(trace / 2 + np.sqrt(trace**2 / 4 - det[:, None]))


def test_two_plane_waves_match_the_closed_form(rng):
    nominal, shifts, tx = _arrays()
    paths = _random_paths(rng, 200, 2)
    cand = ma_gain.shift_candidates_m(nominal, shifts)
    g = ma_gain.static_shift_gains(paths, cand, tx, LAMBDA_M)
    want = _two_path_closed_form(paths, shifts, nominal, tx)
    np.testing.assert_allclose(g, want, rtol=1e-10)
    gain = ma_gain.best_shift_gain_db(g, 4)
    np.testing.assert_allclose(gain, 10 * np.log10(want.max(1) / want[:, 4]), atol=1e-9)
    assert gain.min() >= 0.0 and gain.max() > 0.1  # the shift matters with two waves


def test_ergodic_gain_with_unit_fading_is_the_static_gain(rng):
    nominal, shifts, tx = _arrays()
    paths = _random_paths(rng, 30, 5)
    cand = ma_gain.shift_candidates_m(nominal, shifts)
    static = ma_gain.static_shift_gains(paths, cand, tx, LAMBDA_M)
    ones = np.ones((3, 30, 5), np.complex128)
    np.testing.assert_allclose(
        ma_gain.ergodic_shift_gains(paths, cand, tx, LAMBDA_M, ones), static, rtol=1e-10
    )


def test_ergodic_gain_matches_the_dense_channels(rng):
    """E_f sigma_max^2 against the SVD of the expanded channels (eq. H^A2G)."""
    nominal, shifts, tx = _arrays()
    n, num_paths, r = 6, 4, 5
    paths = _random_paths(rng, n, num_paths)
    cand = ma_gain.shift_candidates_m(nominal, shifts)
    fading = rician_fading(rng, (r, n, num_paths), 0.0)
    got = ma_gain.ergodic_shift_gains(paths, cand, tx, LAMBDA_M, fading)
    want = np.empty((n, len(cand)))
    for s in range(len(cand)):
        h = channel.a2g_channels_from_paths(
            paths, np.broadcast_to(cand[s], (n, 4, 2)), tx, LAMBDA_M, fading
        )  # (R, n, M, K)
        want[:, s] = (np.linalg.svd(h, compute_uv=False)[..., 0] ** 2).mean(0)
    np.testing.assert_allclose(got, want, rtol=1e-10)
    with pytest.raises(ValueError, match="fading must be"):
        ma_gain.ergodic_shift_gains(paths, cand, tx, LAMBDA_M, fading[:, :, :2])


def test_best_shift_gain_chosen_by_other_gains():
    g = np.array([[1.0, 2.0, 4.0], [1.0, 1.0, 1.0]])
    by = np.array([[0.0, 1.0, 0.0], [3.0, 0.0, 0.0]])
    np.testing.assert_allclose(ma_gain.best_shift_gain_db(g, 0), [10 * np.log10(4), 0.0])
    np.testing.assert_allclose(ma_gain.best_shift_gain_db(g, 0, by), [10 * np.log10(2), 0.0])
    with pytest.raises(ValueError, match="zero_shift"):
        ma_gain.best_shift_gain_db(g, 3)
