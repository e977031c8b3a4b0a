"""The map's online refresh (not in the paper; its future work): a map that follows a world
that changed after it was measured (``scenario.world_change``).

:class:`RefreshedCKMCSI` is the channel knowledge map whose predictions are corrected by what
the swarm measures on the way: each slot up to ``ckm.refresh.samples_per_slot`` UAVs served by
an A2G BS measure their link's path features at their position (one CSI acquisition each, as
the offline campaign measured them, with its noise), and the residual against the map's
prediction is kept. A query adds the residual field, the Nadaraya-Watson kernel average of the
kept residuals with a Gaussian kernel of width ``bandwidth_m``, shrunk towards the map by the
weight ``prior_weight`` of a virtual zero residual (MODEL.md, "A map that ages"):

    r(q) = sum_i w_i(q) r_i / (prior_weight + sum_i w_i(q)),  w_i(q) = exp(-|q - p_i|^2 / 2h^2)

Near fresh measurements the features are the measured ones; far from all of them, the map's.
Measurements persist across missions (the same world), the oldest forgotten beyond
``memory`` per station. Options: the nearest kept residual within ``bandwidth_m`` instead of
the kernel average (``estimator: nearest``, :func:`nearest_residual`); the shadows of new
buildings, cast along the station's rays (``estimator: shadow``, :func:`shadow_factor`); any
A2G link of a UAV in the air, not only its serving one (``links: any``); and where that
station has measured least (``selection: coverage``, :meth:`RefreshedCKMCSI.coverage`).

The shadow estimator rests on one fact of the geometry: with the station below the flight
altitude (every A2G station is: the scenario refuses one at or above it) and buildings
standing on the ground, a UAV farther out along the same ray from the
station sees its line of sight cross every building between them lower (its height at
horizontal distance d is ``h_bs + (H - h_bs) d / rho``, falling with the UAV's range
``rho``). So a direct path blocked at range ``rho`` is blocked at every larger range on that
ray, and one clear at ``rho`` is clear at every smaller one. A measurement whose direct path
arrives ``shadow_threshold_db`` or more below the map's is a shadow's: it darkens the ray
beyond it; any other clears the ray before it. Only the direct path's power is corrected
(a building's loss, as measured); the map keeps everything else.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.ckm.csi import CKMCSI, CSISource, MissionWorld
from sagin.ckm.features import path_features, paths_from_features
from sagin.ckm.kriging import measurement_noise_std
from sagin.ckm.map import ChannelKnowledgeMap
from sagin.config import CKMConfig
from sagin.phy.channel import A2GPaths
from sagin.phy.link import SlotRates
from sagin.phy.scenario import Scenario

__all__ = [
    "RefreshedCKMCSI",
    "direct_path_loss_db",
    "kernel_weights",
    "nearest_residual",
    "rate_surprise",
    "residual_field",
    "shadow_factor",
]


def _squared_distances(
    queries_m: NDArray[np.float64], samples_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(n, m) squared horizontal distances between (n, 2) queries and (m, 2) samples [m^2]."""
    return ((queries_m[:, None, :] - samples_m[None, :, :]) ** 2).sum(axis=-1)


def kernel_weights(
    queries_m: NDArray[np.float64], samples_m: NDArray[np.float64], bandwidth_m: float
) -> NDArray[np.float64]:
    """(n, m) Gaussian kernel weights ``exp(-|q - p|^2 / 2h^2)`` of (m, 2) samples at (n, 2)
    queries (module docstring)."""
    return np.exp(-0.5 * _squared_distances(queries_m, samples_m) / bandwidth_m**2)


def residual_field(
    queries_m: NDArray[np.float64],
    samples_m: NDArray[np.float64],
    residuals: NDArray[np.float64],
    bandwidth_m: float,
    prior_weight: float,
) -> NDArray[np.float64]:
    """(n, F) kernel average at (n, 2) ``queries_m`` of the (m, F) ``residuals`` measured at
    (m, 2) ``samples_m``, shrunk towards 0 by ``prior_weight`` (module docstring)."""
    w = kernel_weights(queries_m, samples_m, bandwidth_m)
    return (w @ residuals) / (prior_weight + w.sum(axis=1, keepdims=True))


def nearest_residual(
    queries_m: NDArray[np.float64],
    samples_m: NDArray[np.float64],
    residuals: NDArray[np.float64],
    radius_m: float,
) -> NDArray[np.float64]:
    """(n, F) the residual of the nearest of the (m, 2) ``samples_m`` to each of the (n, 2)
    ``queries_m``, 0 where none is within ``radius_m``: a piecewise-constant field whose
    edges are the samples' Voronoi boundaries (a shadow's edge stays sharp; a kernel average
    spreads it to both sides)."""
    d2 = _squared_distances(queries_m, samples_m)
    j = np.argmin(d2, axis=1)
    near = d2[np.arange(len(j)), j] <= radius_m**2
    return np.where(near[:, None], residuals[j], 0.0)


def _polar(
    points_m: NDArray[np.float64], origin_m: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(range, azimuth)`` [m, rad] of (n, 2) points seen from the (2,) ``origin_m``."""
    d = points_m - origin_m
    return np.hypot(d[:, 0], d[:, 1]), np.arctan2(d[:, 1], d[:, 0])


def shadow_factor(
    queries_m: NDArray[np.float64],
    station_m: NDArray[np.float64],
    samples_m: NDArray[np.float64],
    loss_db: NDArray[np.float64],
    threshold_db: float,
    bandwidth_m: float,
    prior_weight: float,
) -> NDArray[np.float64]:
    """(n,) the factor on the direct path's power at (n, 2) ``queries_m`` of a station at
    (2,) ``station_m``, from its (m, 2) kept measurements and each one's direct-path loss
    against the map ``loss_db`` (m,) [dB] (module docstring).

    A measurement at range ``rho_i`` and azimuth ``phi_i`` is a shadow's where
    ``loss_db <= -threshold_db``. Its weight at a query is
    ``exp(-dphi^2 / 2 delta_i^2)`` in azimuth, ``delta_i = atan(h / rho_i)`` (a lateral
    ``h = bandwidth_m`` at its range: a shadow is a wedge), times 1 along the ray where the
    geometry carries it (a shadow's beyond it, a clear one's before it) and
    ``exp(-drho^2 / 2 h^2)`` the other way. With ``B`` and ``C`` the summed weights of the
    shadow and clear measurements, the query is in a shadow with the weight
    ``p = B / (B + C + prior_weight)`` (the map, measured before the change, votes clear) and
    the factor is ``1 - p + p 10^(l / 10)``, ``l`` the shadow measurements' weighted mean
    loss: 1 where nothing was measured, the measured loss deep in a measured shadow.
    """
    if not len(samples_m):
        return np.ones(len(queries_m))
    rq, aq = _polar(queries_m, station_m)
    rs, as_ = _polar(samples_m, station_m)
    dphi = np.angle(np.exp(1j * (aq[:, None] - as_[None, :])))  # wrapped to (-pi, pi]
    k = np.exp(-0.5 * (dphi / np.arctan2(bandwidth_m, rs)) ** 2)
    gap = (rq[:, None] - rs[None, :]) / bandwidth_m  # > 0: the query lies beyond the sample
    dark = loss_db <= -threshold_db
    w_dark = np.where(dark, k * np.exp(-0.5 * np.minimum(gap, 0.0) ** 2), 0.0)
    w_clear = np.where(dark, 0.0, k * np.exp(-0.5 * np.maximum(gap, 0.0) ** 2))
    b, c = w_dark.sum(axis=1), w_clear.sum(axis=1)
    p = b / (b + c + prior_weight)
    loss = (w_dark @ np.where(dark, loss_db, 0.0)) / np.maximum(b, 1e-300)
    return 1.0 - p + p * 10.0 ** (loss / 10.0)


def direct_path_loss_db(measured: A2GPaths, mapped: A2GPaths) -> NDArray[np.float64]:
    """(n,) how far the measured direct path's power lies below the map's [dB] (negative:
    weaker than the map says)."""
    return 10.0 * np.log10(
        np.maximum(measured.power[..., 0], 1e-300) / np.maximum(mapped.power[..., 0], 1e-300)
    )


def rate_surprise(predicted: SlotRates, achieved: SlotRates) -> NDArray[np.float64] | None:
    """(U,) how far each UAV's achieved link rate departs from the predicted one:
    ``|E_f log2(1 + SINR_achieved) - E_f log2(1 + SINR_predicted)|`` [bit/s/Hz], the mean over
    each one's realizations. What a served UAV learns every slot without a CSI acquisition (its
    link adaptation reports the SINR it decoded at). None when the slot computed no achieved
    rates (the two are the same object: the true channel was not evaluated)."""
    if achieved is predicted:
        return None
    return np.abs(
        np.log2(1.0 + achieved.sinr).mean(axis=0) - np.log2(1.0 + predicted.sinr).mean(axis=0)
    )


class RefreshedCKMCSI(CKMCSI):
    """:class:`~sagin.ckm.csi.CKMCSI` with the online refresh (module docstring).

    Its queries cost no acquisition, as the map's; each measurement costs one, counted for the
    UAV that made it (:attr:`acquisitions`, per mission).

    :param cfg: the CKM settings (``cfg.refresh``; the campaign's noise for the measurements).
    """

    name = "ckm"
    counts_acquisitions: ClassVar[bool] = False  # queries; measurements are counted apart

    def __init__(
        self, world: Scenario | MissionWorld, ckm: ChannelKnowledgeMap, cfg: CKMConfig
    ) -> None:
        super().__init__(world, ckm)
        self.refresh = cfg.refresh
        a = self.scenario.num_a2g
        f = len(ckm.feature_names)
        self._std = measurement_noise_std(ckm.feature_names, cfg)
        self._samples = [np.empty((0, 2)) for _ in range(a)]
        self._residuals = [np.empty((0, f)) for _ in range(a)]
        self._loss_db = [np.empty(0) for _ in range(a)]  # direct-path loss (estimator: shadow)
        self._rng = np.random.default_rng(np.random.SeedSequence([cfg.refresh.seed, 0x4EF5]))
        self.measurements = 0
        """Measurements made since the source was built (all missions)."""

    def kept(self, bs: int) -> int:
        """Measurements of A2G station ``bs`` currently kept."""
        return len(self._samples[bs])

    def _paths_at(self, bs: int, positions_m: NDArray[np.float64]) -> dict[int, A2GPaths]:
        if not 0 <= bs < self.scenario.num_a2g or self.measurements == 0:
            return super()._paths_at(bs, positions_m)
        feats = self.ckm.query_all_features(positions_m)  # (A, ..., F)
        out = {}
        flat = positions_m.reshape(-1, 2)
        for b in range(self.scenario.num_a2g):
            f = feats[b]
            if len(self._samples[b]) and self.refresh.estimator != "shadow":
                f = f + self._correction(b, flat).reshape(f.shape)
            out[b] = paths_from_features(f, self.ckm.num_paths)
            if len(self._samples[b]) and self.refresh.estimator == "shadow":
                out[b] = self._shadowed(b, flat, out[b])
        return out

    def _shadowed(self, b: int, flat: NDArray[np.float64], paths: A2GPaths) -> A2GPaths:
        """The map's ``paths`` of station ``b`` with the direct path's power times
        :func:`shadow_factor` at the (n, 2) positions ``flat``."""
        r = self.refresh
        g = shadow_factor(flat, self.scenario.a2g_positions_m[b, :2], self._samples[b],
                          self._loss_db[b], r.shadow_threshold_db, r.bandwidth_m,
                          r.prior_weight)  # fmt: skip
        power = paths.power.copy()
        power[..., 0] *= g.reshape(power.shape[:-1])
        return paths._replace(power=power)

    def _correction(self, b: int, flat: NDArray[np.float64]) -> NDArray[np.float64]:
        """(n, F) the correction at (n, 2) positions from station ``b``'s kept residuals."""
        h = self.refresh.bandwidth_m
        if self.refresh.estimator == "nearest":
            return nearest_residual(flat, self._samples[b], self._residuals[b], h)
        w = self.refresh.prior_weight
        return residual_field(flat, self._samples[b], self._residuals[b], h, w)

    def coverage(self, bs: int, positions_m: ArrayLike) -> NDArray[np.float64]:
        """(n,) the kernel weight of the kept measurements of A2G station ``bs`` at (n, 2)
        ``positions_m``: how much the correction there rests on measurements (0 where none is
        near; ``prior_weight`` is the map's)."""
        q = np.asarray(positions_m, dtype=np.float64).reshape(-1, 2)
        if not len(self._samples[bs]):
            return np.zeros(len(q))
        return kernel_weights(q, self._samples[bs], self.refresh.bandwidth_m).sum(axis=1)

    def _candidates(
        self, links: NDArray[np.int64], in_air: NDArray[np.bool_] | None
    ) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """``(uavs, stations)`` of the links that may be measured this slot (``links``)."""
        a = self.scenario.num_a2g
        if self.refresh.links == "serving":
            served = np.flatnonzero((links >= 0) & (links < a))
            return served, links[served]
        air = np.arange(len(links)) if in_air is None else np.flatnonzero(in_air)
        return np.repeat(air, a), np.tile(np.arange(a), len(air))

    def _by_coverage(
        self, pos: NDArray[np.float64], uavs: NDArray[np.int64], bss: NDArray[np.int64], n: int
    ) -> NDArray[np.int64]:
        """Indices of ``n`` candidates picked one at a time where that BS's measurements are
        sparsest (the least :meth:`coverage`), each pick counted for the next; ties at random."""
        w = np.empty(len(uavs))
        for b in np.unique(bss):
            w[bss == b] = self.coverage(int(b), pos[uavs[bss == b]])
        order = self._rng.permutation(len(uavs))  # ties broken at random
        picked: list[int] = []
        for _ in range(n):
            free = order[~np.isin(order, picked)]
            i = int(free[np.argmin(w[free])])  # the first of equals: random order
            picked.append(i)
            same = bss == bss[i]
            w[same] += kernel_weights(
                pos[uavs[same]], pos[uavs[i]][None], self.refresh.bandwidth_m
            )[:, 0]
        return np.array(picked, dtype=np.int64)

    def measure(
        self,
        uav_positions_m: ArrayLike,
        links: ArrayLike,
        truth: CSISource,
        surprise: ArrayLike | None = None,
        in_air: ArrayLike | None = None,
    ) -> int:
        """The slot's measurements: up to ``samples_per_slot`` candidate links (``ckm.refresh.
        links``: the UAVs served by an A2G BS, ``links`` (U,) BS index or -1, on that link; or
        every UAV in the air on every A2G BS) measure that link's path features at the UAV's
        position on the true channel ``truth``, with the campaign's noise; returns how many
        were measured (one acquisition each, counted for the UAV).

        :param surprise: (U,) how far each UAV's achieved rate departed from the map's
            prediction; with ``selection: surprise`` the served UAVs with the largest measure
            (required then).
        :param in_air: (U,) the UAVs flying this slot (``links: any``; default all): one that
            lands at its end still measures, at its landing point, as a served one does.
        """
        k = self.refresh.samples_per_slot
        links = np.asarray(links, dtype=np.int64)
        air = None if in_air is None else np.asarray(in_air, dtype=bool)
        uavs, bss = self._candidates(links, air)
        if k == 0 or uavs.size == 0:
            return 0
        n = min(k, uavs.size)
        pos = np.asarray(uav_positions_m, dtype=np.float64)
        if self.refresh.selection == "surprise":
            if surprise is None:
                raise ValueError("ckm.refresh.selection: surprise needs the achieved rates")
            gap = np.asarray(surprise, dtype=np.float64)[uavs]
            pick = np.argsort(-gap, kind="stable")[:n]
        elif self.refresh.selection == "coverage":
            pick = self._by_coverage(pos, uavs, bss, n)
        else:
            pick = self._rng.choice(uavs.size, size=n, replace=False)
        pick = np.sort(pick)
        uavs, bss = uavs[pick], bss[pick]
        for b in np.unique(bss):
            who = uavs[bss == b]
            p = pos[who]
            true = path_features(truth.a2g_paths(int(b), p))
            measured = true + self._rng.standard_normal(true.shape) * self._std
            mapped = self.ckm.query_features(int(b), p)
            residual = measured - mapped
            loss = direct_path_loss_db(paths_from_features(measured, self.ckm.num_paths),
                                       paths_from_features(mapped, self.ckm.num_paths))  # fmt: skip
            # a departure within the change test's noise band is noise, not a change
            residual[np.abs(residual) <= self.refresh.change_threshold * self._std] = 0.0
            keep = self.refresh.memory
            self._samples[b] = np.concatenate([self._samples[b], p])[-keep:]
            self._residuals[b] = np.concatenate([self._residuals[b], residual])[-keep:]
            self._loss_db[b] = np.concatenate([self._loss_db[b], loss])[-keep:]
        np.add.at(self.acquisitions, uavs, 1)
        self.measurements += len(uavs)
        self._paths_memo.clear()  # the corrected predictions changed
        return len(uavs)
