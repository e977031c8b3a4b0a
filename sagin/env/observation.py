"""The swarm's observations: local observation and global state of every UAV (Sec. IV-B2).

==================== ===================================================================
part                 values per UAV
==================== ===================================================================
state ``x_u``        eq. uav_state_feature: position and goal (area-normalized), slack to
                     the goal, remaining slots, last link (one-hot, "none" first), the
                     candidate gain features of every (link, shift), the MA configuration
                     (one-hot shift, or antenna positions over the region's half width)
look-ahead           (``lookahead``) the gain features of every (link, shift) at the
                     position each heading leads to, ``K_dir B N_sh`` values
Eve margin           (``eve_feature``) :func:`eve_margins` at the current position (and each
                     heading's next one with ``lookahead``), over 10 bit/s/Hz
rank                 (``rank_feature``) :func:`gain_ranks`, ``B`` values in [0, 1]
neighbours           the ``K_nb`` nearest UAVs within range: relative position over the range
                     and a present flag (nearest first, zero-padded)
loads                the BS loads of the last slot over their capacities
==================== ===================================================================

``local`` is those parts in that order, (U, D_local) float32 (eq. uav_observation_feature);
``global`` is every UAV's ``x_u`` (the same order for all agents) and the loads, (U, D_global)
float32, for the centralized critic. A candidate gain feature is the single-user SNR in dB,
``(10 log10(g P_b / sigma^2) - 50) / 30``, so of O(1).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from sagin.ckm.csi import CSISource
from sagin.env.actions import ActionLayout
from sagin.env.dynamics import SwarmState
from sagin.env.options import EnvOptions
from sagin.phy.link import dominant_left_singular_vectors, effective_channels
from sagin.phy.scenario import Scenario

__all__ = ["Observer", "SlotFeatures", "eve_margins", "gain_ranks"]


def gain_ranks(gains: NDArray[np.float64]) -> NDArray[np.float64]:
    """(U, B) where each UAV's best candidate gain on each BS ranks among the swarm's: the
    fraction of the other UAVs whose gain is lower (ties count half), so 0 is the weakest UAV
    on that BS and 1 the strongest; 0.5 for a swarm of one.

    :param gains: (U, B, N_sh) candidate gains (linear).
    """
    g = gains.max(axis=-1)  # (U, B)
    u = g.shape[0]
    if u == 1:
        return np.full_like(g, 0.5)
    lower = (g[None, :, :] < g[:, None, :]).sum(axis=1)  # (U, B): others below u
    ties = (g[None, :, :] == g[:, None, :]).sum(axis=1) - 1
    return (lower + 0.5 * ties) / (u - 1)


def eve_margins(
    csi: CSISource, positions_m: NDArray[np.float64], ma_positions_m: NDArray[np.float64]
) -> NDArray[np.float64]:
    """(n, G) single-user secrecy margin on each GBS link at each position [bit/s/Hz].

    ``log2(1 + P_G G / sigma^2) - max_e log2(1 + P_G |g_e w|^2 / sigma_e^2)``: the UAV's
    rate if the GBS served it alone with the matched beam ``w`` of its static channel (fast
    fading set to 1; gain ``G = sigma_max^2``), minus the strongest Eve's rate on that beam
    from the known Eve channels (their static parts). Negative where an Eve would hear the
    beam better than the UAV. From the CSI source's paths (the map under the CKM): no
    acquisition. ``G`` is the number of eavesdropped links (1 in the paper: the GBS).

    :param positions_m: (n, 2) positions [m]. :param ma_positions_m: (n, M, 2) MA
        configurations [m].
    """
    sc = csi.scenario
    n = len(positions_m)
    paths = sc.config.channel.num_paths
    out = np.empty((n, len(sc.eavesdropped)))
    for g, b in enumerate(sc.eavesdropped):
        h = csi.a2g_factors(b, positions_m, ma_positions_m, np.ones((1, n, paths)))
        h_eff = effective_channels(h, dominant_left_singular_vectors(h))[0]  # (n, K)
        gain = np.sum(np.abs(h_eff) ** 2, axis=-1)  # sigma_max^2
        p = float(sc.tx_power_w[b])
        g_e = np.stack(  # (E, K): each Eve's static channel
            [csi.eve_channel(np.ones((1, paths)), b, e)[0] for e in range(sc.num_eves)]
        )
        leak = np.abs(np.conj(h_eff) @ g_e.T) ** 2 / np.maximum(gain, 1e-300)[:, None]
        eve_rate = np.max(np.log2(1.0 + p * leak / sc.eve_noises_w), axis=1)  # strongest
        out[:, g] = np.log2(1.0 + p * gain / sc.uav_noise_w) - eve_rate
    return out


class SlotFeatures(NamedTuple):
    """What one slot's observation reads from the CSI source, besides the swarm's state."""

    gains: NDArray[np.float64]
    """(U, B, N_sh) candidate gains at the current positions (linear)."""
    lookahead: NDArray[np.float64] | None
    """(U, K_dir, B, N_sh) candidate gains at each heading's next position (``lookahead``)."""
    eve: NDArray[np.float64] | None
    """(U, G [+ G K_dir]) Eve margins [bit/s/Hz] (``eve_feature``)."""


class Observer:
    """The observation space of one environment and the observations of its slots.

    :param scenario: the scenario (its sizes and powers; a mission's goals come with each
        :meth:`observe`, as a mission may draw its own).
    :param options: the observation options (``lookahead``, ``eve_feature``, ``rank_feature``,
        ``num_neighbors``, ``ma_mode``).
    :param layout: the action layout (headings, shifts, antennas).
    :param area_lo: (2,) lower corner of the area [m]. :param area_hi: (2,) upper corner [m].
    :param step_m: one slot's flight [m].
    """

    def __init__(
        self,
        scenario: Scenario,
        options: EnvOptions,
        layout: ActionLayout,
        area_lo: NDArray[np.float64],
        area_hi: NDArray[np.float64],
        step_m: float,
    ) -> None:
        sc, opt = scenario, options
        self.options, self.layout = opt, layout
        self.area_lo, self.area_hi, self.step_m = area_lo, area_hi, step_m
        self.num_agents = sc.num_uavs
        self.num_bs = sc.num_bs
        self.num_slots = sc.config.mission.num_slots
        self.num_shifts = len(sc.ma_shifts_m)
        self.capacity = sc.capacity
        self.range_m = sc.config.uav.communication_range_m
        self.ma_half_width_m = sc.ma_region_half_width_m
        self.snr_scale = sc.tx_power_w / sc.uav_noise_w  # (B,)
        ma_dim = layout.num_shifts if opt.ma_mode == "shift" else 2 * layout.num_antennas
        self.state_dim = 2 + 2 + 2 + (sc.num_bs + 1) + sc.num_bs * self.num_shifts + ma_dim
        """Length of ``x_u``."""
        self.lookahead_dim = (
            layout.num_headings * sc.num_bs * self.num_shifts if opt.lookahead else 0
        )
        self.eve_dim = (
            (1 + (layout.num_headings if opt.lookahead else 0)) * len(sc.eavesdropped)
            if opt.eve_feature
            else 0
        )
        self.rank_dim = sc.num_bs if opt.rank_feature else 0
        d_local = (
            self.state_dim
            + self.lookahead_dim
            + self.eve_dim
            + self.rank_dim
            + 3 * opt.num_neighbors
            + sc.num_bs
        )
        d_global = self.num_agents * self.state_dim + sc.num_bs
        self.space = spaces.Dict(
            {
                "local": spaces.Box(-np.inf, np.inf, (d_local,), np.float32),
                "global": spaces.Box(-np.inf, np.inf, (d_global,), np.float32),
            }
        )
        """The observation space, built once."""

    def link_feature_columns(self) -> NDArray[np.int64]:
        """(B, F) columns of ``local`` that describe BS ``b``: whether ``b`` is the UAV's
        current link, its candidate gain features of every rigid-body shift, with
        ``lookahead`` those at every heading's next position (heading-major), with
        ``rank_feature`` its rank, and its load
        (:meth:`~sagin.env.swarm.SwarmEnv.link_feature_columns`)."""
        nb, ns, nk = self.num_bs, self.num_shifts, self.layout.num_headings
        link0 = 2 + 2 + 2  # position, goal, slack, remaining slots
        gains0 = link0 + nb + 1
        d_local = int(self.space["local"].shape[0])  # type: ignore[index]
        rows = []
        for b in range(nb):
            cols = [link0 + 1 + b] + [gains0 + b * ns + s for s in range(ns)]
            if self.options.lookahead:
                la0 = self.state_dim
                cols += [la0 + (k * nb + b) * ns + s for k in range(nk) for s in range(ns)]
            if self.options.rank_feature:
                cols.append(self.state_dim + self.lookahead_dim + self.eve_dim + b)
            cols.append(d_local - nb + b)
            rows.append(cols)
        return np.asarray(rows, np.int64)

    def gain_features(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Candidate gains (U, ..., B, S) as single-user SNRs in dB, scaled to O(1)."""
        snr = gains * self.snr_scale[:, None]
        return (10 * np.log10(np.maximum(snr, 1e-30)) - 50.0) / 30.0

    def state_features(
        self, s: SwarmState, goals_m: NDArray[np.float64], gains: NDArray[np.float64]
    ) -> NDArray[np.float32]:
        """(U, D_state) ``x_u`` of eq. uav_state_feature, normalized to O(1)."""
        u = self.num_agents
        span = self.area_hi - self.area_lo
        remaining = self.num_slots - s.slot
        reach = max(remaining * self.step_m, self.step_m)
        pos = (s.positions_m - self.area_lo) / span
        goal = (goals_m - self.area_lo) / span
        slack = (reach - np.linalg.norm(goals_m - s.positions_m, axis=-1)) / reach
        link = np.zeros((u, self.num_bs + 1))
        link[np.arange(u), s.links + 1] = 1.0
        feats = self.gain_features(gains).reshape(u, -1)
        if self.options.ma_mode == "shift":
            ma = np.zeros((u, self.layout.num_shifts))
            ma[np.arange(u), s.ma_index[:, 0]] = 1.0
        else:
            ma = (s.ma_positions_m / self.ma_half_width_m).reshape(u, -1)
        rem = np.full((u, 1), remaining / self.num_slots)
        x = np.concatenate([pos, goal, slack[:, None], rem, link, feats, ma], axis=1)
        return x.astype(np.float32)

    def neighbours(
        self, positions_m: NDArray[np.float64], active: NDArray[np.bool_] | None = None
    ) -> NDArray[np.float32]:
        """(U, 3 K_nb) the nearest UAVs within range: relative position over the range and a
        present flag, nearest first, zero-padded; a UAV on the ground (``active`` False, a
        changing swarm) is nobody's neighbour."""
        k = self.options.num_neighbors
        u = self.num_agents
        out = np.zeros((u, k, 3), np.float32)
        if k == 0 or u == 1:
            return out.reshape(u, -1)
        rng_m = self.range_m
        rel = positions_m[None] - positions_m[:, None]  # (U, U, 2): j relative to i
        d = np.linalg.norm(rel, axis=-1)
        np.fill_diagonal(d, np.inf)
        if active is not None:
            d[:, ~active] = np.inf
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        dd = np.take_along_axis(d, order, 1)
        rr = rel[np.arange(u)[:, None], order] / rng_m
        present = dd <= rng_m
        n = min(k, u - 1)
        out[:, :n, :2] = np.where(present[..., None], rr, 0.0)[:, :n]
        out[:, :n, 2] = present[:, :n]
        return out.reshape(u, -1)

    def observe(
        self, s: SwarmState, goals_m: NDArray[np.float64], f: SlotFeatures
    ) -> dict[str, NDArray[np.float32]]:
        """``{"local": (U, D_local), "global": (U, D_global)}`` float32 of one slot.

        :raises FloatingPointError: a non-finite entry, naming the slot, the UAV and the entry.
        """
        u = self.num_agents
        x = self.state_features(s, goals_m, f.gains)
        load = (s.load / self.capacity).astype(np.float32)
        parts: list[NDArray[np.floating[Any]]] = [x]
        if self.options.lookahead:
            assert f.lookahead is not None
            parts.append(self.gain_features(f.lookahead).reshape(u, -1))
        if self.options.eve_feature:
            assert f.eve is not None
            parts.append(f.eve / 10.0)  # bit/s/Hz, to O(1)
        if self.options.rank_feature:
            if s.active is None:
                parts.append(gain_ranks(f.gains))
            else:  # ranks among the UAVs in the air
                ranks = np.zeros((u, self.num_bs))
                ranks[s.active] = gain_ranks(f.gains[s.active])
                parts.append(ranks)
        parts += [
            self.neighbours(s.positions_m, s.active),
            np.broadcast_to(load, (u, load.size)),
        ]
        local = np.concatenate(parts, 1, dtype=np.float32)
        if not np.all(np.isfinite(local)):
            bad_u, d = np.argwhere(~np.isfinite(local))[0]
            raise FloatingPointError(
                f"slot {s.slot}: UAV {bad_u}'s observation entry {d} is {local[bad_u, d]!r}"
            )
        if s.active is not None:
            # A UAV on the ground observes nothing and is absent from the global state: zeros
            # (its samples are inactive, policies.mappo.active_samples).
            local[~s.active] = 0.0
            x = x.copy()
            x[~s.active] = 0.0
        glob = np.concatenate([x.ravel(), load])
        return {"local": local, "global": np.broadcast_to(glob, (u, glob.size)).copy()}
