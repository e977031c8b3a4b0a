"""CSI sources: what the environment and every baseline know about the channel (Sec. III-A, V-E).

One interface, two sources:

``PerfectCSI``
    The true channel (the physical world of :mod:`sagin.phy.channel`). Every acquisition is
    counted per agent: one acquisition is one agent obtaining instantaneous CSI for one
    interaction (Sec. V-E, Table csi_overhead2). :meth:`CSISource.candidate_gains` counts one
    per agent it is asked about; a baseline that probes more (AO's candidate headings and
    restarts) calls :meth:`CSISource.acquire` for each probe.
``CKMCSI``
    The channel knowledge map for the GBS and ABS links plus the satellite ephemerides for the
    LEO links; zero acquisitions. Callers pass fast fading drawn independently of the true
    channel's: the map knows the quasi-static multipath, not this slot's fading.

Both give (a) channels for the link layer (:meth:`CSISource.slot_rates`), and (b) the
per-candidate (link, MA configuration) channel gains that go into observations
(:meth:`CSISource.candidate_gains`). Eve's channel is known to the GBS in both (Sec. II-C).

Every source reads the world it describes from a :class:`MissionWorld`: the environment builds
one per instance and gives it to its CSI source and to the true channel that scores the slots,
so a mission's own layout and Eves (``mission.layout: random``, ``mission.eve: random``) reach
them all by one assignment, and no source can go on describing a previous mission's world.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from sagin.ckm.map import ChannelKnowledgeMap
from sagin.phy import channel, link
from sagin.phy.channel import A2GPaths, FastFading, LowRankChannels
from sagin.phy.scenario import Scenario

__all__ = ["CKMCSI", "CSISource", "MissionWorld", "PerfectCSI", "PerfectMapCSI"]


class MissionWorld:
    """The world of the current mission (BSs, scatterers, Eves, starts and goals): the one
    place that says which :class:`~sagin.phy.scenario.Scenario` is in force.

    A scenario is frozen; a mission that draws its own layout or Eves replaces it here, and
    every source built on this world reads the replacement (:attr:`CSISource.scenario`).

    :param scenario: the world of the first mission.
    """

    __slots__ = ("scenario",)

    def __init__(self, scenario: Scenario) -> None:
        self.scenario = scenario
        """The scenario in force; assign a new one to change the world of every reader."""


class CSISource(ABC):
    """Channel state information as one party of the system sees it.

    :param world: the world it describes: a :class:`MissionWorld` shared with the environment
        and its other sources, or a scenario (a world of its own that never changes).
    """

    name: ClassVar[str]
    counts_acquisitions: ClassVar[bool]
    is_true_channel: ClassVar[bool]
    """Whether this source reads the physical channel itself: then what it tells the agents
    is what scores them, and one fast-fading draw of the true stream serves both."""

    def __init__(self, world: Scenario | MissionWorld) -> None:
        self.world = world if isinstance(world, MissionWorld) else MissionWorld(world)
        self.acquisitions = np.zeros(self.scenario.num_uavs, dtype=np.int64)
        """(U,) CSI acquisitions per agent since the last :meth:`reset_counters`."""
        self._paths_memo: dict[int, tuple[Scenario, bytes, A2GPaths]] = {}

    @property
    def scenario(self) -> Scenario:
        """The world this source describes now (:attr:`MissionWorld.scenario`; read-only here:
        change the world, not one reader of it)."""
        return self.world.scenario

    # -- what differs between sources ------------------------------------------------------

    @abstractmethod
    def a2g_paths(self, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
        """Path parameters of A2G BS ``bs`` at (n, 2) UAV positions."""

    # -- shared ----------------------------------------------------------------------------

    def paths(self, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
        """:meth:`a2g_paths`, remembered for the last positions asked about per BS.

        A slot asks twice at the same positions (the observation's candidate gains and the
        link layer's rates); the paths are a deterministic function of the positions, so the
        second answer is the first. The key is the world and the positions' bytes (a copy), so
        a caller that changes its array in place, or a new mission's world, gets fresh paths;
        the result's arrays are read-only.
        """
        pos = np.ascontiguousarray(uav_positions_m, dtype=np.float64)
        key = pos.shape.__repr__().encode() + pos.tobytes()
        world = self.scenario
        hit = self._paths_memo.get(bs)
        if hit is not None and hit[0] is world and hit[1] == key:
            return hit[2]
        for b, out in self._paths_at(bs, pos).items():
            for a in out:
                a.setflags(write=False)  # shared by the callers: read-only, so none can alter it
            self._paths_memo[b] = (world, key, out)
        return self._paths_memo[bs][2]

    def _paths_at(self, bs: int, positions_m: NDArray[np.float64]) -> dict[int, A2GPaths]:
        """Paths of ``bs`` (and of other BSs where they come at no extra cost) for the memo."""
        return {bs: self.a2g_paths(bs, positions_m)}

    def acquire(self, agents: ArrayLike | None = None, count: int = 1) -> None:
        """Record ``count`` acquisitions for each of ``agents`` (all UAVs if None)."""
        if count < 0:
            raise ValueError(f"count must be >= 0, got {count}")
        u = self.scenario.num_uavs
        idx = np.arange(u) if agents is None else np.asarray(agents, np.int64).reshape(-1)
        if np.any((idx < 0) | (idx >= u)):
            raise ValueError(f"agent indices must be in 0..{u - 1}, got {idx}")
        if self.counts_acquisitions:
            np.add.at(self.acquisitions, idx, count)

    def reset_counters(self) -> None:
        """Zero the acquisition counters."""
        self.acquisitions[:] = 0

    @property
    def total_acquisitions(self) -> int:
        """Sum of the per-agent counters."""
        return int(self.acquisitions.sum())

    def a2g_factors(
        self, bs: int, uav_positions_m: ArrayLike, ma_positions_m: ArrayLike, fading: ArrayLike
    ) -> LowRankChannels:
        """A2G channels in path form; see :func:`sagin.phy.channel.a2g_factors`."""
        sc = self.scenario
        return channel.a2g_factors_from_paths(
            self.paths(bs, uav_positions_m),
            ma_positions_m,
            sc.a2g_elements_m[bs],
            float(sc.wavelength_m[bs]),
            fading,
        )

    def a2g_channels(
        self, bs: int, uav_positions_m: ArrayLike, ma_positions_m: ArrayLike, fading: ArrayLike
    ) -> NDArray[np.complex128]:
        """(R, n, M, K) A2G channels; see :func:`sagin.phy.channel.a2g_channels`."""
        return self.a2g_factors(bs, uav_positions_m, ma_positions_m, fading).dense()

    def a2s_factors(self, bs: int, slot: int, uav_positions_m: ArrayLike) -> LowRankChannels:
        """A2S channels in path form (one path) from the ephemerides (geometry only)."""
        return channel.a2s_factors(self.scenario, bs, slot, uav_positions_m)

    def a2s_channels(
        self, bs: int, slot: int, uav_positions_m: ArrayLike
    ) -> NDArray[np.complex128]:
        """(1, n, K_u, K_s) A2S channels from the ephemerides (geometry only)."""
        return self.a2s_factors(bs, slot, uav_positions_m).dense()

    def eve_channel(self, fading: ArrayLike, bs: int = 0, eve: int = 0) -> NDArray[np.complex128]:
        """(R, K_b) BS ``bs`` -> Eve ``eve`` channel (the paper's one GBS and one Eve by
        default), known to the BS (Sec. II-C); ``fading`` (R, L)."""
        return channel.eve_channel(self.scenario, fading, bs, eve)

    def eve_channels(self, bs: int, fading: FastFading) -> NDArray[np.complex128]:
        """(E, R, K_b) every Eve's channel from the eavesdropped BS ``bs``, known to that BS
        (Sec. II-C; :func:`sagin.phy.channel.eve_channels`)."""
        return channel.eve_channels(self.scenario, bs, fading.eve)

    def slot_rates(
        self,
        uav_positions_m: ArrayLike,
        links: ArrayLike,
        ma_positions_m: ArrayLike,
        slot: int,
        fading: FastFading,
    ) -> link.SlotRates:
        """Secrecy rates of one slot computed from this source's channels."""
        return link.slot_secrecy_rates(
            self.scenario, uav_positions_m, links, ma_positions_m, slot, fading, source=self
        )

    def candidate_gains(
        self,
        uav_positions_m: ArrayLike,
        slot: int,
        ma_candidates_m: ArrayLike,
        agents: ArrayLike | None = None,
    ) -> NDArray[np.float64]:
        """Channel gain of every candidate (link, MA configuration) of every UAV.

        A2G links: the static beamforming gain ``sigma_max^2`` of each candidate MA
        configuration (:func:`sagin.phy.channel.static_channel_gain`); LEO links: ``beta K_u K_s``
        of the LoS channel (the upper ULA does not move), zero below the horizon.
        Counts one acquisition per agent asked about (PerfectCSI).

        :param uav_positions_m: (U, 2) positions [m].
        :param ma_candidates_m: (U, S, M, 2) or (S, M, 2) candidate MA positions [m].
        :param agents: indices of the agents that acquire CSI by this call (default: all U,
            when ``uav_positions_m`` is the swarm); ``[]`` counts nothing.
        :return: (U, B, S) float64 linear gains.
        """
        sc = self.scenario
        pos = np.asarray(uav_positions_m, dtype=np.float64)
        u = pos.shape[0]
        cand = np.asarray(ma_candidates_m, dtype=np.float64)
        if cand.ndim == 3:
            cand = np.broadcast_to(cand, (u, *cand.shape))
        s = cand.shape[1]
        out = np.empty((u, sc.num_bs, s))
        for bs in range(sc.num_a2g):
            out[:, bs] = channel.static_channel_gain(
                self.paths(bs, pos), cand, sc.a2g_elements_m[bs], float(sc.wavelength_m[bs])
            )
        elev = link.satellite_elevations_deg(sc, slot, pos)  # (S_sat, U)
        first = sc.first_satellite
        for b in range(first, sc.num_bs):
            gain = channel.a2s_gain(sc, b, slot, pos) * (elev[b - first] > 0.0)
            out[:, b] = gain[:, None]
        if agents is None:
            if u != sc.num_uavs:
                raise ValueError(
                    f"{u} positions for {sc.num_uavs} agents: pass agents= (the indices of the UAVs"
                    " that acquire CSI, or [] for an evaluation that is no agent's acquisition)"
                )
            agents = np.arange(u)
        self.acquire(agents)
        return out


class PerfectCSI(CSISource):
    """The true instantaneous channel; every acquisition is counted."""

    name = "csi"
    counts_acquisitions = True
    is_true_channel = True

    def a2g_paths(self, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
        return channel.a2g_paths(self.scenario, bs, uav_positions_m)


class PerfectMapCSI(PerfectCSI):
    """A channel knowledge map without error (``ckm.perfect``, for evaluations; not in the
    paper): its queries read the true channel of the world in force, and, as a map's, cost no
    acquisition. What a CKM-trained policy does when its map knows the world exactly, a
    changed one included (MODEL.md, "A map that ages")."""

    name = "ckm"
    counts_acquisitions = False


class CKMCSI(CSISource):
    """The channel knowledge map plus ephemerides; no acquisitions.

    :param ckm: a map built for the world's scenario (checked).
    """

    name = "ckm"
    counts_acquisitions = False
    is_true_channel = False

    def __init__(self, world: Scenario | MissionWorld, ckm: ChannelKnowledgeMap) -> None:
        super().__init__(world)
        ckm.check_scenario(self.scenario)
        self.ckm = ckm

    def a2g_paths(self, bs: int, uav_positions_m: ArrayLike) -> A2GPaths:
        return self.ckm.paths(bs, uav_positions_m)

    def _paths_at(self, bs: int, positions_m: NDArray[np.float64]) -> dict[int, A2GPaths]:
        # A slot asks for every A2G BS at the same positions: one map evaluation serves all.
        if not 0 <= bs < self.scenario.num_a2g:
            return super()._paths_at(bs, positions_m)
        paths = self.ckm.all_paths(positions_m)
        return dict(zip(range(self.scenario.num_a2g), paths, strict=True))
