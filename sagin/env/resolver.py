"""The joint feasibility resolver: what needs all UAVs of a slot at once (Sec. IV-B3).

The per-UAV masks (:mod:`sagin.env.actions`) cannot see the other UAVs' choices of the same
slot; the resolver handles them after sampling, deterministically:

1. collisions (eq. mobility_collision): UAVs are placed in order of least slack
   ``(N - n - 1) s - ||q^+ - q_fin||`` (ties by index; a UAV that finds no move is moved to the
   front and the pass repeated, so the others dodge it); a UAV whose move comes closer than
   ``d_min`` to an already placed UAV takes the nearest alternative (its other allowed
   headings by angular distance, the exact goal direction,
   then 360 evenly spaced directions), among those that stay in the area and keep the goal
   reachable (using the reserve). With ``mission.collision_check: segment`` the check holds
   on the flown segments too (:func:`resolve_segment_collisions`, on the future paths of
   :func:`segment_paths`);
2. capacity (eq. association_capacity): a BS asked by more UAVs than it can serve keeps its
   incumbents, then the UAVs with the largest channel gain; the others move to their best
   allowed BS with room left, or stay unserved (``-1``) when none has room (always, in the
   NoLink ablation);
3. MA spacing (eq. problem_c7, ``antenna`` mode): an antenna closer than ``d~_min`` to an
   earlier antenna of the same UAV moves to the nearest grid point that respects the spacing.

Every override is counted (:class:`Overrides`) and reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.env.actions import TOL_M, goal_directions, inside_area, nearest_heading

__all__ = [
    "InfeasibleStepError",
    "Overrides",
    "SegmentPaths",
    "closest_approach_m",
    "fallback_paths_m",
    "path_conflicts",
    "resolve_capacity",
    "resolve_collisions",
    "resolve_ma_spacing",
    "resolve_segment_collisions",
    "segment_paths",
    "segment_safe_heading_masks",
]


class InfeasibleStepError(RuntimeError):
    """The resolver found no move that keeps every constraint (not observed in testing)."""


class Overrides(NamedTuple):
    """How many sub-actions the resolver changed in one slot."""

    heading: int
    """Headings replaced (collision, fallback goal direction, landing)."""
    collision: int
    """Of which because of a collision."""
    link: int
    """Link requests moved to another BS or left unserved by capacity."""
    unserved: int
    """UAVs left without a BS."""
    ma_spacing: int
    """Antennas moved to respect the minimum spacing."""
    invalid: int
    """Masked-out sub-actions replaced (``invalid_action="resolve"``)."""


def closest_approach_m(
    a0: NDArray[np.float64],
    a1: NDArray[np.float64],
    b0: NDArray[np.float64],
    b1: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Closest approach of two UAVs flying ``a0 -> a1`` and ``b0 -> b1`` in the same slot [m].

    Both fly their straight segment at constant velocity over the slot, so their offset is
    ``(a0 - b0) + t ((a1 - a0) - (b1 - b0))`` for ``t`` in [0, 1]; its smallest norm is at
    ``t* = clip(-(d0 . dv) / |dv|^2, 0, 1)`` (closed form). Arguments broadcast over leading
    axes, each ``(..., 2)``; returns ``(...)``. The resolver keeps ``d_min`` at the slot
    instants only (eq. mobility_collision, the paper's check); this measures what happens in
    between (MODEL.md).
    """
    d0 = np.asarray(a0) - np.asarray(b0)
    dv = (np.asarray(a1) - np.asarray(a0)) - (np.asarray(b1) - np.asarray(b0))
    d0, dv = np.broadcast_arrays(d0, dv)
    vv = np.sum(dv * dv, axis=-1)
    t = np.where(vv > 0, -np.sum(d0 * dv, axis=-1) / np.where(vv > 0, vv, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(d0 + t[..., None] * dv, axis=-1)


def fallback_paths_m(
    positions_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    line_dirs: NDArray[np.float64],
    slot: int,
    num_slots: int,
    step_m: float,
) -> NDArray[np.float64]:
    """Instants ``slot ... num_slots`` of UAVs flying the forced move in every slot; ``(...,
    num_slots - slot + 1, 2)`` with ``positions_m`` (..., 2) first.

    The forced move (:func:`goal_directions` at full speed, onto the goal in the last slot)
    is what the resolver falls back to and what NoTra flies; it always keeps the goal
    reachable, and the path from any of its instants is the rest of it. That is what makes
    the segment collision check (``mission.collision_check: segment``) always feasible: a
    swarm whose fallback paths are clear of each other can always fly them.
    """
    pos = np.asarray(positions_m, np.float64)
    out = [pos]
    for n in range(slot, num_slots):  # over the slots left (<= N), vectorized over UAVs
        if n + 1 >= num_slots:
            pos = np.broadcast_to(goals_m, pos.shape)
        else:
            pos = pos + step_m * goal_directions(pos, goals_m, line_dirs)
        out.append(pos)
    return np.stack(out, axis=-2)


def path_conflicts(
    paths_m: NDArray[np.float64],
    others_m: NDArray[np.float64],
    min_separation_m: float,
) -> NDArray[np.bool_]:
    """Whether each path of ``paths_m`` (P, T + 1, 2) comes closer than ``d_min`` to each path
    of ``others_m`` (Q, T + 1, 2) at any time; (P, Q) bool.

    Both follow their instants on straight segments at constant velocity
    (:func:`closest_approach_m` in every slot). Only pairs and slots that can conflict are
    solved: pairs whose bounding boxes lie ``d_min`` apart are clear, and in a slot whose
    end-point distances exceed ``d_min`` by half the two segments' lengths (the most the
    distance can dip in between) the pair is clear too.
    """
    p, q = paths_m.shape[0], others_m.shape[0]
    out = np.zeros((p, q), bool)
    if p == 0 or q == 0:
        return out
    lo_a, hi_a = paths_m.min(axis=1), paths_m.max(axis=1)  # (P, 2)
    lo_b, hi_b = others_m.min(axis=1), others_m.max(axis=1)
    near = np.all(
        (lo_a[:, None] <= hi_b[None] + min_separation_m)
        & (lo_b[None] <= hi_a[:, None] + min_separation_m),
        axis=-1,
    )
    ia, ib = np.nonzero(near)
    if ia.size == 0:
        return out
    len_a = np.linalg.norm(np.diff(paths_m, axis=1), axis=-1)  # (P, T) segment lengths
    len_b = np.linalg.norm(np.diff(others_m, axis=1), axis=-1)
    a, b = paths_m[ia], others_m[ib]  # (M, T + 1, 2)
    gap = np.linalg.norm(a - b, axis=-1)  # at the instants
    dip = 0.5 * (len_a[ia] + len_b[ib])
    close = np.minimum(gap[:, :-1], gap[:, 1:]) - dip < min_separation_m - TOL_M  # (M, T)
    out[ia, ib] = gap.min(axis=1) < min_separation_m - TOL_M
    m, s = np.nonzero(close & ~out[ia, ib][:, None])
    if m.size:
        d = closest_approach_m(a[m, s], a[m, s + 1], b[m, s], b[m, s + 1])
        hit = np.zeros(ia.size, bool)
        np.logical_or.at(hit, m, d < min_separation_m - TOL_M)
        out[ia, ib] |= hit
    return out


class SegmentPaths(NamedTuple):
    """The future paths a slot's segment check works with (``mission.collision_check:
    segment``), instants ``n ... N`` of each."""

    plans: NDArray[np.float64]
    """(U, T + 1, 2) each UAV's fallback path from where it is (:func:`fallback_paths_m`)."""
    headings: NDArray[np.float64]
    """(U, K, T + 1, 2) each UAV's move with heading ``k`` followed by its fallback path."""


def segment_paths(
    positions_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    line_dirs: NDArray[np.float64],
    slot: int,
    num_slots: int,
    step_m: float,
    directions: NDArray[np.float64],
) -> SegmentPaths:
    """:class:`SegmentPaths` of the move from slot ``slot`` (one pass of the recurrence)."""
    u, k = positions_m.shape[0], directions.shape[0]
    last = slot + 1 >= num_slots
    if last:
        firsts = np.broadcast_to(goals_m[:, None], (u, k + 1, 2))
    else:
        forced = positions_m + step_m * goal_directions(positions_m, goals_m, line_dirs)
        moved = positions_m[:, None, :] + step_m * directions[None]  # (U, K, 2)
        firsts = np.concatenate([forced[:, None], moved], axis=1)  # (U, 1 + K, 2)
    tails = fallback_paths_m(firsts, goals_m[:, None], line_dirs[:, None], slot + 1, num_slots,
                             step_m)  # fmt: skip
    paths = np.concatenate(
        [np.broadcast_to(positions_m[:, None, None], (u, k + 1, 1, 2)), tails], axis=2
    )
    return SegmentPaths(paths[:, 0], paths[:, 1:])


def segment_safe_heading_masks(
    mask: NDArray[np.bool_],
    fallback: NDArray[np.bool_],
    paths: SegmentPaths,
    goals_m: NDArray[np.float64],
    positions_m: NDArray[np.float64],
    directions: NDArray[np.float64],
    min_separation_m: float,
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """:func:`~sagin.env.actions.heading_masks` that also keep the swarm able to fly clear of itself
    (``mission.collision_check: segment``).

    Heading ``k`` stays allowed for UAV ``i`` iff its move followed by its fallback path
    (``paths.headings[i, k]``) comes nowhere closer than ``d_min`` to any other UAV's fallback
    path from where it is now (``paths.plans``), at any time, between instants included. A
    UAV left with no heading falls back to the forced move, which is clear as long as the
    fallback paths are (the invariant :func:`resolve_segment_collisions` keeps). Returns
    ``(mask, fallback)``.
    """
    mask, fallback = mask.copy(), fallback.copy()
    free = np.flatnonzero(~fallback)
    if paths.plans.shape[1] <= 2 or free.size == 0:  # the last move lands on the goals
        return mask, fallback
    u, k = mask.shape
    cand = paths.headings[free].reshape(free.size * k, *paths.plans.shape[1:])
    hit = path_conflicts(cand, paths.plans, min_separation_m).reshape(free.size, k, u)
    hit[np.arange(free.size), :, free] = False  # not against its own path
    mask[free] &= ~hit.any(axis=2)
    stuck = free[~mask[free].any(axis=1)]
    if stuck.size:
        nearest = nearest_heading(directions, goals_m[stuck] - positions_m[stuck])
        mask[stuck, nearest] = True
        fallback[stuck] = True
    return mask, fallback


def resolve_segment_collisions(
    proposed_m: NDArray[np.float64],
    forced: NDArray[np.bool_],
    requested: NDArray[np.float64],
    plans: NDArray[np.float64],
    slack_m: NDArray[np.float64],
    min_separation_m: float,
    alternatives: Callable[[int], tuple[NDArray[np.float64], NDArray[np.float64]]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Joint collision resolution on the flown segments (``mission.collision_check:
    segment``): no two UAVs come closer than ``d_min`` at any time, not only at the instants.

    Invariant: the fallback paths of all UAVs (:func:`fallback_paths_m`) are clear of each
    other. A UAV's move is accepted when its move followed by its fallback path is clear of
    every other UAV's future path: the executed one of a UAV placed before it (least slack
    first), the fallback path of the others (the masks of :func:`segment_safe_heading_masks`
    checked that already). A conflicting UAV takes its next allowed heading that is clear,
    else its forced move, which is always clear: so the step is always feasible and the
    invariant holds at the next slot.

    :param proposed_m: (U, 2) positions after each UAV's own (masked) move.
    :param forced: (U,) UAVs whose proposed move is their forced move (fallback, NoTra).
    :param requested: (U, T + 1, 2) each UAV's proposed move followed by its fallback path.
    :param plans: (U, T + 1, 2) each UAV's fallback path (:class:`SegmentPaths`).
    :param slack_m: (U,) the placing order's key (least first, ties by index).
    :param alternatives: ``alternatives(i)`` gives UAV i's other allowed moves, nearest to its
        chosen one first: ``(positions (k, 2), paths (k, T + 1, 2))``; called only for UAVs in
        a conflict.
    :return: ``(next positions (U, 2), changed (U,))``.
    """
    nxt = proposed_m.copy()
    changed = np.zeros(len(nxt), bool)
    free = np.flatnonzero(~forced)
    if requested.shape[1] <= 2 or free.size < 2:
        return nxt, changed  # forced moves are clear of everything (the invariant)
    paths = requested[free]
    hit = path_conflicts(paths, paths, min_separation_m)
    np.fill_diagonal(hit, False)
    if not hit.any():
        return nxt, changed  # the common case: the requested moves are clear of each other
    kept = np.zeros(free.size, bool)  # free UAVs placed with their requested move
    detours: list[NDArray[np.float64]] = []  # executed paths of those placed with another
    for j in np.lexsort((free, slack_m[free])):
        i = int(free[j])
        if not hit[j, kept].any() and not (
            detours and path_conflicts(paths[j : j + 1], np.stack(detours), min_separation_m).any()
        ):
            kept[j] = True
            continue
        changed[i] = True
        placed = np.concatenate([paths[kept], *([np.stack(detours)] if detours else [])])
        moves, cand = (np.zeros((0, 2)), None) if alternatives is None else alternatives(i)
        if cand is not None and len(cand):
            ok = ~path_conflicts(cand, placed, min_separation_m).any(axis=1)
            if ok.any():
                pick = int(np.argmax(ok))
                nxt[i] = moves[pick]
                detours.append(cand[pick])
                continue
        # The forced move: its path is the UAV's fallback path, clear of every other path.
        nxt[i] = plans[i, 1]
    return nxt, changed


def resolve_collisions(
    positions_m: NDArray[np.float64],
    proposed_m: NDArray[np.float64],
    goals_m: NDArray[np.float64],
    slot: int,
    num_slots: int,
    step_m: float,
    min_separation_m: float,
    area_lo: NDArray[np.float64],
    area_hi: NDArray[np.float64],
    allowed_dirs: Callable[[int], NDArray[np.float64]] | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """Joint collision resolution of the proposed next positions (eq. mobility_collision).

    :param proposed_m: (U, 2) positions after each UAV's own (masked) move.
    :param allowed_dirs: ``allowed_dirs(i)`` gives UAV i's (k, 2) unit directions of its allowed
        headings, nearest to its chosen one first; called only for UAVs in a conflict.
    :return: ``(next positions (U, 2), changed (U,))``.
    """
    nxt = proposed_m.copy()
    d = np.linalg.norm(nxt[:, None] - nxt[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    if d.min(initial=np.inf) >= min_separation_m - TOL_M:
        return nxt, np.zeros(len(nxt), bool)  # the common case: no conflict, nothing to do
    u = len(nxt)
    reach = (num_slots - slot - 1) * step_m
    slack = reach - np.linalg.norm(proposed_m - goals_m, axis=-1)
    order = list(np.lexsort((np.arange(u), slack)))
    slot_move = _SlotMove(
        positions_m,
        proposed_m,
        goals_m,
        slot,
        num_slots,
        step_m,
        min_separation_m,
        area_lo,
        area_hi,
        allowed_dirs,
    )
    promoted: set[int] = set()
    while True:
        failed, nxt, changed = _place_in_order(order, slot_move)
        if failed is None:
            return nxt, changed
        if failed in promoted:
            raise InfeasibleStepError(
                f"UAV {failed} at {positions_m[failed]} has no move that stays in the area, keeps "
                f"its goal reachable and keeps d_min from the other UAVs, in any order tried"
            )
        # Let the stuck UAV choose first; the others, placed after it, dodge instead.
        promoted.add(failed)
        order.remove(failed)
        order.insert(0, failed)


class _SlotMove(NamedTuple):
    """The arguments of :func:`resolve_collisions` that one placing pass reads."""

    positions_m: NDArray[np.float64]
    proposed_m: NDArray[np.float64]
    goals_m: NDArray[np.float64]
    slot: int
    num_slots: int
    step_m: float
    min_separation_m: float
    area_lo: NDArray[np.float64]
    area_hi: NDArray[np.float64]
    allowed_dirs: Callable[[int], NDArray[np.float64]] | None


_SWEEP_RAD = np.linspace(0, 2 * np.pi, 360, endpoint=False)
_SWEEP = np.stack([np.cos(_SWEEP_RAD), np.sin(_SWEEP_RAD)], -1)
"""(360, 2) evenly spaced unit directions: the resolver's last alternatives."""


def _place_in_order(
    order: list[int], m: _SlotMove
) -> tuple[int | None, NDArray[np.float64], NDArray[np.bool_]]:
    """One sequential pass of :func:`resolve_collisions` in ``order``: each UAV keeps its
    proposed move if it is clear of the UAVs placed before it, else takes the first clear
    alternative. Returns ``(first UAV that is stuck or None, next positions, changed)``."""
    nxt = m.proposed_m.copy()
    placed = np.zeros(len(nxt), bool)
    changed = np.zeros(len(nxt), bool)
    reach = (m.num_slots - m.slot - 1) * m.step_m
    for i in order:
        others = nxt[placed]

        def clear(
            p: NDArray[np.float64], others: NDArray[np.float64] = others
        ) -> NDArray[np.bool_]:
            if len(others) == 0:
                return np.ones(len(p), bool)
            return np.min(np.linalg.norm(p[:, None] - others[None], axis=-1), axis=1) >= (
                m.min_separation_m - TOL_M
            )

        if clear(nxt[i : i + 1])[0]:
            placed[i] = True
            continue
        if m.slot + 1 >= m.num_slots:
            raise InfeasibleStepError(
                f"UAV {i} cannot land on its goal {m.goals_m[i]}: another UAV is within d_min"
            )
        chosen = (m.proposed_m[i] - m.positions_m[i]) / m.step_m
        to_goal = m.goals_m[i] - m.positions_m[i]
        dist = np.linalg.norm(to_goal)
        cands = [] if m.allowed_dirs is None else [m.allowed_dirs(i)]
        if dist > 0:
            cands.append((to_goal / dist)[None])
        cands.append(_SWEEP[np.argsort(-(_SWEEP @ chosen), kind="stable")])
        dirs = np.concatenate(cands)
        pts = m.positions_m[i] + m.step_m * dirs
        ok = inside_area(pts, m.area_lo, m.area_hi)
        ok &= np.linalg.norm(pts - m.goals_m[i], axis=-1) <= reach + TOL_M
        ok &= clear(pts)
        if not ok.any():
            return int(i), nxt, changed
        nxt[i] = pts[np.argmax(ok)]
        changed[i] = True
        placed[i] = True
    return None, nxt, changed


def resolve_capacity(
    requested: NDArray[np.int64],
    prev_links: NDArray[np.int64],
    gains: NDArray[np.float64],
    capacity: NDArray[np.int64],
    allowed: NDArray[np.bool_],
    reassign: bool = True,
) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
    """Capacity resolution (eq. association_capacity).

    :param requested: (U,) requested BS per UAV.
    :param gains: (U, B) channel gain of each UAV's chosen MA configuration per BS (priority).
    :param allowed: (U, B) link masks (reassignment only to allowed BSs).
    :param reassign: move overflow to the next best BS with room (False: leave it unserved).
    :return: ``(links (U,) with -1 for unserved, changed (U,))``.
    """
    links = requested.copy()
    load = np.bincount(links[links >= 0], minlength=capacity.size)
    if np.all(load <= capacity):
        return links, np.zeros(len(links), bool)
    u_idx = np.arange(len(links))
    overflow: list[int] = []
    for b in np.flatnonzero(load > capacity):
        asked = u_idx[links == b]
        incumbent = prev_links[asked] == b
        # Incumbents first, then larger gain, then lower index.
        order = np.lexsort((asked, -gains[asked, b], ~incumbent))
        overflow.extend(asked[order[capacity[b] :]].tolist())
        links[asked[order[capacity[b] :]]] = -1
    load = np.bincount(links[links >= 0], minlength=capacity.size)
    for i in sorted(overflow, key=lambda i: (-gains[i].max(), i)) if reassign else []:
        options = np.flatnonzero(allowed[i] & (load < capacity))
        if options.size:
            b = options[np.argmax(gains[i, options])]
            links[i] = b
            load[b] += 1
    changed = links != requested
    return links, changed


def resolve_ma_spacing(
    grid_index: NDArray[np.int64], grid_m: NDArray[np.float64], min_spacing_m: float
) -> tuple[NDArray[np.int64], int]:
    """Per-antenna mode: enforce the minimum MA spacing (eq. problem_c7) within each UAV.

    Antennas are placed in order; one closer than ``d~_min`` to an earlier antenna moves to
    the nearest grid point that respects the spacing. If a UAV's earlier antennas leave no such
    point, all its antennas move to the nearest points of the sub-lattice whose stride keeps
    the spacing (its existence is checked by the configuration).

    :param grid_index: (U, M) chosen grid points of an ``n x n`` grid (row-major).
    :return: ``(resolved indices (U, M), number of antennas moved)``.
    """
    idx = grid_index.copy()
    pos = grid_m[idx]  # (U, M, 2)
    d = np.linalg.norm(pos[:, :, None] - pos[:, None], axis=-1)
    m = idx.shape[1]
    conflict = (d < min_spacing_m - TOL_M) & np.triu(np.ones((m, m), bool), 1)[None]
    for u in np.flatnonzero(conflict.any(axis=(1, 2))):
        ok_all = True
        for j in range(1, m):
            earlier = grid_m[idx[u, :j]]
            gap = np.min(np.linalg.norm(earlier - grid_m[idx[u, j]], axis=-1))
            if gap >= min_spacing_m - TOL_M:
                continue
            free = np.min(np.linalg.norm(grid_m[:, None] - earlier[None], axis=-1), axis=1)
            dist = np.linalg.norm(grid_m - grid_m[idx[u, j]], axis=-1)
            dist[free < min_spacing_m - TOL_M] = np.inf
            if not np.isfinite(dist).any():
                ok_all = False
                break
            idx[u, j] = int(np.argmin(dist))
        if not ok_all:
            idx[u] = _sublattice_layout(grid_index[u], grid_m, min_spacing_m)
    return idx, int(np.sum(idx != grid_index))


def _sublattice_layout(
    wanted: NDArray[np.int64], grid_m: NDArray[np.float64], min_spacing_m: float
) -> NDArray[np.int64]:
    """M distinct points of the spacing-preserving sub-lattice, each nearest its wanted point."""
    n = math.isqrt(len(grid_m))
    pitch = float(np.linalg.norm(grid_m[1] - grid_m[0]))
    stride = max(1, int(np.ceil(min_spacing_m / pitch - 1e-12)))
    rows = np.arange(0, n, stride)
    lattice = (rows[:, None] * n + rows[None, :]).ravel()
    out = np.empty_like(wanted)
    taken = np.zeros(len(lattice), bool)
    for j, w in enumerate(wanted):
        dist = np.linalg.norm(grid_m[lattice] - grid_m[w], axis=-1)
        dist[taken] = np.inf
        k = int(np.argmin(dist))
        taken[k] = True
        out[j] = lattice[k]
    return out
