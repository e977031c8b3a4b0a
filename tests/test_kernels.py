"""The compiled link-layer kernel (sagin.phy.kernels) against the NumPy link layer."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.config import LinkConfig
from sagin.phy import arrays, beamforming, channel, channel_models, kernels, link, lowrank

pytestmark = pytest.mark.skipif(not kernels.ENABLED, reason="numba kernel disabled")


def _cn(rng, *shape):
    return (rng.standard_normal(shape) + 1j * rng.standard_normal(shape)) / np.sqrt(2)


def _low_rank(rng, r, n, paths, m, k, scale=3e-5):
    rx = np.exp(2j * np.pi * rng.uniform(size=(n, paths, m)))
    tx = np.exp(2j * np.pi * rng.uniform(size=(n, paths, k)))
    return lowrank.LowRankChannels(rx, _cn(rng, r, n, paths) * scale, tx)


def _numpy_serve(monkeypatch, *args, **kwargs):
    """serve_users with the kernel off: the NumPy path form."""
    with monkeypatch.context() as mp:
        mp.setattr(kernels, "ENABLED", False)
        return link.serve_users(*args, **kwargs)


def _assert_same(got, ref, rtol=1e-8):
    """Equal to rounding: MMSE-combining SINRs of 70-80 dB differ by up to ~1e-9 between any
    two double-precision methods (test_kernel_matches_a_40_digit_reference)."""
    np.testing.assert_allclose(got.sinr, ref.sinr, rtol=rtol)
    np.testing.assert_allclose(got.rate, ref.rate, rtol=rtol, atol=1e-12)
    if ref.eve_sinr is None:
        assert got.eve_sinr is None
    else:
        np.testing.assert_allclose(got.eve_sinr, ref.eve_sinr, rtol=rtol)


@pytest.mark.parametrize(
    ("r", "n", "paths", "m", "k"),
    [
        (5, 4, 3, 4, 16),
        (4, 1, 3, 4, 16),
        (3, 5, 2, 4, 8),
        (3, 2, 3, 1, 16),
        (2, 2, 4, 3, 2),
        (6, 8, 3, 4, 16),
        (1, 3, 3, 4, 16),
    ],
)
@pytest.mark.parametrize(
    ("combining", "reg"), [("mmse", "mmse"), ("svd", "mmse"), ("mmse", "zf"), ("svd", "zf")]
)
def test_kernel_equals_numpy_path_form(monkeypatch, rng, r, n, paths, m, k, combining, reg):
    """SINR, Eve's SINR and rates of the kernel = the NumPy path form, with and without Eve,
    on every shape branch it takes (one UAV, fewer receive antennas than paths, K < L, R = 1),
    and the kernel did answer (no silent fallback)."""
    ch = _low_rank(rng, r, n, paths, m, k)
    cfg = LinkConfig(combining=combining, rzf_regularization=reg)
    for eve in (None, _cn(rng, r, k) * 1e-5):
        kw = {} if eve is None else {"g_eve": eve, "eve_noise_w": 3e-14}
        alpha = beamforming.rzf_regularization(n, 2e-14, 40.0, reg)
        *_, solved = kernels.serve_paths(
            ch.rx, ch.gains, ch.tx, 40.0, 2e-14, alpha, combining, eve, 3e-14
        )
        assert solved.all()
        _assert_same(
            link.serve_users(ch, 40.0, 2e-14, cfg, **kw),
            _numpy_serve(monkeypatch, ch, 40.0, 2e-14, cfg, **kw),
        )


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    r=st.sampled_from([1, 3]),
    n=st.integers(1, 8),
    paths=st.integers(2, 5),
    m=st.integers(1, 6),
    k=st.sampled_from([1, 2, 3, 16]),
    combining=st.sampled_from(["mmse", "svd"]),
    zf=st.booleans(),
    log_scale=st.floats(-8.0, -4.5),
    seed=st.integers(0, 2**32 - 1),
)
def test_kernel_equals_numpy_on_random_channels(r, n, paths, m, k, combining, zf, log_scale, seed):
    """Random sizes (R = 1, K < L, M < q, receive subspaces up to 5, more UAVs than antennas),
    both combiners, both regularizations (zero forcing only where it exists, n <= K) and
    channel strengths (SINRs from about -40 to 75 dB): the same results, whether the kernel
    answers or hands a realization back. (Higher SINRs: the 40-digit test.)"""
    rng = np.random.default_rng(seed)
    ch = _low_rank(rng, r, n, paths, m, k, scale=10.0**log_scale)
    cfg = LinkConfig(combining=combining, rzf_regularization="zf" if zf and n <= k else "mmse")
    g = _cn(rng, r, k) * 10.0**log_scale
    got = link.serve_users(ch, 40.0, 2e-14, cfg, g, 3e-14)
    kernels.ENABLED = False
    try:
        ref = link.serve_users(ch, 40.0, 2e-14, cfg, g, 3e-14)
    finally:
        kernels.ENABLED = True
    # More UAVs than antennas: the RZF Gram has rank K plus alpha = n sigma^2 / P, condition
    # number up to ~1e7 here, and every method is that much less precise.
    _assert_same(got, ref, rtol=1e-8 if n <= k else 1e-6)


def test_kernel_hands_degenerate_channels_back_to_numpy(monkeypatch, rng):
    """Three orthogonal paths of equal strength: H H^H has a triple top eigenvalue, the closed
    form cannot pick v0, so the kernel hands every realization back and NumPy (LAPACK) answers."""
    m, k, n, r = 4, 16, 2, 3
    rx = np.zeros((n, 3, m), complex)
    rx[:, [0, 1, 2], [0, 1, 2]] = 1.0
    tx = np.zeros((n, 3, k), complex)
    tx[:, [0, 1, 2], [0, 5, 9]] = 1.0
    gains = np.full((r, n, 3), 1e-5 + 0j)
    alpha = beamforming.rzf_regularization(n, 2e-14, 40.0)
    assert not kernels.serve_paths(rx, gains, tx, 40.0, 2e-14, alpha, "mmse")[2].any()
    ch = lowrank.LowRankChannels(rx, gains, tx)
    got = link.serve_users(ch, 40.0, 2e-14, LinkConfig())
    assert np.all(np.isfinite(got.sinr)) and np.all(got.sinr > 0)
    _assert_same(got, _numpy_serve(monkeypatch, ch, 40.0, 2e-14, LinkConfig()))


def test_only_the_ill_conditioned_realization_goes_back_to_numpy(monkeypatch, rng):
    """One degenerate realization among well-conditioned ones: the kernel reports just that one
    unsolved, serve_users recomputes it with NumPy and keeps the kernel's others."""
    m, k, n, r = 4, 16, 2, 3
    rx = np.zeros((n, 3, m), complex)
    rx[:, [0, 1, 2], [0, 1, 2]] = 1.0
    tx = np.zeros((n, 3, k), complex)
    tx[:, [0, 1, 2], [0, 5, 9]] = 1.0
    gains = _cn(rng, r, n, 3) * 1e-5
    gains[1] = 1e-5  # equal orthogonal paths: a triple top eigenvalue in realization 1
    alpha = beamforming.rzf_regularization(n, 2e-14, 40.0)
    sinr, _, solved = kernels.serve_paths(rx, gains, tx, 40.0, 2e-14, alpha, "mmse")
    np.testing.assert_array_equal(solved, [True, False, True])
    ch = lowrank.LowRankChannels(rx, gains, tx)
    got = link.serve_users(ch, 40.0, 2e-14, LinkConfig())
    np.testing.assert_array_equal(got.sinr[[0, 2]], sinr[[0, 2]])  # the kernel's own values
    _assert_same(got, _numpy_serve(monkeypatch, ch, 40.0, 2e-14, LinkConfig()))


def test_kernel_declines_what_it_does_not_cover(rng):
    """An Eve channel not one row per realization: refused by serve_applies (so serve_users
    takes NumPy), and serve_paths raises rather than guess. More than 3 effective paths are
    covered (below)."""
    ch = _low_rank(rng, 2, 3, 3, 4, 16)
    g = _cn(rng, 16)
    assert kernels.serve_applies(ch.rx, ch.gains, ch.tx)
    assert not kernels.serve_applies(ch.rx, ch.gains, ch.tx, g)
    with pytest.raises(ValueError, match="Eve's channel"):
        kernels.serve_paths(ch.rx, ch.gains, ch.tx, 40.0, 2e-14, 0.0, "mmse", g, 3e-14)
    ch = _low_rank(rng, 2, 3, 10, 4, 16)
    assert kernels.serve_applies(ch.rx, ch.gains, ch.tx)


@pytest.mark.parametrize(
    ("paths", "m"),
    [(4, 4), (6, 4), (10, 4), (16, 4), (6, 2), (5, 6), (7, 7)],
)
@pytest.mark.parametrize("combining", ["mmse", "svd"])
def test_kernel_covers_more_than_three_paths(monkeypatch, rng, paths, m, combining):
    """q = min(K, L) > 3 (the channel study's L = 6, 10): v0 from the smaller Gram, E E^H
    (M x M) where M < q, in closed form for M <= 3 and by Jacobi rotations beyond, or E^H E
    by Jacobi rotations where M >= q; the kernel answers every realization and equals the
    NumPy path form, with and without Eve."""
    r, n, k = 4, 6, 16
    ch = _low_rank(rng, r, n, paths, m, k)
    cfg = LinkConfig(combining=combining)
    alpha = beamforming.rzf_regularization(n, 2e-14, 40.0)
    for eve in (None, _cn(rng, r, k) * 1e-5):
        kw = {} if eve is None else {"g_eve": eve, "eve_noise_w": 3e-14}
        *_, solved = kernels.serve_paths(
            ch.rx, ch.gains, ch.tx, 40.0, 2e-14, alpha, combining, eve, 3e-14
        )
        assert solved.all()
        _assert_same(
            link.serve_users(ch, 40.0, 2e-14, cfg, **kw),
            _numpy_serve(monkeypatch, ch, 40.0, 2e-14, cfg, **kw),
        )


def test_jacobi_hands_a_degenerate_top_eigenvalue_back_to_numpy(monkeypatch):
    """Four orthogonal paths of equal strength on four antennas: E E^H = c I, no top
    eigenvector to pick, so the Jacobi branch hands every realization back (as the closed form
    does at three paths) and NumPy answers."""
    m, k, n, r = 4, 16, 2, 3
    rx = np.zeros((n, 4, m), complex)
    rx[:, [0, 1, 2, 3], [0, 1, 2, 3]] = 1.0
    tx = np.zeros((n, 4, k), complex)
    tx[:, [0, 1, 2, 3], [0, 5, 9, 12]] = 1.0
    gains = np.full((r, n, 4), 1e-5 + 0j)
    alpha = beamforming.rzf_regularization(n, 2e-14, 40.0)
    assert not kernels.serve_paths(rx, gains, tx, 40.0, 2e-14, alpha, "mmse")[2].any()
    ch = lowrank.LowRankChannels(rx, gains, tx)
    got = link.serve_users(ch, 40.0, 2e-14, LinkConfig())
    assert np.all(np.isfinite(got.sinr)) and np.all(got.sinr > 0)
    _assert_same(got, _numpy_serve(monkeypatch, ch, 40.0, 2e-14, LinkConfig()))


BEFORE_JACOBI = "af5957a"
"""A commit whose kernels.py has the closed form only (min(K, L) <= 3)."""


@pytest.mark.slow
def test_kernel_at_three_paths_or_fewer_is_bit_identical_to_the_closed_form_only_kernel(
    tmp_path, rng, scenario
):
    """Adding the Jacobi branch changed nothing at q <= 3: the kernel of ``BEFORE_JACOBI``
    (read from git history, compiled beside this one) gives the same bits on the same inputs,
    SINRs, Eve's SINRs and the static gains of the scenario (L = 3)."""
    import importlib.util
    import shutil

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    git = shutil.which("git")
    old = None if git is None else subprocess.run(
        [git, "show", f"{BEFORE_JACOBI}:sagin/phy/kernels.py"], cwd=root, capture_output=True,
        text=True,
    )  # fmt: skip
    if old is None or old.returncode != 0:
        pytest.skip(f"git history without {BEFORE_JACOBI} (a shallow clone)")
    path = tmp_path / "kernels_before_jacobi.py"
    path.write_text(old.stdout)
    spec = importlib.util.spec_from_file_location("kernels_before_jacobi", path)
    assert spec is not None and spec.loader is not None
    before = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(before)
    shapes = [(8, 6, 3, 4, 16), (4, 5, 2, 4, 16), (3, 3, 3, 2, 3), (3, 4, 1, 4, 16)]
    for r, n, paths, m, k in shapes:
        ch = _low_rank(rng, r, n, paths, m, k)
        eve = _cn(rng, r, k) * 1e-5
        for combining in ("mmse", "svd"):
            args = (ch.rx, ch.gains, ch.tx, 40.0, 2e-14, 1e-15, combining, eve, 3e-14)
            now, then = kernels.serve_paths(*args), before.serve_paths(*args)
            for a, b in zip(now, then, strict=True):
                np.testing.assert_array_equal(a, b)
    paths, cand, elements, lam = _candidate_inputs(scenario, rng)
    a_t = arrays.steering_vector(paths.tx_directions, elements, lam)
    r_t = np.linalg.qr(np.swapaxes(a_t, -1, -2), mode="r")
    static = np.sqrt(paths.power) * np.exp(-2j * np.pi / lam * paths.phase_length_m)
    x = static[:, :, None] * np.conj(np.swapaxes(r_t, -1, -2))
    np.testing.assert_array_equal(
        kernels.static_gains(paths.rx_directions, cand, lam, x),
        before.static_gains(paths.rx_directions, cand, lam, x),
    )


def test_serve_users_still_requires_eve_noise(rng):
    ch = _low_rank(rng, 2, 3, 3, 4, 16)
    with pytest.raises(ValueError, match="eve_noise_w"):
        link.serve_users(ch, 40.0, 2e-14, LinkConfig(), _cn(rng, 2, 16))


def test_environment_variable_turns_the_kernel_off():
    env = {**os.environ, "SAGIN_NUMBA": "0"}
    out = subprocess.run(
        [sys.executable, "-c", "from sagin.phy import kernels; print(kernels.ENABLED)"],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "False"


def _reference_sinr(h, power_w, noise_w, combining):
    """SINRs of serve_users (R, n) computed by mpmath at 40 digits from the matrices ``h``."""
    mp = pytest.importorskip("mpmath")
    mp.mp.dps = 40
    r, n, m, k = h.shape
    out = np.zeros((r, n))
    noise = mp.mpf(noise_w)
    p = mp.mpf(power_w) / n
    for ri in range(r):
        hs = [mp.matrix(h[ri, u].tolist()) for u in range(n)]
        v0 = [mp.svd_c(hu)[0][:, 0] for hu in hs]
        h_eff = mp.matrix(n, k)
        for u in range(n):
            row = v0[u].H * hs[u]
            for j in range(k):
                h_eff[u, j] = row[0, j]
        w = h_eff.H * mp.inverse(h_eff * h_eff.H + n * noise / mp.mpf(power_w) * mp.eye(n))
        for j in range(n):
            nrm = mp.sqrt(sum(abs(w[i, j]) ** 2 for i in range(k)))
            for i in range(k):
                w[i, j] /= nrm
        for u in range(n):
            views = [hs[u] * w[:, j] for j in range(n)]
            if combining == "svd":
                g = [abs((v0[u].H * t)[0]) ** 2 * p for t in views]
                out[ri, u] = float(g[u] / (sum(g) - g[u] + noise))
            else:
                q = mp.eye(m)
                for j in range(n):
                    if j != u:
                        q += views[j] * views[j].H * (p / noise)
                t = views[u]
                out[ri, u] = float(((t.H * mp.lu_solve(q, t))[0]).real * p / noise)
    return out


@pytest.mark.parametrize("combining", ["mmse", "svd"])
def test_kernel_matches_a_40_digit_reference(monkeypatch, rng, combining):
    """Eight UAVs at 60-80 dB against a 40-digit computation from the matrices.

    SVD combining: kernel and NumPy exact to 1e-12 (NumPy's received_sinr once formed the
    interference as total - desired, which lost eps * SINR, 5e-9 here). MMSE combining: the
    SINR loses ~1e-10 to 1e-9 in any double-precision method (kernel, NumPy path form and
    matrices alike).
    """
    ch = _low_rank(rng, 2, 8, 3, 4, 16)
    ref = _reference_sinr(ch.dense(), 40.0, 2e-14, combining)
    cfg = LinkConfig(combining=combining)
    tol = 1e-12 if combining == "svd" else 5e-9
    got = link.serve_users(ch, 40.0, 2e-14, cfg)
    np.testing.assert_allclose(got.sinr, ref, rtol=tol)
    for h in (ch, ch.dense()):  # NumPy's path form and the matrices
        np.testing.assert_allclose(
            _numpy_serve(monkeypatch, h, 40.0, 2e-14, cfg).sinr, ref, rtol=tol
        )


def _candidate_inputs(scenario, rng, n=6):
    xy = rng.uniform(0.0, 500.0, (n, 2))
    paths = channel.a2g_paths(scenario, 0, xy)
    shifts = scenario.ma_shifts_m
    cand = scenario.ma_nominal_m[None, None] + shifts[None, :, None, :]
    cand = cand + rng.normal(0.0, 1e-3, (n, len(shifts), 1, 2))  # a different array per UAV
    return paths, cand, scenario.a2g_elements_m[0], float(scenario.wavelength_m[0])


def _assert_static_gains_exact(monkeypatch, paths, cand, elements, lam):
    """static_channel_gain with the kernel = without it = sigma_max^2 by numpy.linalg.svd."""
    got = channel.static_channel_gain(paths, cand, elements, lam)
    with monkeypatch.context() as mp:
        mp.setattr(kernels, "ENABLED", False)
        ref = channel.static_channel_gain(paths, cand, elements, lam)
    np.testing.assert_allclose(got, ref, rtol=1e-10)
    a_r, a_t = channel._steering_from_paths(paths, cand, elements, lam)
    static = np.sqrt(paths.power) * np.exp(-2j * np.pi / lam * paths.phase_length_m)
    h = np.einsum("nl,nslm,nlk->nsmk", static, a_r, np.conj(a_t))
    np.testing.assert_allclose(got, np.linalg.svd(h, compute_uv=False)[..., 0] ** 2, rtol=1e-9)


def test_static_gains_equal_numpy_and_svd(monkeypatch, scenario, rng):
    """Candidate gains of the kernel = the NumPy path = sigma_max^2 of the expanded static
    channels (numpy.linalg.svd)."""
    paths, cand, elements, lam = _candidate_inputs(scenario, rng)
    _assert_static_gains_exact(monkeypatch, paths, cand, elements, lam)


@pytest.mark.parametrize(("k", "m"), [(2, 4), (1, 4), (16, 2), (16, 1), (3, 3)])
def test_static_gains_on_other_array_sizes(monkeypatch, scenario, rng, k, m):
    """q = min(K, L) < 3 and fewer MA elements than paths: kernel = NumPy = SVD."""
    paths, cand, elements, lam = _candidate_inputs(scenario, rng)
    elements, cand = elements[:k], np.ascontiguousarray(cand[:, :, :m])
    _assert_static_gains_exact(monkeypatch, paths, cand, elements, lam)


@pytest.mark.parametrize(("num_paths", "m"), [(6, 4), (10, 4), (10, 2), (5, 6)])
def test_static_gains_with_more_than_three_paths(monkeypatch, rng, num_paths, m):
    """q > 3 effective paths (the smaller Gram, closed form or Jacobi): kernel = NumPy = SVD."""
    n, lam = 5, 0.0638
    paths = channel_models.A2GPaths(
        rng.uniform(0.1, 1.0, (n, num_paths)) * 1e-9,
        rng.uniform(50.0, 400.0, (n, num_paths)),
        arrays.unit(rng.standard_normal((n, num_paths, 3))),
        arrays.unit(rng.standard_normal((n, num_paths, 3))),
    )
    elements = rng.uniform(-0.1, 0.1, (16, 3))
    cand = rng.uniform(-0.25, 0.25, (n, 9, m, 2))
    a_t = arrays.steering_vector(paths.tx_directions, elements, lam)
    x = np.conj(np.swapaxes(np.linalg.qr(np.swapaxes(a_t, -1, -2), mode="r"), -1, -2))
    assert kernels.static_gains_apply(paths.rx_directions, cand, x)
    assert not np.isnan(kernels.static_gains(paths.rx_directions, cand, lam, x)).any()
    _assert_static_gains_exact(monkeypatch, paths, cand, elements, lam)


def test_static_gains_recompute_what_the_kernel_declines(monkeypatch, scenario, rng):
    """An entry the closed form declines (NaN) is recomputed by NumPy, the others kept."""
    paths, cand, elements, lam = _candidate_inputs(scenario, rng)
    ref = channel.static_channel_gain(paths, cand, elements, lam)
    fast = kernels.static_gains

    def declining(*args):
        out = fast(*args)
        out[1, 2] = np.nan
        return out

    monkeypatch.setattr(kernels, "static_gains", declining)
    got = channel.static_channel_gain(paths, cand, elements, lam)
    np.testing.assert_allclose(got, ref, rtol=1e-10)


def test_kernel_declines_a_singular_zero_forcing_gram(rng):
    """Zero forcing with more UAVs than BS antennas: the Gram is singular, even where rounding
    leaves a tiny positive pivot; the kernel must decline, not answer."""
    for _ in range(10):
        ch = _low_rank(rng, 2, 3, 4, 5, 2)
        assert not kernels.serve_paths(ch.rx, ch.gains, ch.tx, 40.0, 2e-14, 0.0, "mmse")[2].any()


def test_zero_channel_with_one_antenna_declines_to_numpy(monkeypatch, rng):
    """K = 1 (no eigenproblem to notice) and a zero channel: no ZeroDivisionError, NumPy's
    answer (NaN where the channel is zero), whatever the kernel state."""
    ch = _low_rank(rng, 2, 3, 3, 4, 1)
    ch.gains[1, 0, :] = 0.0
    assert not kernels.serve_paths(ch.rx, ch.gains, ch.tx, 40.0, 2e-14, 1e-15, "mmse")[2][1]
    with np.errstate(invalid="ignore", divide="ignore"):
        got = link.serve_users(ch, 40.0, 2e-14, LinkConfig())
        ref = _numpy_serve(monkeypatch, ch, 40.0, 2e-14, LinkConfig())
    np.testing.assert_array_equal(np.isnan(got.sinr), np.isnan(ref.sinr))
    ok = ~np.isnan(ref.sinr)
    np.testing.assert_allclose(got.sinr[ok], ref.sinr[ok], rtol=5e-8)


def test_kernel_declines_broadcast_or_mismatched_factors(monkeypatch, rng):
    """Gains broadcast over UAVs or paths, or factors of different UAV counts: refused, and
    serve_users gives NumPy's broadcast answer."""
    ch = _low_rank(rng, 2, 3, 3, 4, 16)
    cfg = LinkConfig()
    for b in (
        lowrank.LowRankChannels(ch.rx, ch.gains[:, :1], ch.tx),
        lowrank.LowRankChannels(ch.rx, ch.gains[:, :, :1], ch.tx),
    ):
        assert not kernels.serve_applies(b.rx, b.gains, b.tx)
        _assert_same(
            link.serve_users(b, 40.0, 2e-14, cfg), _numpy_serve(monkeypatch, b, 40.0, 2e-14, cfg)
        )
    assert not kernels.serve_applies(ch.rx[:1], ch.gains, ch.tx[:1])
    x = np.ones((1, 3, 3), complex)
    assert not kernels.static_gains_apply(np.ones((2, 3, 3)), np.zeros((2, 9, 4, 2)), x)
    with pytest.raises(ValueError, match="static_gains covers"):
        kernels.static_gains(np.ones((2, 3, 3)), np.zeros((2, 9, 4, 2)), 0.05, x)
