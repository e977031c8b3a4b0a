"""The bound of one slot: exhaustive link search (:func:`slot_bound`, U <= 8), the relaxation
bound (:func:`relaxed_slot_bound`, any U) and the feasible decisions between them
(:func:`achieved_rate_sum`, :func:`local_search_slot`); see :mod:`sagin.baselines.bound`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from sagin.ckm.csi import PerfectCSI
from sagin.phy import channel, linalg
from sagin.phy.link import satellite_elevations_deg, slot_secrecy_rates, visible_links
from sagin.phy.scenario import Scenario

__all__ = [
    "MAX_UAVS",
    "SlotBound",
    "achieved_rate_sum",
    "local_search_slot",
    "relaxed_slot_bound",
    "single_user_rate_table",
    "slot_bound",
]

MAX_UAVS = 8
"""Largest swarm the exhaustive link search accepts ((B + 1)^U assignments)."""


class SlotBound(NamedTuple):
    """The best link and MA decision of one slot."""

    rate_sum_bps_hz: float
    """Best sum of ergodic secrecy rates [bit/s/Hz]."""
    links: NDArray[np.int64]
    """(U,) its assignment (-1: unserved)."""
    rates_bps_hz: NDArray[np.float64]
    """(U,) each UAV's ergodic secrecy rate under it."""


def slot_bound(
    scenario: Scenario,
    csi: PerfectCSI,
    positions_m: NDArray[np.float64],
    slot: int,
    fading: channel.FastFading,
    min_elevation_deg: float,
) -> SlotBound:
    """Exhaustive best link assignment (with best-gain shifts) at ``positions_m`` (U, 2)."""
    sc = scenario
    u, b_count = len(positions_m), sc.num_bs
    if u > MAX_UAVS:
        raise ValueError(f"exhaustive link search is for U <= {MAX_UAVS} UAVs, got {u}")
    shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]  # (S, M, 2)
    gains = csi.candidate_gains(positions_m, slot, shifted, agents=[])  # (U, B, S)
    best_shift = np.argmax(gains, axis=2)  # (U, B)
    visible = visible_links(sc, positions_m, slot, min_elevation_deg)
    masks = np.arange(1 << u)
    members = (masks[:, None] >> np.arange(u)[None]) & 1  # (2^U, U)
    size = members.sum(1)
    value = np.full((b_count, 1 << u), -np.inf)
    value[:, 0] = 0.0
    rates = np.zeros((b_count, 1 << u, u))
    for b in range(b_count):
        ma = shifted[best_shift[:, b]]  # (U, M, 2)
        for m in masks[1:]:
            inside = members[m].astype(bool)
            if size[m] > sc.capacity[b] or not visible[inside, b].all():
                continue
            links = np.where(inside, b, -1)
            r = slot_secrecy_rates(sc, positions_m, links, ma, slot, fading, source=csi)
            rates[b, m] = r.ergodic_rate() * inside
            value[b, m] = rates[b, m].sum()
    # Every assignment: UAV i on BS choice[i] (b_count = unserved).
    choice = np.indices((b_count + 1,) * u).reshape(u, -1).T  # ((B+1)^U, U)
    weights = 1 << np.arange(u)
    total = np.zeros(len(choice))
    for b in range(b_count):
        total += value[b, ((choice == b) * weights).sum(1)]
    k = int(np.argmax(total))
    best = np.where(choice[k] == b_count, -1, choice[k]).astype(np.int64)
    per_uav = np.zeros(u)
    for b in range(b_count):
        m = int(((best == b) * weights).sum())
        per_uav += rates[b, m]
    return SlotBound(float(total[k]), best, per_uav)


def single_user_rate_table(
    scenario: Scenario,
    csi: PerfectCSI,
    positions_m: NDArray[np.float64],
    slot: int,
    fading: channel.FastFading,
) -> NDArray[np.float64]:
    """(U, B, C) ``v[u, b, n-1]``: the interference- and Eve-free rate bound at load ``n``.

    ``max_s mean_r log2(1 + P_b sigma_max^2(H_{u,b,s,r}) / (n sigma^2))`` [bit/s/Hz] for
    ``n = 1 .. C`` (``C`` the largest capacity); see the module docstring for why it bounds
    the ergodic secrecy rate.
    """
    sc = scenario
    u, b_count = len(positions_m), sc.num_bs
    loads = np.arange(1, int(sc.capacity.max()) + 1)  # (C,)
    shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]  # (S, M, 2)
    out = np.zeros((u, b_count, len(loads)))
    for b in range(b_count):
        snr = float(sc.tx_power_w[b]) / sc.uav_noise_w
        if b < sc.first_satellite:
            best = np.full((u, len(loads)), -np.inf)
            for ma in shifted:
                h = csi.a2g_factors(
                    b, positions_m, np.broadcast_to(ma, (u, *ma.shape)), fading.uav[b]
                )
                lam = linalg.largest_singular_values_squared(h.compressed())  # (R, U)
                rate = np.log2(1.0 + snr * lam[..., None] / loads).mean(axis=0)  # (U, C)
                best = np.maximum(best, rate)
            out[:, b] = best
        else:
            h = csi.a2s_factors(b, slot, positions_m)
            lam = linalg.largest_singular_values_squared(h.compressed()).mean(axis=0)  # (U,)
            up = satellite_elevations_deg(sc, slot, positions_m)[b - sc.first_satellite] > 0.0
            out[:, b] = np.log2(1.0 + snr * lam[:, None] / loads) * up[:, None]
    return out


def relaxed_slot_bound(
    scenario: Scenario,
    csi: PerfectCSI,
    positions_m: NDArray[np.float64],
    slot: int,
    fading: channel.FastFading,
    min_elevation_deg: float,
) -> SlotBound:
    """Exact optimum of the relaxed link assignment (module docstring), for any swarm size.

    :return: the relaxed best sum rate, its assignment and each UAV's relaxed rate.
    """
    sc = scenario
    u, b_count = len(positions_m), sc.num_bs
    v = single_user_rate_table(sc, csi, positions_m, slot, fading)  # (U, B, C)
    visible = visible_links(sc, positions_m, slot, min_elevation_deg)
    v = np.where(visible[..., None], v, -np.inf)
    caps = np.minimum(sc.capacity, visible.sum(0))  # (B,)
    # Optimistic value of each load vector: BS b's n_b best UAVs at load n_b, independently.
    top = np.zeros((b_count, int(sc.capacity.max()) + 1))
    for b in range(b_count):
        for n in range(1, int(caps[b]) + 1):
            top[b, n] = np.sort(v[:, b, n - 1])[::-1][:n].sum()
    grid = np.stack(np.meshgrid(*[np.arange(c + 1) for c in caps], indexing="ij"), -1)
    grid = grid.reshape(-1, b_count)
    grid = grid[grid.sum(1) <= u]
    optimistic = top[np.arange(b_count), grid].sum(1)
    best_val, best_links = 0.0, np.full(u, -1, np.int64)
    for k in np.argsort(-optimistic, kind="stable"):
        if optimistic[k] <= best_val:
            break
        n = grid[k]
        cols = np.repeat(np.arange(b_count), n)  # the BS of each column
        value = v[:, cols, n[cols] - 1]  # (U, sum n)
        rows, picked = linear_sum_assignment(
            np.where(np.isfinite(value), value, -1e9), maximize=True
        )
        got = value[rows, picked]
        if not np.all(np.isfinite(got)):
            continue  # not enough UAVs see these BSs for this load vector
        if got.sum() > best_val:
            best_val = float(got.sum())
            best_links = np.full(u, -1, np.int64)
            best_links[rows] = cols[picked]
    load = np.bincount(best_links[best_links >= 0], minlength=b_count)
    rates = np.zeros(u)
    on = best_links >= 0
    rates[on] = v[np.flatnonzero(on), best_links[on], load[best_links[on]] - 1]
    return SlotBound(best_val, best_links, rates)


def achieved_rate_sum(
    scenario: Scenario,
    csi: PerfectCSI,
    positions_m: NDArray[np.float64],
    links: NDArray[np.int64],
    slot: int,
    fading: channel.FastFading,
) -> float:
    """Sum of the true ergodic secrecy rates of an assignment with best-gain shifts [bit/s/Hz].

    A feasible decision (the link layer with RZF, MMSE, interference and Eve), so the per-slot
    optimum lies between this and the relaxed bound of the same slot.
    """
    sc = scenario
    shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]  # (S, M, 2)
    gains = csi.candidate_gains(positions_m, slot, shifted, agents=[])  # (U, B, S)
    best = np.argmax(gains, axis=2)  # (U, B)
    pick = best[np.arange(len(links)), np.maximum(links, 0)]
    r = slot_secrecy_rates(sc, positions_m, links, shifted[pick], slot, fading, source=csi)
    return float(r.ergodic_rate().sum())


def local_search_slot(
    scenario: Scenario,
    csi: PerfectCSI,
    positions_m: NDArray[np.float64],
    slot: int,
    fading: channel.FastFading,
    min_elevation_deg: float,
    starts: list[NDArray[np.int64]],
    max_passes: int = 10,
    allow_unserved: bool = True,
) -> SlotBound:
    """Best feasible assignment a first-improvement local search reaches on the true link layer.

    From each start (e.g. the relaxed bound's assignment and the policy's own links), moves one
    UAV to another visible BS or to none, or swaps two UAVs' links, while that raises the sum
    of the true ergodic secrecy rates (best-gain shifts, as :func:`slot_bound`); at most
    ``max_passes`` passes over all moves and swaps. Each served set is evaluated once (memoized). A
    feasible decision: a lower bound on the per-slot optimum where exhaustive search is out
    of reach. ``allow_unserved=False`` keeps every UAV served (the learned methods' action
    space, a link in B; problem P1 also allows none, eq. association_unique).

    One function: the moves, the swaps and the memo of served sets are one search loop over
    shared state, which reads best in one place.
    """
    sc = scenario
    u, b_count = len(positions_m), sc.num_bs
    shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
    gains = csi.candidate_gains(positions_m, slot, shifted, agents=[])
    best_shift = np.argmax(gains, axis=2)  # (U, B)
    visible = visible_links(sc, positions_m, slot, min_elevation_deg)
    memo: dict[tuple[int, tuple[int, ...]], NDArray[np.float64]] = {}

    def served(b: int, members: tuple[int, ...]) -> NDArray[np.float64]:
        key = (b, members)
        if key not in memo:
            links = np.full(u, -1, np.int64)
            links[list(members)] = b
            ma = shifted[best_shift[:, b]]
            r = slot_secrecy_rates(sc, positions_m, links, ma, slot, fading, source=csi)
            memo[key] = r.ergodic_rate()[list(members)]
        return memo[key]

    def value(b: int, members: tuple[int, ...]) -> float:
        return float(served(b, members).sum()) if members else 0.0

    def sets(links: NDArray[np.int64]) -> list[tuple[int, ...]]:
        return [tuple(np.flatnonzero(links == b).tolist()) for b in range(b_count)]

    top_val, top_links = -np.inf, np.full(u, -1, np.int64)
    for start in starts:
        links = np.asarray(start, np.int64).copy()
        ok = np.all((links < 0) | visible[np.arange(u), np.maximum(links, 0)])
        load = np.bincount(links[links >= 0], minlength=b_count)
        if not ok or np.any(load > sc.capacity):
            continue  # not a feasible start here (e.g. a satellite just below the mask)
        groups = sets(links)
        for _ in range(max_passes):
            improved = False
            for i in range(u):
                for nb in range(-1 if allow_unserved else 0, b_count):
                    ob = int(links[i])
                    if nb == ob or (nb >= 0 and not visible[i, nb]):
                        continue
                    # a swap with each member of nb's set; a plain move where nb has room
                    cands = [j for j in groups[nb] if ob < 0 or visible[j, ob]] if nb >= 0 else []
                    if nb < 0 or len(groups[nb]) < sc.capacity[nb]:
                        cands.append(-1)
                    for j in cands:
                        new = links.copy()
                        new[i] = nb
                        if j >= 0:
                            new[j] = ob
                        touched = {b for b in (ob, nb) if b >= 0}
                        ng = sets(new)
                        gain = sum(value(b, ng[b]) - value(b, groups[b]) for b in touched)
                        if gain > 1e-12:
                            links, groups, improved = new, ng, True
                            break
            if not improved:
                break
        total = sum(value(b, groups[b]) for b in range(b_count))
        if total > top_val:
            top_val, top_links = total, links
    if not np.isfinite(top_val):  # no feasible start: nobody served
        top_val, top_links = 0.0, np.full(u, -1, np.int64)
    rates = np.zeros(u)
    for b, members in enumerate(sets(top_links)):
        if members:
            rates[list(members)] = served(b, members)
    return SlotBound(float(top_val), top_links, rates)
