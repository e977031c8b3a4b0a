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
``memory`` per station.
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

__all__ = ["RefreshedCKMCSI", "rate_surprise", "residual_field"]


def residual_field(
    queries_m: NDArray[np.float64],
    samples_m: NDArray[np.float64],
    residuals: NDArray[np.float64],
    bandwidth_m: float,
    prior_weight: float,
) -> NDArray[np.float64]:
    """(n, F) kernel average at (n, 2) ``queries_m`` of the (m, F) ``residuals`` measured at
    (m, 2) ``samples_m``, shrunk towards 0 by ``prior_weight`` (module docstring)."""
    d2 = ((queries_m[:, None, :] - samples_m[None, :, :]) ** 2).sum(axis=-1)  # (n, m)
    w = np.exp(-0.5 * d2 / bandwidth_m**2)
    return (w @ residuals) / (prior_weight + w.sum(axis=1, keepdims=True))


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
            if len(self._samples[b]):
                r = residual_field(flat, self._samples[b], self._residuals[b],
                                   self.refresh.bandwidth_m, self.refresh.prior_weight)  # fmt: skip
                f = f + r.reshape(f.shape)
            out[b] = paths_from_features(f, self.ckm.num_paths)
        return out

    def measure(
        self,
        uav_positions_m: ArrayLike,
        links: ArrayLike,
        truth: CSISource,
        surprise: ArrayLike | None = None,
    ) -> int:
        """The slot's measurements: up to ``samples_per_slot`` of the UAVs served by an A2G BS
        (``links``, (U,) BS index or -1) measure that link's path features at their positions
        on the true channel ``truth``, with the campaign's noise; returns how many measured.

        :param surprise: (U,) how far each UAV's achieved rate departed from the map's
            prediction; with ``selection: surprise`` the served UAVs with the largest measure
            (required then), else a uniform draw among them.
        """
        k = self.refresh.samples_per_slot
        links = np.asarray(links, dtype=np.int64)
        served = np.flatnonzero((links >= 0) & (links < self.scenario.num_a2g))
        if k == 0 or served.size == 0:
            return 0
        n = min(k, served.size)
        if self.refresh.selection == "surprise":
            if surprise is None:
                raise ValueError("ckm.refresh.selection: surprise needs the achieved rates")
            gap = np.asarray(surprise, dtype=np.float64)[served]
            chosen = np.sort(served[np.argsort(-gap, kind="stable")[:n]])
        else:
            chosen = np.sort(self._rng.choice(served, size=n, replace=False))
        pos = np.asarray(uav_positions_m, dtype=np.float64)
        for b in np.unique(links[chosen]):
            who = chosen[links[chosen] == b]
            p = pos[who]
            true = path_features(truth.a2g_paths(int(b), p))
            measured = true + self._rng.standard_normal(true.shape) * self._std
            residual = measured - self.ckm.query_features(int(b), p)
            # a departure within the change test's noise band is noise, not a change
            residual[np.abs(residual) <= self.refresh.change_threshold * self._std] = 0.0
            keep = self.refresh.memory
            self._samples[b] = np.concatenate([self._samples[b], p])[-keep:]
            self._residuals[b] = np.concatenate([self._residuals[b], residual])[-keep:]
        np.add.at(self.acquisitions, chosen, 1)
        self.measurements += len(chosen)
        self._paths_memo.clear()  # the corrected predictions changed
        return len(chosen)
