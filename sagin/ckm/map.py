"""Channel knowledge map (CKM) by ordinary Kriging (Sec. III-A, eq. kriging_final): the stored
map, its online query and its cache.

Offline (:mod:`sagin.ckm.kriging`): a measurement campaign samples the true channel of each A2G
base station (GBS, ABS) at ``N_CKM`` locations at the flight altitude; each measurement is a
real feature vector of path parameters (:mod:`sagin.ckm.features`). Each feature is
interpolated by ordinary Kriging onto a dense grid; the grid is the stored map
(:class:`ChannelKnowledgeMap`, built by :func:`build_map`, cached by :func:`load_or_build`).

Online: a query interpolates the stored grid (cubic spline) at the UAV's location; no Kriging runs.
The paper keys the map by (location, MA configuration); here the MA configuration enters
analytically: the map returns the paths, and :func:`sagin.phy.channel.a2g_channels_from_paths`
builds the channel for any MA positions (``docs/MODEL.md`` explains why: the per-shift channel
gain varies on the scale of a wavelength, the path parameters on the scale of metres).

File format (``.npz``, read with ``allow_pickle=False``): ``format`` (the string
``"sagin-ckm"``), ``version`` (int), ``scenario_hash`` and ``ckm_hash`` (str), ``grid_x_m`` (W,)
and ``grid_y_m`` (H,) [m], ``features`` (A, F, H, W) float64 (A A2G stations: 2 in the paper),
``feature_names`` (F,) str, ``num_paths`` (int), ``variogram_models`` (A, F) str and
``variogram_params`` (A, F, 3) float64 (pykrige's parameters, NaN-padded).
"""

from __future__ import annotations

import hashlib
import json
import os
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import interpolate

from sagin.atomic import save_atomic
from sagin.ckm.features import feature_names, paths_from_features
from sagin.ckm.kriging import CKMError, VariogramFit, krige_stations
from sagin.config import CKMConfig, to_dict
from sagin.phy.channel_models import A2GPaths
from sagin.phy.scenario import Scenario

__all__ = [
    "FORMAT_VERSION",
    "ChannelKnowledgeMap",
    "build_map",
    "cache_path",
    "ckm_hash",
    "load_or_build",
    "map_inputs",
    "map_key",
]

FORMAT = "sagin-ckm"
FORMAT_VERSION = 1


def _cubic_basis(
    x: NDArray[np.float64], knots: NDArray[np.float64]
) -> tuple[NDArray[np.integer[Any]], NDArray[np.float64]]:
    """Indices and values (P, 4) of the 4 cubic B-splines that are nonzero at each point."""
    b = interpolate.BSpline.design_matrix(x, knots, 3, extrapolate=True)
    if not np.all(np.diff(b.indptr) == 4):
        raise AssertionError("a cubic B-spline basis has 4 functions at each point")
    return b.indices.reshape(-1, 4), b.data.reshape(-1, 4)


def map_inputs(scenario: Scenario) -> dict[str, Any]:
    """Exactly the parts of ``scenario`` the map depends on: the mapped area and the flight
    altitude, each A2G BS's array position, wavelength and static scatterers as they were
    when the map was measured (which the scenario seed places; ``mapped_scatterers_m``), and
    the channel parameters of the path gains (the LoS probability
    and the excess losses, eq. pathloss_A2G) and of the path count, and the blockers standing
    when it was measured (none unless ``world_change.remap``).

    Nothing else enters the path features (:func:`sagin.phy.channel.a2g_paths`): the number of
    UAVs, their starts and goals, the mission, the eavesdropper, the satellites, the BS arrays
    and powers (applied to the paths at query time), the fast fading and its realizations.
    """
    a = scenario.config.area
    ch = scenario.config.channel
    # The propagation model, named only when it is not the paper's (keys of existing maps stay);
    # so are blockers, named only when the map was measured with some (world_change.remap).
    model: dict[str, Any] = {} if ch.model == "paper" else {"model": ch.model}
    blockers = scenario.mapped_blockers_m
    if len(blockers):
        model["blockers_m"] = np.asarray(blockers, float).tolist()
        model["blockage_loss_db"] = scenario.config.world_change.blockage_loss_db
    return {
        "area_m": [a.x_min_m, a.x_max_m, a.y_min_m, a.y_max_m],
        "uav_altitude_m": float(scenario.uav_altitude_m),
        "bs": [
            {
                "position_m": np.asarray(scenario.a2g_positions_m[b], float).tolist(),
                "wavelength_m": float(scenario.wavelength_m[b]),
                "scatterers_m": np.asarray(scenario.mapped_scatterers_m[b], float).tolist(),
            }
            for b in range(scenario.num_a2g)
        ],
        "channel": {
            "los_a": ch.los_a,
            "los_b": ch.los_b,
            "eta_los_db": ch.eta_los_db,
            "eta_nlos_db": ch.eta_nlos_db,
            "num_paths": ch.num_paths,
            **model,
        },
    }


def map_key(scenario: Scenario) -> str:
    """SHA-256 (16 hex chars) of :func:`map_inputs`: the scenario key of a map (its cache file
    name and the ``scenario_hash`` a loaded map is checked against)."""
    text = json.dumps(map_inputs(scenario), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def ckm_hash(cfg: CKMConfig) -> str:
    """SHA-256 (16 hex chars) of the CKM settings that change the map (not ``cache_dir``, nor
    the online ``refresh`` of its predictions, nor ``perfect``, which replaces them)."""
    skip = ("cache_dir", "refresh", "perfect")
    data = {k: v for k, v in to_dict(cfg).items() if k not in skip}
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_StackedSplines = tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64] | None, bool]


@dataclass(frozen=True, eq=False)
class ChannelKnowledgeMap:
    """A built CKM: path features of every A2G station (the GBS and the ABS in the paper) on a
    dense grid at the flight altitude."""

    grid_x_m: NDArray[np.float64]
    """(W,) grid abscissae [m], uniformly spaced."""
    grid_y_m: NDArray[np.float64]
    """(H,) grid ordinates [m], uniformly spaced."""
    features: NDArray[np.float64]
    """(A, F, H, W) Kriged features of the A2G stations, by BS index (GBS 0, ABS 1 in the
    paper)."""
    num_paths: int
    """L."""
    scenario_hash: str
    """:func:`map_key` of the scenario the map was built for (a hash of exactly the scenario's
    parts the map depends on)."""
    ckm_hash: str
    """Hash of the CKM settings."""
    variograms: tuple[tuple[VariogramFit, ...], ...]
    """(A, F) variogram fits."""
    build_seconds: float = float("nan")
    """Wall time of the build (NaN when loaded)."""
    _splines: tuple[tuple[interpolate.RectBivariateSpline, ...], ...] = field(
        init=False, repr=False, compare=False
    )
    """(A, F) bicubic splines of the feature grids, built by ``__post_init__``."""
    _stacked: _StackedSplines = field(init=False, repr=False, compare=False)
    """``(t_y, t_x, coef, square)``: the splines' shared knots, their coefficients side by side
    (None where the knots differ) and whether both knot vectors are the same."""

    def __post_init__(self) -> None:
        # Interpolating bicubic splines of every feature grid (FITPACK, not-a-knot ends, so
        # no artefacts at the area's edges), built once; error O(h^4) for smooth features.
        splines = tuple(
            tuple(
                interpolate.RectBivariateSpline(self.grid_y_m, self.grid_x_m, g, kx=3, ky=3, s=0)
                for g in grids
            )
            for grids in self.features
        )
        object.__setattr__(self, "_splines", splines)
        # All features of all stations are interpolated on one grid, so their splines share knots:
        # one evaluation of the basis at the query points then serves all 2 F of them.
        t_y, t_x = splines[0][0].tck[:2]
        shared = all(
            np.array_equal(sp.tck[0], t_y) and np.array_equal(sp.tck[1], t_x)
            for spls in splines
            for sp in spls
        )
        coef = None
        if shared:
            # (Ny * Nx, 2 F): the 2 F coefficients of one basis function side by side, so a
            # query gathers 16 contiguous rows per point.
            coef = np.stack([sp.tck[2] for g in splines for sp in g], axis=-1)
        square = t_x.shape == t_y.shape and np.array_equal(t_x, t_y)
        object.__setattr__(self, "_stacked", (t_y, t_x, coef, square))

    @property
    def num_stations(self) -> int:
        """A, the A2G stations the map covers (BS indices 0..A-1)."""
        return int(self.features.shape[0])

    @property
    def feature_names(self) -> tuple[str, ...]:
        """Names of the F features."""
        return feature_names(self.num_paths)

    def check_scenario(self, scenario: Scenario) -> None:
        """Raise :class:`CKMError` unless the map was built for ``scenario``."""
        if self.scenario_hash != map_key(scenario):
            raise CKMError(
                f"map built for scenario {self.scenario_hash}, not for {map_key(scenario)}: "
                "rebuild it (python -m sagin.ckm build --force, with the run's --profile/--set) "
                "or load the matching file"
            )

    def query_features(self, bs: int, positions_m: ArrayLike) -> NDArray[np.float64]:
        """Cubic-spline interpolation of the stored grid at (..., 2) positions; (..., F).

        Positions must lie in the mapped area (its edges included); outside raises
        :class:`CKMError`. Beyond the last nodes the spline mirrors the grid.
        """
        if not 0 <= bs < self.num_stations:
            raise CKMError(
                f"bs={bs}: the map covers the A2G stations only (the GBSs and ABSs, BS "
                f"indices 0..{self.num_stations - 1})"
            )
        p = self._checked_positions(positions_m)
        splines = self._splines[bs]
        out = np.stack([spl.ev(p[..., 1], p[..., 0]) for spl in splines], axis=-1)
        return out

    def query_all_features(self, positions_m: ArrayLike) -> NDArray[np.float64]:
        """:meth:`query_features` of every A2G station at once; (A, ..., F).

        The same splines, evaluated through one shared B-spline basis: the same numbers to
        rounding, and one basis evaluation instead of one per station (``docs/PERFORMANCE.md``).
        """
        p = self._checked_positions(positions_m)
        t_y, t_x, coef, square = self._stacked
        if coef is None:
            return np.stack([self.query_features(bs, p) for bs in range(self.num_stations)])
        gx, gy = self.grid_x_m, self.grid_y_m
        # Accepted points a hair outside are clamped to the edge, as FITPACK's evaluation is.
        x = np.clip(p[..., 0].reshape(-1), gx[0], gx[-1])
        y = np.clip(p[..., 1].reshape(-1), gy[0], gy[-1])
        if square:
            # A square grid (the default): one basis evaluation for both coordinates.
            idx, val = _cubic_basis(np.concatenate([y, x]), t_y)
            n = len(y)
            iy, ix, wy, wx = idx[:n], idx[n:], val[:n], val[n:]
        else:
            (iy, wy), (ix, wx) = _cubic_basis(y, t_y), _cubic_basis(x, t_x)
        # The 16 basis functions under each point, by flat index into the Ny x Nx grid.
        k = (iy[:, :, None] * (len(t_x) - 4) + ix[:, None, :]).reshape(len(iy), 16)
        w = (wy[:, :, None] * wx[:, None, :]).reshape(len(iy), 1, 16)
        out = (w @ coef[k])[:, 0]  # (P, 2 F)
        a = self.num_stations
        f = coef.shape[1] // a
        out = np.moveaxis(out.reshape(-1, a, f), 0, 1)  # (A, P, F)
        return out.reshape((a, *p.shape[:-1], f))

    def all_paths(self, positions_m: ArrayLike) -> tuple[A2GPaths, ...]:
        """:meth:`paths` of every A2G station from one :meth:`query_all_features`."""
        every = paths_from_features(self.query_all_features(positions_m), self.num_paths)
        return tuple(A2GPaths(*(x[i] for x in every)) for i in range(self.num_stations))

    def _checked_positions(self, positions_m: ArrayLike) -> NDArray[np.float64]:
        """(..., 2) positions as float64, or :class:`CKMError` for a shape or area violation."""
        p = np.asarray(positions_m, dtype=np.float64)
        if p.ndim == 0 or p.shape[-1] != 2:
            raise CKMError(f"positions must have shape (..., 2) [x, y], got {p.shape}")
        gx, gy = self.grid_x_m, self.grid_y_m
        eps = 1e-9 * max(1.0, abs(gx[-1]), abs(gy[-1]))
        outside = (
            ~np.isfinite(p).all(-1)
            | (p[..., 0] < gx[0] - eps)
            | (p[..., 0] > gx[-1] + eps)
            | (p[..., 1] < gy[0] - eps)
            | (p[..., 1] > gy[-1] + eps)
        )
        if np.any(outside):
            bad = p[outside][0]
            raise CKMError(
                f"query at ({bad[0]:.3f}, {bad[1]:.3f}) m is outside the mapped area "
                f"[{gx[0]:g}, {gx[-1]:g}] x [{gy[0]:g}, {gy[-1]:g}] m"
            )
        return p

    def paths(self, bs: int, positions_m: ArrayLike) -> A2GPaths:
        """Path parameters predicted by the map at (..., 2) positions."""
        return paths_from_features(self.query_features(bs, positions_m), self.num_paths)

    def save(self, path: str | os.PathLike[str], overwrite: bool = False) -> Path:
        """Write the map as ``.npz`` (no pickle); refuses to replace a file unless ``overwrite``."""
        path = Path(path)
        if path.exists() and not overwrite:
            raise FileExistsError(f"{path} exists; pass overwrite=True to replace it")
        # A temporary name of its own per writer: two processes building the same map must not
        # share one (the last rename wins; both wrote the same map).
        return save_atomic(path, self._write, unique=True)

    def _write(self, tmp: Path) -> None:
        f = len(self.feature_names)
        params = np.full((self.num_stations, f, 3), np.nan)
        for b, fits in enumerate(self.variograms):
            for i, fit in enumerate(fits):
                params[b, i, : len(fit.params)] = fit.params[:3]
        np.savez(
            tmp,
            format=np.array(FORMAT),
            version=np.array(FORMAT_VERSION),
            scenario_hash=np.array(self.scenario_hash),
            ckm_hash=np.array(self.ckm_hash),
            grid_x_m=self.grid_x_m,
            grid_y_m=self.grid_y_m,
            features=self.features,
            feature_names=np.array(self.feature_names),
            num_paths=np.array(self.num_paths),
            variogram_models=np.array([[v.model for v in fits] for fits in self.variograms]),
            variogram_params=params,
            holdout_nrmse=np.array([[v.holdout_nrmse for v in fits] for fits in self.variograms]),
        )

    @classmethod
    def _from_arrays(cls, arrays: dict[str, NDArray[Any]], path: Path) -> ChannelKnowledgeMap:
        """Validate the members of a map file and build the map (see :meth:`load`)."""
        if arrays["format"].shape != () or str(arrays["format"]) != FORMAT:
            raise CKMError(f"{path}: format {str(arrays['format'])!r} is not {FORMAT!r}")
        version = arrays["version"]
        if version.shape != () or version.dtype.kind not in "iu":
            raise CKMError(f"{path}: version must be an integer, got {version!r}")
        if int(version) != FORMAT_VERSION:
            raise CKMError(
                f"{path}: format version {int(version)}, this code reads {FORMAT_VERSION}"
            )
        num_paths = int(arrays["num_paths"])
        if num_paths < 1:
            raise CKMError(f"{path}: num_paths must be >= 1, got {num_paths}")
        names = tuple(str(n) for n in arrays["feature_names"])
        if names != feature_names(num_paths):
            raise CKMError(f"{path}: feature names do not match L = {num_paths}")
        gx, gy, feats = arrays["grid_x_m"], arrays["grid_y_m"], arrays["features"]
        if gx.ndim != 1 or gy.ndim != 1 or gx.size < 4 or gy.size < 4:
            raise CKMError(f"{path}: grids must be 1-D with >= 4 nodes, got {gx.shape}, {gy.shape}")
        f = len(names)
        a = int(feats.shape[0]) if feats.ndim == 4 and feats.shape[0] >= 1 else 2
        _check_array(path, "features", feats, (a, f, gy.size, gx.size), "f")
        if not (np.all(np.isfinite(feats)) and np.all(np.isfinite(gx)) and np.all(np.isfinite(gy))):
            raise CKMError(f"{path}: non-finite features or grid")
        if not (np.all(np.diff(gx) > 0) and np.all(np.diff(gy) > 0)):
            raise CKMError(f"{path}: the grid is not strictly increasing")
        models, params, nrmse = (
            arrays["variogram_models"],
            arrays["variogram_params"],
            arrays["holdout_nrmse"],
        )
        _check_array(path, "variogram_models", models, (a, f), "U")
        _check_array(path, "variogram_params", params, (a, f, 3), "f")
        _check_array(path, "holdout_nrmse", nrmse, (a, f), "f")
        fits = tuple(
            tuple(
                VariogramFit(
                    str(models[b, i]),
                    tuple(float(v) for v in params[b, i] if np.isfinite(v)),
                    float(nrmse[b, i]),
                )
                for i in range(f)
            )
            for b in range(2)
        )
        return cls(
            gx, gy, feats, num_paths, str(arrays["scenario_hash"]), str(arrays["ckm_hash"]), fits
        )

    @classmethod
    def load(
        cls, path: str | os.PathLike[str], scenario: Scenario | None = None
    ) -> ChannelKnowledgeMap:
        """Read a map written by :meth:`save`, checking format, version, shapes and values.

        :param scenario: if given, the map must have been built for it.
        :raises CKMError: a missing, truncated, corrupt or foreign file, or another scenario's map.
        """
        path = Path(path)
        if not path.is_file():
            raise CKMError(f"{path}: no such map file")
        try:
            with np.load(path, allow_pickle=False) as data:
                arrays = {k: data[k] for k in data.files}
        except (zipfile.BadZipFile, OSError, EOFError, ValueError, KeyError) as exc:
            raise CKMError(f"{path}: not a readable CKM file ({exc})") from None
        need = (
            "format",
            "version",
            "scenario_hash",
            "ckm_hash",
            "grid_x_m",
            "grid_y_m",
            "features",
            "feature_names",
            "num_paths",
            "variogram_models",
            "variogram_params",
            "holdout_nrmse",
        )
        missing = [k for k in need if k not in arrays]
        if missing:
            raise CKMError(f"{path}: missing entries {missing}")
        try:
            ckm = cls._from_arrays(arrays, path)
        except CKMError:
            raise
        except (TypeError, ValueError, IndexError, KeyError, OverflowError) as exc:
            raise CKMError(f"{path}: malformed entry ({type(exc).__name__}: {exc})") from None
        if scenario is not None:
            ckm.check_scenario(scenario)
        return ckm


def _check_array(path: Path, name: str, a: NDArray[Any], shape: tuple[int, ...], kind: str) -> None:
    if a.shape != shape or a.dtype.kind not in kind:
        raise CKMError(
            f"{path}: {name} has shape {a.shape} and dtype {a.dtype}, "
            f"expected {shape} of dtype kind {kind!r}"
        )


def build_map(scenario: Scenario, cfg: CKMConfig, progress: bool = True) -> ChannelKnowledgeMap:
    """Run the measurement campaign and Krige every feature of every A2G station
    (:func:`sagin.ckm.kriging.krige_stations`): the map of ``scenario`` and ``cfg``."""
    t0 = time.perf_counter()
    # The campaign measures the world as it was mapped (scenario.world_change: it may have
    # changed since, and the true channel sees the change).
    grids = krige_stations(scenario.as_mapped(), cfg, progress)
    return ChannelKnowledgeMap(
        grids.grid_x_m,
        grids.grid_y_m,
        grids.features,
        scenario.config.channel.num_paths,
        map_key(scenario),
        ckm_hash(cfg),
        grids.variograms,
        time.perf_counter() - t0,
    )


def cache_path(scenario: Scenario, cfg: CKMConfig) -> Path:
    """Where the map of (scenario, CKM settings) is cached."""
    return Path(cfg.cache_dir) / f"ckm-{map_key(scenario)}-{ckm_hash(cfg)}.npz"


def load_or_build(
    scenario: Scenario, cfg: CKMConfig, progress: bool = True, force: bool = False
) -> ChannelKnowledgeMap:
    """The cached map of this scenario and CKM settings, built and cached on first use.

    A cached file that is corrupt raises :class:`CKMError` (it is not silently rebuilt over);
    ``force`` rebuilds and replaces it. Two processes building the same map at once both
    finish: each writes its own temporary file, and one that finds the other's file in place
    loads it.
    """
    path = cache_path(scenario, cfg)
    if path.exists() and not force:
        ckm = ChannelKnowledgeMap.load(path, scenario)
        if ckm.ckm_hash != ckm_hash(cfg):
            raise CKMError(
                f"{path}: CKM settings hash {ckm.ckm_hash} != {ckm_hash(cfg)}; rebuild it with "
                "python -m sagin.ckm build --force (same --profile/--set)"
            )
        return ckm
    ckm = build_map(scenario, cfg, progress=progress)
    try:
        ckm.save(path, overwrite=force)
    except FileExistsError:
        # Another process built the same map meanwhile: use its file (the same map).
        return load_or_build(scenario, cfg, progress=progress)
    return ckm
