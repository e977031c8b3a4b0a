"""Channel knowledge map (Sec. III-A): features, Kriging, accuracy vs density, file, cache, CLI.

Maps are expensive: the coarse maps (measurement spacing 50 / 25 m, map spacing 10 m) are built
once per module, the default-density map (12.5 m / 5 m, ~25 s) once per session through
``load_or_build`` in a session temporary cache that ``tests/test_csi.py`` shares. No test writes
into ``logs/``: every configuration here carries a temporary ``cache_dir``.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import sagin.ckm.map as ckm_module
from sagin.ckm import report as ckm_report
from sagin.ckm.features import feature_names, path_features, paths_from_features
from sagin.ckm.kriging import CKMError, krige_feature, measure_features, measurement_locations
from sagin.ckm.map import (
    FORMAT_VERSION,
    ChannelKnowledgeMap,
    build_map,
    cache_path,
    ckm_hash,
    load_or_build,
    map_key,
)
from sagin.config import CKMConfig, load_config
from sagin.phy import channel, link
from sagin.phy.scenario import ABS, GBS, LEO0, build_scenario
from sagin.plots.ckm import feature_label, plot_map_error

ROOT = Path(__file__).resolve().parents[1]
GROUPS = ("gain_db", "fraction", "excess_m", "aod", "aoa")
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


# --------------------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def base_cfg(paper_cfg, tmp_path_factory) -> CKMConfig:
    """The paper's CKM settings with a temporary cache folder (never logs/)."""
    return dataclasses.replace(paper_cfg.ckm, cache_dir=str(tmp_path_factory.mktemp("ckm-cache")))


@pytest.fixture(scope="module")
def cfg50(base_cfg) -> CKMConfig:
    return dataclasses.replace(base_cfg, spacing_m=50.0, map_spacing_m=10.0)


@pytest.fixture(scope="module")
def map50(scenario, cfg50) -> ChannelKnowledgeMap:
    """Coarse map: 11 x 11 measurements, 51 x 51 grid (~2 s)."""
    return build_map(scenario, cfg50, progress=False)


@pytest.fixture(scope="module")
def map25(scenario, base_cfg) -> ChannelKnowledgeMap:
    """21 x 21 measurements, 51 x 51 grid (~3 s)."""
    return build_map(
        scenario, dataclasses.replace(base_cfg, spacing_m=25.0, map_spacing_m=10.0), progress=False
    )


@pytest.fixture(scope="session")
def default_map(scenario, paper_cfg, tmp_path_factory) -> ChannelKnowledgeMap:
    """The default-density map, built at most once per session (shared with test_csi.py)."""
    cache = tmp_path_factory.getbasetemp() / "ckm-default-cache"
    cfg = dataclasses.replace(paper_cfg.ckm, cache_dir=str(cache))
    return load_or_build(scenario, cfg, progress=False)


def _positions(rng: np.random.Generator, n: int) -> np.ndarray:
    return rng.uniform([0.0, 0.0], [500.0, 500.0], (n, 2))


# --------------------------------------------------------------------------------------
# Features
# --------------------------------------------------------------------------------------


def test_feature_names_layout():
    names = feature_names(3)
    assert len(names) == 1 + 3 + 2 + 3 * 3 + 2 * 3 == 21
    assert names[0] == "gain_db" and names[1:4] == ("fraction[0]", "fraction[1]", "fraction[2]")
    assert names[4:6] == ("excess_m[1]", "excess_m[2]")
    assert names[-1] == "aoa_y[2]"
    assert len(set(names)) == len(names)


@pytest.mark.parametrize("bs", [GBS, ABS])
def test_features_round_trip_exact(scenario, rng, bs):
    """paths_from_features(path_features(true)) reproduces the true path parameters."""
    pts = np.concatenate(
        [_positions(rng, 64), [[0.0, 0.0], [500.0, 500.0], scenario.a2g_positions_m[bs, :2]]]
    )
    true = channel.a2g_paths(scenario, bs, pts)
    L = scenario.config.channel.num_paths
    feats = path_features(true)
    assert feats.shape == (len(pts), len(feature_names(L)))
    back = paths_from_features(feats, L)
    np.testing.assert_allclose(back.power, true.power, rtol=1e-12, atol=0)
    excess = true.phase_length_m - true.phase_length_m[:, :1]
    np.testing.assert_allclose(back.phase_length_m, excess, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(back.tx_directions, true.tx_directions, rtol=0, atol=1e-12)
    np.testing.assert_allclose(back.rx_directions[..., :2], true.rx_directions[..., :2], atol=1e-12)
    np.testing.assert_array_equal(back.rx_directions[..., 2], 0.0)
    # Batched input keeps its batch shape.
    grid = paths_from_features(feats[:60].reshape(3, 20, -1), L)
    np.testing.assert_allclose(grid.power.reshape(60, L), true.power[:60], rtol=1e-12)


@pytest.mark.parametrize("bs", [GBS, ABS])
def test_rebuilt_channel_gives_true_rates(scenario, rng, bs):
    """The channel rebuilt from the features serves the UAVs exactly as the true channel does.

    The rebuilt channel differs by a per-UAV common phase (excess instead of absolute lengths),
    so the matrices differ; the SINRs and (secrecy) rates must not.
    """
    n = int(scenario.capacity[bs])
    pos = _positions(rng, n)
    ma = scenario.ma_nominal_m[None] + scenario.ma_shifts_m[rng.integers(0, 9, n)][:, None]
    fading = channel.draw_fast_fading(rng, scenario, num_realizations=6)
    f = fading.uav[bs][:, :n]
    wl = float(scenario.wavelength_m[bs])
    h_true = channel.a2g_channels(scenario, bs, pos, ma, f)
    rebuilt = paths_from_features(
        path_features(channel.a2g_paths(scenario, bs, pos)), scenario.config.channel.num_paths
    )
    h_map = channel.a2g_channels_from_paths(rebuilt, ma, scenario.a2g_elements_m[bs], wl, f)
    np.testing.assert_allclose(np.abs(h_map), np.abs(h_true), rtol=1e-9)
    assert not np.allclose(h_map, h_true)  # the common phases do differ
    g_eve = channel.eve_channel(scenario, fading.eve[0, 0]) if bs == GBS else None
    args = (float(scenario.tx_power_w[bs]), scenario.uav_noise_w, scenario.config.link)
    kw = {"g_eve": g_eve, "eve_noise_w": scenario.eve_noise_w} if bs == GBS else {}
    r_true = link.serve_users(h_true, *args, **kw)
    r_map = link.serve_users(h_map, *args, **kw)
    np.testing.assert_allclose(r_map.sinr, r_true.sinr, rtol=1e-9)
    np.testing.assert_allclose(r_map.rate, r_true.rate, rtol=1e-9, atol=1e-12)
    assert np.all(r_true.rate[:, :] >= 0) and r_true.rate.sum() > 0


def test_paths_from_features_projects_inexact_features():
    """Kriged (inexact) features: negative fractions clipped and renormalized, unit directions."""
    L = 3
    f = np.zeros(len(feature_names(L)))
    f[0] = -80.0
    f[1:4] = [0.9, -0.1, 0.3]
    f[4:6] = [12.0, 30.0]
    f[6:15] = np.tile([[2.0], [0.0], [0.0]], (1, L)).ravel()  # aod_x = 2, aod_y = aod_z = 0
    f[15:21] = 0.1
    p = paths_from_features(f, L)
    np.testing.assert_allclose(p.power.sum(), 1e-8, rtol=1e-12)
    np.testing.assert_allclose(p.power / 1e-8, [0.75, 0.0, 0.25], rtol=1e-12)
    np.testing.assert_allclose(p.phase_length_m, [0.0, 12.0, 30.0])
    np.testing.assert_allclose(p.tx_directions, np.tile([1.0, 0.0, 0.0], (L, 1)))


# --------------------------------------------------------------------------------------
# Kriging
# --------------------------------------------------------------------------------------


def _grid_locations(spacing: float) -> np.ndarray:
    xs = np.arange(0.0, 500.0 + 1e-9, spacing)
    xx, yy = np.meshgrid(xs, xs)
    return np.stack([xx.ravel(), yy.ravel()], -1)


def _plane(x, y):
    return 3.0 + 0.02 * x - 0.01 * y


def _bump(x, y):
    return 2.0 * np.exp(-((x - 240.0) ** 2 + (y - 260.0) ** 2) / (2 * 120.0**2))


@pytest.mark.parametrize(("field", "noise_std"), [(_plane, 0.0), (_bump, 0.0), (_bump, 1e-4)])
def test_kriging_reproduces_smooth_field(base_cfg, field, noise_std):
    """Noise-free smooth fields: points between the 25 m samples are predicted to 1e-3 of the
    field's range at worst (the edges) and 1e-4 RMS."""
    locs = _grid_locations(25.0)
    gx = np.arange(5.0, 500.0, 10.0)  # no node coincides with a measurement
    gy = np.arange(2.5, 500.0, 10.0)
    grid, fit = krige_feature(locs, field(locs[:, 0], locs[:, 1]), gx, gy, base_cfg, noise_std)
    assert grid.shape == (gy.size, gx.size)
    xx, yy = np.meshgrid(gx, gy)
    truth = field(xx, yy)
    err = np.abs(grid - truth) / np.ptp(truth)
    assert np.max(err) < 1e-3, np.max(err)
    assert np.sqrt(np.mean(err**2)) < 1e-4
    assert fit.model == "gaussian" and 0 <= fit.holdout_nrmse < 1e-3
    assert len(fit.params) == 3 and all(math.isfinite(p) for p in fit.params)


def test_kriging_pure_noise_gives_constant_mean(base_cfg):
    """No structure above the measurement noise: the documented edge rule, a constant map."""
    rng = np.random.default_rng(7)
    locs = _grid_locations(25.0)
    z = 5.0 + 0.8 * rng.standard_normal(len(locs))  # spread ~ the stated noise std
    gx = np.linspace(0.0, 500.0, 11)
    grid, fit = krige_feature(locs, z, gx, gx[:7], base_cfg, 1.0)
    assert fit.model == "constant" and fit.holdout_nrmse == 0.0
    assert grid.shape == (7, 11)
    np.testing.assert_array_equal(grid, np.mean(z))
    assert fit.params == (float(np.mean(z)),)
    # An exactly constant field takes the same rule even without noise.
    grid, fit = krige_feature(locs, np.full(len(locs), -2.5), gx, gx, base_cfg, 0.0)
    assert fit.model == "constant"
    np.testing.assert_array_equal(grid, -2.5)


def test_kriging_hostile_field_raises(base_cfg):
    """A field that no variogram can predict (neighbours anti-correlated) raises CKMError."""
    locs = _grid_locations(25.0)
    i = np.rint(locs / 25.0).astype(int)
    z = 5.0 + 100.0 * (-1.0) ** (i[:, 0] + i[:, 1])  # checkerboard, 100x the noise std
    gx = np.linspace(0.0, 500.0, 21)
    with pytest.raises(CKMError, match="failed for every variogram model") as exc:
        krige_feature(locs, z, gx, gx, base_cfg, 1.0)
    assert "gaussian" in str(exc.value) and "spherical" in str(exc.value)


def test_kriging_white_noise_far_above_noise_std_raises(base_cfg):
    locs = _grid_locations(25.0)
    gx = np.linspace(0.0, 500.0, 21)
    accepted = []
    for seed in range(12):
        z = 5.0 + 100.0 * np.random.default_rng(seed).standard_normal(len(locs))
        try:
            krige_feature(locs, z, gx, gx, base_cfg, 1.0)
        except CKMError:
            continue
        accepted.append(seed)
    assert accepted == [], f"white-noise fields Kriged into a map for seeds {accepted}"


# --------------------------------------------------------------------------------------
# Accuracy
# --------------------------------------------------------------------------------------


def test_map_structure(scenario, map50, cfg50):
    L = scenario.config.channel.num_paths
    assert map50.features.shape == (2, len(feature_names(L)), 51, 51)
    np.testing.assert_allclose(map50.grid_x_m, np.arange(0.0, 501.0, 10.0))
    np.testing.assert_allclose(map50.grid_y_m, np.arange(0.0, 501.0, 10.0))
    assert map50.scenario_hash == map_key(scenario) and map50.ckm_hash == ckm_hash(cfg50)
    assert map50.feature_names == feature_names(L)
    assert len(map50.variograms) == 2
    assert all(len(v) == len(feature_names(L)) for v in map50.variograms)
    assert all(v.holdout_nrmse < 1.0 for fits in map50.variograms for v in fits)
    assert np.all(np.isfinite(map50.features)) and map50.build_seconds > 0
    assert len(measurement_locations(scenario, cfg50)) == 121


def test_accuracy_improves_with_density(scenario, map50, map25):
    r50 = ckm_report.evaluate_map(scenario, map50, num_points=200, num_trials=5, seed=3)
    r25 = ckm_report.evaluate_map(scenario, map25, num_points=200, num_trials=5, seed=3)
    nmse50, nmse25 = r50[0], r25[0]
    assert set(nmse50) == set(GROUPS)
    for g in GROUPS:
        assert nmse25[g] < nmse50[g] - 1.0, (g, nmse50[g], nmse25[g])
    assert r25[1] < r50[1]  # gain RMSE [dB]
    assert r25[2] > r50[2]  # best-shift agreement
    assert r25[3] < r50[3]  # rate relative error
    assert r25[4] < r50[4]  # SEE relative error


@pytest.mark.slow
def test_default_density_meets_thresholds(scenario, default_map):
    assert default_map.features.shape[-2:] == (101, 101)
    nmse, gain_rmse, agree, rate_err, see_err = ckm_report.evaluate_map(scenario, default_map)
    for g in GROUPS:
        assert nmse[g] <= -30.0, (g, nmse[g])
    assert rate_err <= 0.02, rate_err
    assert see_err <= 0.01, see_err
    assert agree >= 0.8, agree
    assert gain_rmse < 1.0, gain_rmse


# --------------------------------------------------------------------------------------
# Queries
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("bs", [GBS, ABS])
def test_query_at_measurement_locations_honours_data(scenario, map50, cfg50, bs):
    """Kriging with pykrige is exact at the data: the map reproduces each measured value far
    below the noise; features taken by the constant rule equal the mean of the measurements."""
    locs = measurement_locations(scenario, cfg50)
    meas = measure_features(scenario, bs, locs, cfg50)
    q = map50.query_features(bs, locs)
    names = map50.feature_names
    fits = map50.variograms[(GBS, ABS).index(bs)]
    noise = {
        "gain_db": cfg50.gain_noise_db,
        "fraction": cfg50.fraction_noise,
        "excess_m": cfg50.length_noise_m,
    }
    kriged = 0
    for i, (name, fit) in enumerate(zip(names, fits, strict=True)):
        if fit.model == "constant":
            np.testing.assert_allclose(q[:, i], meas[:, i].mean(), rtol=1e-12, atol=1e-15)
        else:
            kriged += 1
            std = noise.get(name.split("[")[0], cfg50.direction_noise)
            assert np.max(np.abs(q[:, i] - meas[:, i])) < 0.01 * std, name
    assert kriged >= 10


def test_query_outside_area_raises_naming_position(map50):
    for bad, text in [
        ([-1.0, 250.0], "(-1.000, 250.000)"),
        ([500.5, 10.0], "(500.500, 10.000)"),
        ([20.0, -0.25], "(20.000, -0.250)"),
        ([20.0, 1e4], "(20.000, 10000.000)"),
        ([np.nan, 250.0], "(nan, 250.000)"),
        ([30.0, np.inf], "(30.000, inf)"),
    ]:
        with pytest.raises(CKMError, match="outside the mapped area") as exc:
            map50.query_features(GBS, bad)
        assert text in str(exc.value)
    # One bad point in a batch is enough, and it is the one named.
    pts = np.full((4, 2), 100.0)
    pts[2] = [600.0, 100.0]
    with pytest.raises(CKMError, match=r"\(600\.000, 100\.000\)"):
        map50.paths(ABS, pts)


def test_query_edges_and_corners_accepted(map50):
    pts = np.array(
        [
            [0.0, 0.0],
            [500.0, 0.0],
            [0.0, 500.0],
            [500.0, 500.0],
            [250.0, 0.0],
            [0.0, 250.0],
            [500.0, 123.4],
            [77.7, 500.0],
        ]
    )
    for bs in (GBS, ABS):
        q = map50.query_features(bs, pts)
        assert np.all(np.isfinite(q))
        # Grid nodes (corners) return the stored values.
        np.testing.assert_allclose(q[0], map50.features[bs][:, 0, 0], rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(q[3], map50.features[bs][:, -1, -1], rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("bs", [LEO0, LEO0 + 1, -1, 7])
def test_query_non_a2g_bs_raises(map50, bs):
    with pytest.raises(CKMError, match="GBS"):
        map50.query_features(bs, [100.0, 100.0])
    with pytest.raises(CKMError):
        map50.paths(bs, [100.0, 100.0])


@pytest.mark.parametrize("batch", [(), (5,), (3, 4)])
def test_query_shapes(map50, batch):
    rng = np.random.default_rng(sum(batch) + 1)
    pts = rng.uniform(0.0, 500.0, (*batch, 2))
    F = len(map50.feature_names)
    q = map50.query_features(GBS, pts)
    assert q.shape == (*batch, F)
    flat = map50.query_features(GBS, pts.reshape(-1, 2))
    np.testing.assert_array_equal(q.reshape(-1, F), flat)
    paths = map50.paths(ABS, pts)
    L = map50.num_paths
    assert paths.power.shape == (*batch, L)
    assert paths.tx_directions.shape == (*batch, L, 3)


def test_query_rejects_wrong_trailing_dimension(map50):
    with pytest.raises((CKMError, ValueError)):
        map50.query_features(GBS, [100.0, 200.0, 75.0])


def test_map_is_close_to_truth_between_nodes(scenario, map50):
    """Between grid nodes and measurements the 50 m map's gain stays near the truth (the
    measurement noise is 0.5 dB)."""
    rng = np.random.default_rng(11)
    pts = _positions(rng, 300)
    for bs in (GBS, ABS):
        est = map50.query_features(bs, pts)[:, 0]
        true = path_features(channel.a2g_paths(scenario, bs, pts))[:, 0]
        assert np.max(np.abs(est - true)) < 2.5
        assert np.sqrt(np.mean((est - true) ** 2)) < 0.75


# --------------------------------------------------------------------------------------
# Save / load
# --------------------------------------------------------------------------------------


def _assert_same_map(a: ChannelKnowledgeMap, b: ChannelKnowledgeMap) -> None:
    np.testing.assert_array_equal(a.features, b.features)
    np.testing.assert_array_equal(a.grid_x_m, b.grid_x_m)
    np.testing.assert_array_equal(a.grid_y_m, b.grid_y_m)
    assert a.num_paths == b.num_paths
    assert a.scenario_hash == b.scenario_hash and a.ckm_hash == b.ckm_hash
    assert a.variograms == b.variograms


def test_save_load_round_trip(scenario, map50, tmp_path):
    path = map50.save(tmp_path / "map.npz")
    assert path == tmp_path / "map.npz" and path.is_file()
    loaded = ChannelKnowledgeMap.load(path, scenario)
    _assert_same_map(loaded, map50)
    assert math.isnan(loaded.build_seconds)
    assert any(v.model == "constant" for v in loaded.variograms[0])  # 1-parameter fits survive
    pts = np.random.default_rng(5).uniform(0.0, 500.0, (40, 2))
    for bs in (GBS, ABS):
        np.testing.assert_array_equal(loaded.query_features(bs, pts), map50.query_features(bs, pts))
    assert list(tmp_path.iterdir()) == [path]  # no .tmp.npz left behind


def test_saved_file_has_no_object_arrays(map50, tmp_path):
    path = map50.save(tmp_path / "map.npz")
    with np.load(path, allow_pickle=False) as data:
        members = {k: data[k] for k in data.files}
    assert {"format", "version", "features", "variogram_models", "variogram_params"} <= set(members)
    for k, v in members.items():
        assert v.dtype != object and v.dtype.kind in "iufUb", (k, v.dtype)
    assert str(members["format"]) == "sagin-ckm" and int(members["version"]) == FORMAT_VERSION
    assert members["features"].dtype == np.float64
    assert members["variogram_params"].shape == (2, len(map50.feature_names), 3)


def test_load_for_another_scenario_raises(scenario, map50, tmp_path):
    other = build_scenario(load_config("paper", overrides=["scenario.seed=1"]).scenario)
    assert map_key(other) != map_key(scenario)  # the seed places other scatterers
    path = map50.save(tmp_path / "map.npz")
    with pytest.raises(CKMError, match="scenario") as exc:
        ChannelKnowledgeMap.load(path, other)
    assert map_key(other) in str(exc.value) and map_key(scenario) in str(exc.value)
    with pytest.raises(CKMError, match=map_key(other)):
        map50.check_scenario(other)
    ChannelKnowledgeMap.load(path)  # without a scenario nothing is checked


@pytest.fixture
def saved(map50, tmp_path) -> tuple[Path, dict[str, np.ndarray]]:
    path = map50.save(tmp_path / "good.npz")
    with np.load(path, allow_pickle=False) as data:
        return path, {k: data[k] for k in data.files}


def _rewrite(tmp_path: Path, arrays: dict[str, np.ndarray], **changes) -> Path:
    out = dict(arrays)
    for k, v in changes.items():
        if v is None:
            del out[k]
        else:
            out[k] = v
    path = tmp_path / "bad.npz"
    np.savez(path, **out)
    return path


def test_load_truncated_and_garbage_files(saved, tmp_path):
    good, _ = saved
    data = good.read_bytes()
    trunc = tmp_path / "trunc.npz"
    trunc.write_bytes(data[: len(data) // 2])
    with pytest.raises(CKMError, match="not a readable CKM file") as exc:
        ChannelKnowledgeMap.load(trunc)
    assert "trunc.npz" in str(exc.value)
    junk = tmp_path / "junk.npz"
    junk.write_bytes(np.random.default_rng(0).bytes(4096))
    with pytest.raises(CKMError, match="not a readable CKM file"):
        ChannelKnowledgeMap.load(junk)
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(CKMError, match="not a readable"):
        ChannelKnowledgeMap.load(empty)
    with pytest.raises(CKMError, match="no such map file"):
        ChannelKnowledgeMap.load(tmp_path / "missing.npz")
    with pytest.raises(CKMError, match="no such map file"):
        ChannelKnowledgeMap.load(tmp_path)  # a folder


def test_load_rejects_pickled_members(saved, tmp_path):
    _, arrays = saved
    path = _rewrite(tmp_path, arrays, format=np.array(["sagin-ckm", None], dtype=object))
    with pytest.raises(CKMError, match="not a readable CKM file"):
        ChannelKnowledgeMap.load(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ("missing_features", r"missing entries \['features'\]"),
        ("missing_hash", r"missing entries \['scenario_hash'\]"),
        ("format", r"format 'not-a-ckm' is not 'sagin-ckm'"),
        ("version", rf"format version {FORMAT_VERSION + 1}, this code reads {FORMAT_VERSION}"),
        ("shape", r"features has shape \(2, 21, 51, 50\)"),
        ("nan", r"non-finite features"),
        ("inf", r"non-finite features"),
        ("names", r"feature names do not match L = 3"),
        ("grid", r"grid is not strictly increasing"),
    ],
)
def test_load_corrupt_contents(saved, tmp_path, change, message):
    _, a = saved
    feats = a["features"].copy()
    flat_index = np.arange(feats.size).reshape(feats.shape)
    changes = {
        "missing_features": {"features": None},
        "missing_hash": {"scenario_hash": None},
        "format": {"format": np.array("not-a-ckm")},
        "version": {"version": np.array(FORMAT_VERSION + 1)},
        "shape": {"features": feats[..., :-1]},
        "nan": {"features": np.where(flat_index == 777, np.nan, feats)},
        "inf": {"features": np.where(flat_index == 3, -np.inf, feats)},
        "names": {"feature_names": a["feature_names"][::-1].copy()},
        "grid": {"grid_x_m": a["grid_x_m"][::-1].copy()},
    }[change]
    path = _rewrite(tmp_path, a, **changes)
    with pytest.raises(CKMError, match=message) as exc:
        ChannelKnowledgeMap.load(path)
    assert "bad.npz" in str(exc.value)


@pytest.mark.parametrize("change", ["params_2d", "nrmse_short", "models_short", "version_text"])
def test_load_corrupt_metadata_raises_ckm_error(saved, tmp_path, change):
    _, a = saved
    changes = {
        "params_2d": {"variogram_params": a["variogram_params"][..., 0]},
        "nrmse_short": {"holdout_nrmse": a["holdout_nrmse"][:, :3]},
        "models_short": {"variogram_models": a["variogram_models"][:, :3]},
        "version_text": {"version": np.array("one")},
    }[change]
    path = _rewrite(tmp_path, a, **changes)
    try:
        ChannelKnowledgeMap.load(path)
    except CKMError:
        return
    except Exception as exc:  # the bug: another exception type escapes
        pytest.fail(f"{type(exc).__name__} instead of CKMError: {exc}")
    pytest.fail("corrupt file loaded")


def test_save_refuses_overwrite(map50, map25, tmp_path):
    path = tmp_path / "sub" / "map.npz"
    map50.save(path)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match="overwrite=True"):
        map25.save(path)
    assert path.read_bytes() == before
    map25.save(path, overwrite=True)
    _assert_same_map(ChannelKnowledgeMap.load(path), map25)
    assert sorted(p.name for p in path.parent.iterdir()) == ["map.npz"]
    assert not list(tmp_path.rglob("*.tmp.npz"))


def test_failed_save_leaves_no_temporary(map50, tmp_path):
    target = tmp_path / "map.npz"
    target.mkdir()
    with pytest.raises(OSError):
        map50.save(target, overwrite=True)
    assert not list(tmp_path.glob("*.tmp.npz"))


# --------------------------------------------------------------------------------------
# Cache
# --------------------------------------------------------------------------------------


def test_load_or_build_caches(scenario, base_cfg, tmp_path):
    cfg = dataclasses.replace(
        base_cfg, spacing_m=50.0, map_spacing_m=25.0, cache_dir=str(tmp_path / "cache")
    )
    path = cache_path(scenario, cfg)
    assert path.parent == tmp_path / "cache"
    assert map_key(scenario) in path.name and ckm_hash(cfg) in path.name
    assert not path.exists()
    built = load_or_build(scenario, cfg, progress=False)
    assert path.is_file() and built.build_seconds > 0
    mtime = path.stat().st_mtime_ns
    again = load_or_build(scenario, cfg, progress=False)
    assert math.isnan(again.build_seconds)
    _assert_same_map(again, built)
    assert path.stat().st_mtime_ns == mtime

    # Another CKM setting: another file; cache_dir itself is not part of the key.
    other = dataclasses.replace(cfg, gain_noise_db=1.0)
    assert cache_path(scenario, other) != path
    assert ckm_hash(dataclasses.replace(cfg, cache_dir="elsewhere")) == ckm_hash(cfg)
    built2 = load_or_build(scenario, other, progress=False)
    assert cache_path(scenario, other).is_file() and built2.build_seconds > 0
    assert not np.array_equal(built2.features, built.features)
    assert sorted(p.name for p in (tmp_path / "cache").iterdir()) == sorted(
        [path.name, cache_path(scenario, other).name]
    )

    # A file under the wrong key (another setting's map) is refused, not silently used.
    cache_path(scenario, other).write_bytes(path.read_bytes())
    with pytest.raises(CKMError, match="CKM settings hash"):
        load_or_build(scenario, other, progress=False)


def test_corrupt_cache_raises_not_rebuilt(scenario, base_cfg, tmp_path):
    cfg = dataclasses.replace(base_cfg, spacing_m=50.0, map_spacing_m=25.0, cache_dir=str(tmp_path))
    path = cache_path(scenario, cfg)
    path.write_bytes(b"PK\x03\x04 definitely not a zip archive")
    with pytest.raises(CKMError, match="not a readable CKM file"):
        load_or_build(scenario, cfg, progress=False)
    assert path.read_bytes() == b"PK\x03\x04 definitely not a zip archive"
    assert not list(tmp_path.glob("*.tmp.npz"))


# --------------------------------------------------------------------------------------
# Report and CLI
# --------------------------------------------------------------------------------------


@pytest.mark.slow
def test_cli_report(tmp_path):
    out = tmp_path / "report"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "sagin.ckm",
            "report",
            "--spacings",
            "50",
            "25",
            "--set",
            "ckm.map_spacing_m=10",
            "--set",
            f"ckm.cache_dir={tmp_path / 'cache'}",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    lines = proc.stdout.splitlines()
    header = next(i for i, s in enumerate(lines) if "spacing_m" in s)
    assert lines[header].split()[:3] == ["spacing_m", "N_CKM", "build_s"]
    assert [lines[header + 1].split()[:2], lines[header + 2].split()[:2]] == [
        ["50", "121"],
        ["25", "441"],
    ]
    assert str(out) in proc.stdout
    with open(out / "ckm_accuracy.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["spacing_m"] for r in rows] == ["50", "25"]
    for r in rows:
        assert float(r["nmse_gain_db"]) < -20 and 0 <= float(r["rate_rel_err"]) < 0.1
        assert 0 <= float(r["best_shift_agree"]) <= 1
    assert float(rows[1]["nmse_gain_db"]) < float(rows[0]["nmse_gain_db"])
    md = (out / "ckm_accuracy.md").read_text().splitlines()
    assert len(md) == 4 and md[0].startswith("| spacing_m") and md[2].startswith("| 50 |")
    assert not list(out.glob("*.png"))  # PNGs only for the default spacing (12.5 m)


def test_cli_rejects_bad_setting():
    proc = subprocess.run(
        [sys.executable, "-m", "sagin.ckm", "report", "--set", "ckm.spacing_m=-1"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 2
    assert "ckm.spacing_m" in proc.stderr and "Traceback" not in proc.stderr


def test_plot_map_error_writes_png(scenario, map50, tmp_path, monkeypatch):
    from sagin.plots import ckm as ckm_plots

    seen = []
    save = ckm_plots.style.save

    def keep(fig, path):  # titles and colour-bar labels (the colour bars' y labels)
        seen.append([(ax.get_title(), ax.get_ylabel()) for ax in fig.axes])
        return save(fig, path)

    monkeypatch.setattr(ckm_plots.style, "save", keep)
    for feature, bs in [("gain_db", GBS), ("excess_m[1]", ABS)]:
        target = tmp_path / "deep" / f"{bs}.png"
        path = plot_map_error(scenario, map50, target, feature, bs)
        assert path == target
        assert path.is_file() and path.stat().st_size > 1000
        with open(path, "rb") as fh:
            assert fh.read(8) == PNG_MAGIC
        assert path.with_suffix(".pdf").is_file()
    first = seen[0]
    assert first[0][0] == "GBS: channel gain, map (Kriging)"
    assert first[1][0].startswith("map - truth (RMSE ") and first[1][0].endswith(" dB)")
    assert {"channel gain [dB]", "error [dB]"} <= {label for _, label in first}
    assert "error [m]" in {label for _, label in seen[1]}
    assert feature_label("gain_db") == ("channel gain", "dB")
    assert feature_label("excess_m[1]") == ("excess length of path 2", "m")


def test_map_spacing_that_does_not_divide_the_area(scenario, base_cfg):
    """A last, shorter cell is fine for the splines; fewer than 4 nodes per axis is refused."""
    cfg = dataclasses.replace(base_cfg, spacing_m=50.0, map_spacing_m=30.0)
    ckm = build_map(scenario, cfg, progress=False)
    assert ckm.grid_x_m[-1] == 500.0 and ckm.grid_x_m[-1] - ckm.grid_x_m[-2] == 20.0
    q = ckm.query_features(GBS, [[490.0, 495.0], [500.0, 500.0]])
    assert np.all(np.isfinite(q))
    with pytest.raises(CKMError, match="needs >= 4 nodes per axis"):
        build_map(scenario, dataclasses.replace(cfg, map_spacing_m=300.0), progress=False)


@pytest.mark.parametrize("batch", [(7,), (2, 3)])
def test_query_all_features_equals_per_bs_queries(map50, batch):
    """One shared-basis evaluation for both BSs = FITPACK's per-feature splines (inside, on
    the edges and corners, and a hair outside within the accepted tolerance)."""
    rng = np.random.default_rng(3)
    eps = 1e-9 * 500.0
    pts = rng.uniform(0.0, 500.0, (*batch, 2))
    pts.reshape(-1, 2)[:5] = [
        [0.0, 0.0],
        [500.0, 500.0],
        [500.0, 0.0],
        [0.0, 500.0],
        [-eps, 500.0 + eps],
    ][: min(5, pts.size // 2)]
    assert map50._stacked[2] is not None  # the shared-basis path is the one under test
    got = map50.query_all_features(pts)
    assert got.shape == (2, *batch, len(map50.feature_names))
    for i, bs in enumerate((GBS, ABS)):
        ref = map50.query_features(bs, pts)
        np.testing.assert_allclose(got[i], ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
        both = map50.all_paths(pts)[i]
        np.testing.assert_allclose(both.power, map50.paths(bs, pts).power, rtol=1e-12)
    with pytest.raises(CKMError, match="outside"):
        map50.query_all_features([[600.0, 10.0]])


def test_ckm_csi_memo_serves_both_bss_from_one_query(scenario, map50, rng):
    from sagin.ckm.csi import CKMCSI

    csi = CKMCSI(scenario, map50)
    pos = rng.uniform(0.0, 500.0, (scenario.num_uavs, 2))
    calls = []
    orig = map50.all_paths
    try:
        object.__setattr__(map50, "all_paths", lambda p: calls.append(1) or orig(p))
        g, a = csi.paths(GBS, pos), csi.paths(ABS, pos)
    finally:
        object.__delattr__(map50, "all_paths")
    assert len(calls) == 1
    np.testing.assert_allclose(g.power, map50.paths(GBS, pos).power, rtol=1e-12)
    np.testing.assert_allclose(a.power, map50.paths(ABS, pos).power, rtol=1e-12)


def test_kriging_window_larger_than_the_data_uses_all_of_it():
    # pykrige's C backend corrupts the heap when asked for more neighbours than points exist
    # (a 6 x 6 measurement grid with ckm.n_closest_points = 49 aborted the process).
    from pykrige.ok import OrdinaryKriging

    from sagin.ckm.kriging import _krige

    rng = np.random.default_rng(0)
    x, y = rng.uniform(0, 100, 20), rng.uniform(0, 100, 20)
    ok = OrdinaryKriging(x, y, np.sin(x / 30) + np.cos(y / 40), variogram_model="gaussian")
    xq, yq = rng.uniform(0, 100, 7), rng.uniform(0, 100, 7)
    np.testing.assert_allclose(
        _krige(ok, xq, yq, 49, "points"), _krige(ok, xq, yq, 20, "points"), rtol=0, atol=0
    )


def test_force_rebuilds_a_corrupt_cache_and_concurrent_builders_both_finish(
    scenario, base_cfg, tmp_path
):
    cfg = dataclasses.replace(base_cfg, spacing_m=50.0, map_spacing_m=25.0, cache_dir=str(tmp_path))
    path = cache_path(scenario, cfg)
    path.write_bytes(b"PK\x03\x04 definitely not a zip archive")
    built = load_or_build(scenario, cfg, progress=False, force=True)
    _assert_same_map(ChannelKnowledgeMap.load(path, scenario), built)
    # Two builders of the same map: the second finds the first's file when it saves, and
    # uses it (no FileExistsError, no shared temporary name).
    first = ChannelKnowledgeMap.load(path, scenario)
    path.unlink()
    real_build = ckm_module.build_map

    def build_while_another_saves(*a, **k):
        out = real_build(*a, **k)
        first.save(path)  # the other process wins the race
        return out

    ckm_module.build_map = build_while_another_saves
    try:
        got = load_or_build(scenario, cfg, progress=False)
    finally:
        ckm_module.build_map = real_build
    _assert_same_map(got, first)
    assert not list(tmp_path.glob("*.tmp.npz"))


@pytest.mark.parametrize(
    ("override", "changes"),
    [
        ("scenario.uav.count=7", False),
        ("scenario.mission.num_slots=30", False),
        ("scenario.mission.layout=random", False),
        ("scenario.eve.position_m=[100.0,120.0,1.5]", False),
        ("scenario.channel.num_realizations=8", False),
        ("scenario.channel.rician_k_db=3.0", False),
        ("scenario.gbs.tx_power_dbm=40.0", False),
        ("scenario.gbs.array_shape=[2,2]", False),
        ("scenario.leo.inclination_deg=60.0", False),
        ("scenario.ma.num_shifts=4", False),
        ("scenario.gbs.position_m=[200.0,250.0,25.0]", True),
        ("scenario.abs.carrier_hz=5.0e9", True),
        ("scenario.channel.los_a=12.0", True),
        ("scenario.channel.eta_nlos_db=15.0", True),
        ("scenario.channel.num_paths=2", True),
        ("scenario.channel.scatterer_height_m=[2.0,20.0]", True),
        ("scenario.seed=3", True),
        ("scenario.area.x_max_m=400.0", True),
        ("scenario.uav.altitude_m=80.0", True),
    ],
)
def test_the_cache_key_holds_exactly_what_the_map_depends_on(scenario, override, changes):
    """A map is reused across what it does not depend on (--set uav.count once rebuilt
    it) and rebuilt for anything it does."""
    other = build_scenario(load_config("paper", overrides=[override]).scenario)
    assert (map_key(other) != map_key(scenario)) == changes
