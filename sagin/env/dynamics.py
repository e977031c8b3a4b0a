"""The swarm's dynamics: one slot's masks, and its plan from the sampled actions (Sec. IV-B3).

:class:`Dynamics` is the world part of :class:`~sagin.env.swarm.SwarmEnv`: from a
:class:`SwarmState` it derives the slot's :class:`SlotMasks` (per-UAV rules of
:mod:`sagin.env.actions`, and with ``mission.collision_check: segment`` the future paths of
:mod:`sagin.env.resolver`), and from checked actions the :class:`SlotPlan` the slot executes:

actions (U, len(nvec))
  -> kinematics: proposed moves (the goal direction where the heading is forced, the goal in
     the last slot)
  -> joint collision resolution -> positions (U, 2) and distance flown
  -> MA configuration (rigid-body shift, or grid points with the spacing resolved)
  -> the CSI source's candidate gains at the new positions (the slot's acquisition)
  -> capacity resolution of the link requests by the chosen configuration's gain -> links

It holds no mission state (the environment does) and draws no randomness.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.ckm.csi import CSISource, MissionWorld
from sagin.config import ConfigError
from sagin.env import actions as act
from sagin.env import resolver as rs
from sagin.env.options import EnvOptions
from sagin.phy.link import visible_links
from sagin.phy.scenario import GBS, Scenario

__all__ = ["Dynamics", "SlotMasks", "SlotPlan", "SwarmState"]


class SwarmState(NamedTuple):
    """The swarm at a slot instant: what the masks and the plan of the next slot start from."""

    slot: int
    """Slot index ``n`` (0 at the start, ``N`` at the end of the mission)."""
    positions_m: NDArray[np.float64]
    """(U, 2) positions [m]."""
    links: NDArray[np.int64]
    """(U,) serving BS of the last slot, -1 for unserved."""
    load: NDArray[np.int64]
    """(B,) UAVs each BS served in the last slot."""
    ma_index: NDArray[np.int64]
    """(U, 1) shift index or (U, M) grid indices of the MA configuration."""
    ma_positions_m: NDArray[np.float64]
    """(U, M, 2) MA positions [m]."""
    active: NDArray[np.bool_] | None = None
    """(U,) the UAVs that act in the slot that starts here; None: all of them (a changing
    swarm, :mod:`sagin.env.roster`). One that does not act stays where it is, takes no BS
    slot, keeps its MA configuration and is left out of the collision checks."""


class SlotMasks(NamedTuple):
    """What one slot allows, derived from its :class:`SwarmState` (:meth:`Dynamics.masks`)."""

    masks: NDArray[np.bool_]
    """(U, sum(nvec)) flattened action masks (eqs. mask_dir, mask_link, mask_ma)."""
    link_mask: NDArray[np.bool_]
    """(U, B) link masks before the NoLink restriction: what the capacity resolver may use."""
    heading_fallback: NDArray[np.bool_]
    """(U,) UAVs whose only allowed heading stands for the exact goal direction."""
    segment: rs.SegmentPaths | None
    """The slot's future paths when ``mission.collision_check`` is ``segment``."""
    active: NDArray[np.bool_] | None = None
    """(U,) :attr:`SwarmState.active` of the slot: the rows of :attr:`masks` of a UAV that
    does not act allow nothing (an inactive sample, :func:`policies.mappo.active_samples`),
    and its action is not executed."""


class SlotPlan(NamedTuple):
    """What one slot executes after the masks and the joint resolver
    (:meth:`~sagin.env.swarm.SwarmEnv.preview`)."""

    positions_m: NDArray[np.float64]
    """(U, 2) positions at the next slot instant [m]."""
    flown_m: NDArray[np.float64]
    """(U,) distance flown in the slot [m]."""
    links: NDArray[np.int64]
    """(U,) serving BS, -1 for unserved."""
    ma_index: NDArray[np.int64]
    """(U, 1) shift index or (U, M) grid indices of the MA configuration."""
    ma_positions_m: NDArray[np.float64]
    """(U, M, 2) MA positions [m]."""
    overrides: rs.Overrides
    """What the resolver changed."""
    features: NDArray[np.float64] | None
    """(U, B, N_sh) candidate gains at the new positions (None when not needed)."""
    config_gains: NDArray[np.float64]
    """(U, B) channel gain of each UAV's executed MA configuration on every BS (linear)."""


class Dynamics:
    """Masks and plans of the slots of one environment.

    :param world: the mission's world (its starts, goals and Eves may change per mission).
    :param options: the variant (trajectory, MA and link ablations, MA mode, invalid actions).
    :param csi: the source of the candidate gains the plan acquires at the new positions.
    :raises ConfigError: straight trajectories with an edge margin under one step.
    """

    def __init__(self, world: MissionWorld, options: EnvOptions, csi: CSISource) -> None:
        self.world, self.options, self.csi = world, options, csi
        sc = world.scenario
        s_cfg = sc.config
        self.num_agents = sc.num_uavs
        self.num_slots = s_cfg.mission.num_slots
        self.step_m = s_cfg.uav.speed_mps * s_cfg.mission.slot_s
        """One slot's flight at the cruise speed, ``s = v delta_D`` [m]."""
        if options.trajectory == "straight" and s_cfg.uav.edge_margin_m < self.step_m:
            raise ConfigError(
                f"scenario.uav.edge_margin_m: straight trajectories overshoot the goal by up to "
                f"v*delta_D = {self.step_m} m, more than the margin {s_cfg.uav.edge_margin_m} m"
            )
        a = s_cfg.area
        self.area_lo = np.array([a.x_min_m, a.y_min_m])
        self.area_hi = np.array([a.x_max_m, a.y_max_m])
        self.directions = act.heading_vectors(s_cfg.mission.num_headings)
        self.layout = act.ActionLayout(
            num_headings=s_cfg.mission.num_headings,
            num_links=sc.num_bs,
            ma_mode=options.ma_mode,
            num_shifts=len(sc.ma_shifts_m),
            num_grid_points=len(sc.ma_grid_m),
            num_antennas=sc.config.ma.num_antennas,
        )
        half = sc.ma_region_half_width_m + act.TOL_M
        shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
        self._shift_ok = np.all(np.abs(shifted) <= half, axis=(1, 2))  # eq. mask_ma
        self._grid_ok = np.all(np.abs(sc.ma_grid_m) <= half, axis=1)
        self.nominal_shift = int(np.argmin(np.linalg.norm(sc.ma_shifts_m, axis=1)))
        """Index of the rigid-body shift closest to zero: the array at its nominal place."""
        self.nominal_grid = np.argmin(
            np.linalg.norm(sc.ma_grid_m[None] - sc.ma_nominal_m[:, None], axis=-1), axis=1
        )
        """(M,) grid point nearest each antenna's nominal position."""
        self.probe_configs = shifted
        """(S, M, 2) the candidate MA configurations of the gain features [m]."""
        self.slack_reserve_m = act.slack_reserve_m(s_cfg.uav.min_separation_m)
        """Slack the heading masks keep for the collision resolver [m]."""
        self.set_lines(sc.starts_m, sc.goals_m)

    @property
    def scenario(self) -> Scenario:
        """The current mission's scenario."""
        return self.world.scenario

    def set_lines(self, starts_m: NDArray[np.float64], goals_m: NDArray[np.float64]) -> None:
        """Use the start-goal lines of ``starts_m`` and ``goals_m`` (U, 2): the direction of the
        forced move on the goal itself, where the goal direction is undefined."""
        line = goals_m - starts_m
        norm = np.linalg.norm(line, axis=1, keepdims=True)
        self.line_dirs = np.where(norm > 0, line / np.maximum(norm, 1e-300), [1.0, 0.0])

    def initial_ma(self) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """``(ma_index, ma_positions_m)`` of the swarm at the start: every array nominal."""
        sc, u = self.scenario, self.num_agents
        if self.options.ma_mode == "shift":
            ma_index = np.full((u, 1), self.nominal_shift, np.int64)
        else:
            ma_index = np.broadcast_to(self.nominal_grid, (u, self.layout.num_antennas)).copy()
        return ma_index, np.broadcast_to(sc.ma_nominal_m, (u, *sc.ma_nominal_m.shape)).copy()

    def visible_links(self, positions: NDArray[np.float64], slot: int) -> NDArray[np.bool_]:
        """(U, B) bool: which BSs UAVs at ``positions`` (U, 2) [m] can be served by at ``slot``
        (:func:`sagin.phy.link.visible_links` at this scenario's minimum elevation)."""
        sc = self.scenario
        return visible_links(sc, positions, slot, sc.config.leo.min_elevation_deg)

    # ------------------------------------------------------------------ masks

    def masks(self, s: SwarmState) -> SlotMasks:
        """The masks of the slot that starts at ``s`` (eqs. mask_dir, mask_link, mask_ma)."""
        sc, opt = self.scenario, self.options
        h_mask, fallback, segment = self._heading_masks(s)
        link_mask = act.link_masks(
            s.links, s.load, sc.capacity, self.visible_links(s.positions_m, s.slot)
        )
        l_mask = link_mask.copy()
        if opt.link == "gbs":
            l_mask[:] = False
            l_mask[:, GBS] = True
        u = self.num_agents
        if opt.ma_mode == "shift":
            m_mask = np.broadcast_to(self._shift_ok, (u, self.layout.num_shifts))
            if opt.ma == "fixed":
                m_mask = np.zeros_like(m_mask)
                m_mask[:, self.nominal_shift] = True
            parts = [h_mask, l_mask, m_mask]
        else:
            g = np.broadcast_to(self._grid_ok, (u, self.layout.num_grid_points))
            parts = [h_mask, l_mask]
            for m in range(self.layout.num_antennas):
                gm = g.copy()
                if opt.ma == "fixed":
                    gm[:] = False
                    gm[:, self.nominal_grid[m]] = True
                parts.append(gm)
        masks = np.concatenate(parts, axis=1)
        if s.active is not None:
            masks[~s.active] = False
            link_mask[~s.active] = False
        return SlotMasks(masks, link_mask, fallback, segment, s.active)

    def _heading_masks(
        self, s: SwarmState
    ) -> tuple[NDArray[np.bool_], NDArray[np.bool_], rs.SegmentPaths | None]:
        """``(mask (U, K), fallback (U,), segment paths)`` of the heading dimension."""
        sc = self.scenario
        h_mask, fallback = act.heading_masks(
            s.positions_m,
            sc.goals_m,
            s.slot,
            self.num_slots,
            self.step_m,
            self.area_lo,
            self.area_hi,
            self.directions,
            self.slack_reserve_m,
        )
        segment = None
        if sc.config.mission.collision_check == "segment":
            segment = rs.segment_paths(
                s.positions_m,
                sc.goals_m,
                self.line_dirs,
                s.slot,
                self.num_slots,
                self.step_m,
                self.directions,
            )
            if self.options.trajectory == "learned":
                h_mask, fallback = rs.segment_safe_heading_masks(
                    h_mask,
                    fallback,
                    segment,
                    sc.goals_m,
                    s.positions_m,
                    self.directions,
                    sc.config.uav.min_separation_m,
                )
        if self.options.trajectory == "straight":
            h_mask = np.zeros_like(h_mask)
            h_mask[:, 0] = True  # the heading is ignored: one valid placeholder
        return h_mask, fallback, segment

    def check_masked(
        self, m: SlotMasks, a: NDArray[np.int64], slot: int
    ) -> tuple[NDArray[np.int64], int]:
        """Refuse (or resolve) sub-actions the masks ``m`` forbid; ``(actions, replaced)``.

        Resolution takes the allowed value nearest to the requested one: by angle for the
        heading, by index for the other dimensions.

        :raises InvalidActionError: a masked-out sub-action with ``invalid_action="raise"``.
        """
        offsets = self.layout.offsets
        allowed = m.masks[np.arange(len(a))[:, None], offsets[None] + a]
        if m.active is not None:
            allowed |= ~m.active[:, None]  # not executed: any value will do
        if np.all(allowed):
            return a, 0
        if self.options.invalid_action == "raise":
            u, d = np.argwhere(~allowed)[0]
            raise act.InvalidActionError(
                f"UAV {u}: action[{d}] = {a[u, d]} is masked out in slot {slot}"
            )
        a = a.copy()
        bad = np.argwhere(~allowed)
        for u, d in bad:
            n = self.layout.nvec[d]
            ok = np.flatnonzero(m.masks[u, offsets[d] : offsets[d] + n])
            gap = np.abs(ok - a[u, d])
            if d == 0:  # headings are on a circle
                gap = np.minimum(gap, n - gap)
            a[u, d] = ok[np.argmin(gap)]
        return a, len(bad)

    def _ranked_allowed(self, m: SlotMasks, i: int, chosen: int) -> NDArray[np.int64]:
        """UAV i's allowed heading indices, nearest in angle to its chosen one first."""
        k = self.layout.num_headings
        ok = np.flatnonzero(m.masks[i, :k])
        gap = np.minimum((ok - chosen) % k, (chosen - ok) % k)
        return ok[np.argsort(gap, kind="stable")]

    # ------------------------------------------------------------------ kinematics

    def proposed(
        self, s: SwarmState, m: SlotMasks, headings: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """``(positions (U, 2), forced (U,))`` after the move with heading indices
        ``headings`` (U,), before the collision resolver: the goal direction where the heading
        is forced (fallback, NoTra), the goal itself in the last slot."""
        sc = self.scenario
        # On the goal the goal direction is undefined: keep the constant speed along the
        # start-goal line (away and back; the edge margin covers one step, checked for NoTra).
        goal_dir = act.goal_directions(s.positions_m, sc.goals_m, self.line_dirs)
        if self.options.trajectory == "straight":
            dirs = goal_dir
            forced = np.ones(self.num_agents, bool)
        else:
            dirs = self.directions[headings]
            forced = m.heading_fallback.copy()
            dirs = np.where(forced[:, None], goal_dir, dirs)
        if s.slot + 1 >= self.num_slots:  # the last move lands on the goal
            nxt = sc.goals_m.copy()
        else:
            nxt = s.positions_m + self.step_m * dirs
        if s.active is not None:  # on the ground: no move
            nxt[~s.active] = s.positions_m[~s.active]
            forced = forced & s.active
        return nxt, forced

    def lookahead_positions(self, s: SwarmState, m: SlotMasks) -> NDArray[np.float64]:
        """(U, K_dir, 2) position each heading leads to (before the collision resolver) [m]."""
        u = self.num_agents
        per_heading = [
            self.proposed(s, m, np.full(u, h, np.int64))[0] for h in range(self.layout.num_headings)
        ]
        return np.stack(per_heading, axis=1)

    # ------------------------------------------------------------------ the plan

    def plan(self, s: SwarmState, m: SlotMasks, a: NDArray[np.int64], acquire: bool) -> SlotPlan:
        """Resolve checked actions ``a`` into the next slot's executed decisions.

        :param acquire: count the features at the new positions as the slot's CSI acquisition
            (:meth:`~sagin.env.swarm.SwarmEnv.step`), else read them without counting
            (:meth:`~sagin.env.swarm.SwarmEnv.preview`).
        """
        nxt, moved, heading_overrides = self._trajectory(s, m, a)
        flown = np.linalg.norm(nxt - s.positions_m, axis=-1)
        ma_index, ma_pos, ma_moved = self._ma_configuration(s, a)
        if s.active is not None:  # a UAV on the ground keeps its array as it was
            ma_index[~s.active] = s.ma_index[~s.active]
            ma_pos[~s.active] = s.ma_positions_m[~s.active]
        feats_next, chosen_gain, links, link_changed = self._links(
            s, m, a, nxt, ma_index, ma_pos, acquire
        )
        overrides = rs.Overrides(
            heading_overrides,
            int(moved.sum()),
            int(link_changed.sum()),
            int(np.sum(links < 0)) - (0 if s.active is None else int(np.sum(~s.active))),
            ma_moved,
            0,
        )
        return SlotPlan(nxt, flown, links, ma_index, ma_pos, overrides, feats_next, chosen_gain)

    def _trajectory(
        self, s: SwarmState, m: SlotMasks, a: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_], int]:
        """Masked heading -> proposed move -> joint collision resolution:
        ``(next positions (U, 2), moved by the resolver (U,), heading overrides)``."""
        sc, opt = self.scenario, self.options
        n_next = s.slot + 1
        proposed, forced = self.proposed(s, m, a[:, 0])
        d_min = sc.config.uav.min_separation_m
        if m.segment is not None:
            nxt, moved = self._segment_trajectory(s, m, a, proposed, forced)
        else:
            allowed_dirs = None
            if opt.trajectory == "learned" and n_next < self.num_slots:
                chosen = a[:, 0]

                def allowed_dirs(i: int) -> NDArray[np.float64]:
                    return self.directions[self._ranked_allowed(m, i, int(chosen[i]))]

            nxt, moved = self._resolve_collisions(s, proposed, d_min, allowed_dirs)
        heading_overrides = int(np.sum((forced & (opt.trajectory == "learned")) | moved))
        return nxt, moved, heading_overrides

    def _resolve_collisions(
        self,
        s: SwarmState,
        proposed: NDArray[np.float64],
        d_min: float,
        allowed_dirs: Callable[[int], NDArray[np.float64]] | None,
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """:func:`~sagin.env.resolver.resolve_collisions` among the UAVs that act (the others
        are on the ground, where they neither move nor keep ``d_min``)."""
        sc = self.scenario
        idx = None if s.active is None else np.flatnonzero(s.active)
        dirs = allowed_dirs
        if idx is not None and allowed_dirs is not None:
            full_dirs, flying = allowed_dirs, idx

            def dirs(i: int) -> NDArray[np.float64]:
                return full_dirs(int(flying[i]))

        def part(x: NDArray[np.float64]) -> NDArray[np.float64]:
            return x if idx is None else x[idx]

        nxt, moved = rs.resolve_collisions(
            part(s.positions_m),
            part(proposed),
            part(sc.goals_m),
            s.slot,
            self.num_slots,
            self.step_m,
            d_min,
            self.area_lo,
            self.area_hi,
            dirs,
        )
        if idx is None:
            return nxt, moved
        full, full_moved = proposed.copy(), np.zeros(self.num_agents, bool)
        full[idx], full_moved[idx] = nxt, moved
        return full, full_moved

    def _segment_trajectory(
        self,
        s: SwarmState,
        m: SlotMasks,
        a: NDArray[np.int64],
        proposed: NDArray[np.float64],
        forced: NDArray[np.bool_],
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        """:func:`~sagin.env.resolver.resolve_segment_collisions` of the proposed moves."""
        sc, opt = self.scenario, self.options
        seg = m.segment
        assert seg is not None
        n_next = s.slot + 1
        agents = np.arange(self.num_agents)
        hard = forced | (opt.trajectory != "learned") | (n_next >= self.num_slots)
        requested = np.where(
            hard[:, None, None], seg.plans, seg.headings[agents, np.where(hard, 0, a[:, 0])]
        )
        reach = (self.num_slots - n_next) * self.step_m
        slack = reach - np.linalg.norm(proposed - sc.goals_m, axis=-1)
        alternatives = None
        if opt.trajectory == "learned":

            def alternatives(i: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
                ks = self._ranked_allowed(m, i, int(a[i, 0]))
                return seg.headings[i, ks, 1], seg.headings[i, ks]

        return rs.resolve_segment_collisions(
            proposed,
            hard,
            requested,
            seg.plans,
            slack,
            sc.config.uav.min_separation_m,
            alternatives,
        )

    def _ma_configuration(
        self, s: SwarmState, a: NDArray[np.int64]
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], int]:
        """``(ma_index, ma_positions_m (U, M, 2), antennas moved)`` of the next slot."""
        sc, opt = self.scenario, self.options
        if opt.ma == "fixed":
            ma_pos = np.broadcast_to(sc.ma_nominal_m, s.ma_positions_m.shape).copy()
            return s.ma_index.copy(), ma_pos, 0
        if opt.ma_mode == "shift":
            ma_index = a[:, 2:3].copy()
            return ma_index, sc.ma_nominal_m[None] + sc.ma_shifts_m[ma_index[:, 0]][:, None, :], 0
        ma_index, ma_moved = rs.resolve_ma_spacing(a[:, 2:], sc.ma_grid_m, sc.ma_min_spacing_m)
        return ma_index, sc.ma_grid_m[ma_index], ma_moved

    def _links(
        self,
        s: SwarmState,
        m: SlotMasks,
        a: NDArray[np.int64],
        nxt: NDArray[np.float64],
        ma_index: NDArray[np.int64],
        ma_pos: NDArray[np.float64],
        acquire: bool,
    ) -> tuple[
        NDArray[np.float64] | None, NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]
    ]:
        """Link requests -> capacity resolution, by the chosen configuration's channel gain:
        ``(features at the new positions or None, config gains (U, B), links, changed)``."""
        sc, opt = self.scenario, self.options
        n_next = s.slot + 1
        feats_next = None
        if acquire or opt.ma_mode == "shift":
            # The observation's features at the new position: the slot's CSI acquisition.
            # In a changing swarm the environment counts the UAVs in the air at the new
            # slot instant itself (SwarmEnv.step): it knows who takes off and who lands.
            counted: list[int] | None = None if s.active is None else []
            feats_next = self.csi.candidate_gains(
                nxt, n_next, self.probe_configs, agents=counted if acquire else []
            )  # (U, B, S)
        chosen_gain = self.config_gains(nxt, n_next, ma_index, ma_pos, feats_next)
        visible = self.visible_links(nxt, n_next)
        requested = np.full(self.num_agents, GBS, np.int64) if opt.link == "gbs" else a[:, 1]
        if s.active is not None:  # a UAV on the ground asks for no link
            requested = np.where(s.active, requested, -1)
        links, link_changed = rs.resolve_capacity(
            requested,
            s.links,
            chosen_gain,
            sc.capacity,
            m.link_mask & visible,
            reassign=opt.link == "learned",
        )
        return feats_next, chosen_gain, links, link_changed

    def config_gains(
        self,
        positions: NDArray[np.float64],
        slot: int,
        ma_index: NDArray[np.int64],
        ma_pos: NDArray[np.float64],
        feats: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        """(U, B) gain of each UAV's executed MA configuration on every BS."""
        if self.options.ma_mode == "shift":
            assert feats is not None  # the plan acquires the features whenever ma_mode is "shift"
            return feats[np.arange(self.num_agents), :, ma_index[:, 0]]
        return self.csi.candidate_gains(positions, slot, ma_pos[:, None], agents=[])[:, :, 0]

    # ------------------------------------------------------------------ checks

    def check_fallback_paths_clear(self, positions_m: NDArray[np.float64]) -> None:
        """The segment check's invariant at the start: the UAVs' straight start-goal flights
        (their fallback paths) keep ``d_min`` at every time, or no step is guaranteed."""
        sc = self.scenario
        paths = rs.fallback_paths_m(
            positions_m, sc.goals_m, self.line_dirs, 0, self.num_slots, self.step_m
        )
        hit = rs.path_conflicts(paths, paths, sc.config.uav.min_separation_m)
        np.fill_diagonal(hit, False)
        if hit.any():
            i, j = (int(x) for x in np.argwhere(hit)[0])
            raise rs.InfeasibleStepError(
                f"scenario.mission.collision_check=segment: UAVs {i} and {j} come within d_min "
                f"flying straight from their starts to their goals; the layout needs start-goal "
                f"lines that keep d_min at constant speed"
            )

    def constraint_violations(self, s: SwarmState) -> dict[str, int]:
        """Constraint checks on the state ``s``, independent of the resolver (all must be 0)."""
        sc = self.scenario
        p = s.positions_m
        tol = act.TOL_M
        out_of_area = ~np.all((p >= self.area_lo - tol) & (p <= self.area_hi + tol), axis=1)
        flying = np.ones(self.num_agents, bool) if s.active is None else s.active
        pf = p[flying]  # d_min between the UAVs in the air; the goal owed by them
        d = np.linalg.norm(pf[:, None] - pf[None], axis=-1)
        iu = np.triu_indices(len(pf), 1)
        collisions = int(np.sum(d[iu] < sc.config.uav.min_separation_m - tol))
        load = np.bincount(s.links[s.links >= 0], minlength=sc.num_bs)
        ma = s.ma_positions_m
        region = np.any(np.abs(ma) > sc.ma_region_half_width_m + tol, axis=(1, 2))
        dm = np.linalg.norm(ma[:, :, None] - ma[:, None], axis=-1)
        im = np.triu_indices(ma.shape[1], 1)
        spacing = np.sum(dm[:, im[0], im[1]] < sc.ma_min_spacing_m - tol)
        remaining = (self.num_slots - s.slot) * self.step_m
        unreachable = flying & (np.linalg.norm(p - sc.goals_m, axis=-1) > remaining + tol)
        return {
            "boundary": int(out_of_area.sum()),
            "collision": collisions,
            "capacity": int(np.sum(np.maximum(load - sc.capacity, 0))),
            "ma_region": int(region.sum()),
            "ma_spacing": int(spacing),
            "arrival": int(unreachable.sum()),
        }
