"""Per-slot upper bound of the link and MA decisions, with perfect CSI, along a trajectory.

    python -m sagin.baselines.bound --profile quick --episodes 10 --along greedy-ckm

A reference point for every method ("what is possible"): a policy flies its
missions; at every slot of them the bound replaces that policy's link and MA decisions by the
best ones for the positions it flew, on the true channel:

- **links: exhaustive.** Every assignment of the U UAVs to the B base stations or to none
  that respects the capacities and the satellites' visibility, ``(B + 1)^U`` of them; the
  value of an assignment is the sum of its served sets' ergodic secrecy rates, each served
  set evaluated by the link layer (:func:`sagin.phy.link.slot_secrecy_rates`; RZF, MMSE, Eve),
  so each of the ``B 2^U`` sets is evaluated once and the assignments are sums of table
  entries;
- **MA: per UAV and BS**, the rigid-body shift of largest static beamforming gain toward
  that BS (the shift is searched jointly with the link only through this choice, the
  "where tractable" part; interference is suppressed by the precoder, so a UAV's
  shift matters mostly to itself).

The energy of a slot is fixed by the positions, so the slot's best swarm SEE is the best sum
of rates. The mission's bound is ``sum of the slots' best bits / the flown energy``. Its
fading is its own draw from the mission seed (the same statistics as the environment's, not
the same sample). Exhaustive search is tractable for small swarms only (U <= 8; the quick
profile's 5 UAVs: 3125 assignments and at most 4 x 31 link-layer evaluations per slot).

**Relaxation bound (any U, the 20-UAV profile).** :func:`relaxed_slot_bound` drops what can
only lower a rate, and is then solved exactly:

- *no interference and no eavesdropper*: with unit-norm precoder ``w`` and power ``P_b / n``
  the MMSE SINR ``(P_b/n) w^H H^H (Q + sigma^2 I)^-1 H w`` (``Q`` the interference
  covariance, positive semidefinite) is at most ``(P_b / n) sigma_max^2(H) / sigma^2``, the
  single-user rate at the equal power split; the secrecy rate ``[r - r_Eve]^+`` is at most
  ``r``;
- *the best shift per UAV and BS*: ``max_s`` of the ergodic single-user rate over the 9
  rigid-body shifts (at least the rate of the shift actually chosen).

So ``v[u, b, n] = max_s mean_r log2(1 + P_b sigma_max^2(H_{u,b,s,r}) / (n sigma^2))`` bounds
UAV ``u``'s ergodic secrecy rate on BS ``b`` serving ``n`` UAVs, whatever the precoder, the
combiner and the shift. For a fixed load vector ``(n_b)`` the best assignment is a linear
assignment problem (``scipy.optimize.linear_sum_assignment``, ``n_b`` copies of BS ``b`` with
value ``v[:, b, n_b]``); the load vectors are enumerated (at most ``prod (cap_b + 1)``, 6561
at 8/8/8/8) in decreasing order of an optimistic value (each BS's ``n_b`` best UAVs, ignoring
that a UAV has one link), stopping when no remaining one can beat the best found. The result
is the exact maximum of the relaxed problem, an upper bound on the exhaustive bound above
(tested).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from sagin import cli
from sagin.ckm.csi import PerfectCSI
from sagin.config import ConfigError, load_config
from sagin.env.missions import Policy
from sagin.env.swarm import SwarmEnv
from sagin.phy import channel, linalg
from sagin.phy.link import satellite_elevations_deg, slot_secrecy_rates, visible_links
from sagin.phy.scenario import Scenario

__all__ = [
    "MAX_UAVS",
    "METHODS",
    "BoundResult",
    "SlotBound",
    "achieved_rate_sum",
    "local_search_slot",
    "mission_bound",
    "relaxed_slot_bound",
    "single_user_rate_table",
    "slot_bound",
    "summary_table",
    "write_bound_evaluation",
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


class BoundResult(NamedTuple):
    """The bound over missions flown by a policy."""

    seeds: list[int]
    see_bpj: NDArray[np.float64]
    """(K,) each mission's bound [bit/J]."""
    achieved_see_bpj: NDArray[np.float64]
    """(K,) the best feasible decision found [bit/J]: the exhaustive optimum itself, or for the
    relaxed bound the better of the policy's own decision and a local search on the true link
    layer (:func:`local_search_slot`) from the relaxed assignment and from the policy's links,
    slot by slot on the bound's fading; the per-slot optimum lies between this and
    ``see_bpj``."""
    policy_see_bpj: NDArray[np.float64]
    """(K,) the policy's own SEE on those missions [bit/J]."""
    link_shares: NDArray[np.float64]
    """(B + 1,) share of UAV-slots per link under the bound: none, then the BSs."""
    feasible_link_shares: NDArray[np.float64]
    """(B + 1,) the same under the best feasible decision found (``achieved_see_bpj``)."""
    policy_link_shares: NDArray[np.float64]
    """(B + 1,) the policy's own shares."""
    energy_j: NDArray[np.float64]
    """(K,) the flown missions' propulsion energy [J] (the bound's denominator)."""
    arrival_error_m: NDArray[np.float64]
    """(K,) the flown missions' arrival errors [m]."""


METHODS = ("exhaustive", "relaxed")
"""Slot bounds: :func:`slot_bound` (U <= 8) and :func:`relaxed_slot_bound` (any U)."""


def mission_bound(
    env: SwarmEnv,
    policy: Policy,
    seeds: list[int],
    method: str = "exhaustive",
    allow_unserved: bool = True,
) -> BoundResult:
    """Fly ``policy`` on ``env`` (true-channel metrics) and bound every slot it flew.

    :param method: ``"exhaustive"`` (:func:`slot_bound`) or ``"relaxed"``
        (:func:`relaxed_slot_bound`).
    :param allow_unserved: whether the relaxed method's local search may leave a UAV
        unserved (:func:`local_search_slot`).
    """
    from sagin.env.missions import run_missions

    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    bound = slot_bound if method == "exhaustive" else relaxed_slot_bound
    sc = env.scenario
    bw, dt = sc.config.uav.bandwidth_hz, sc.config.mission.slot_s
    min_elev = sc.config.leo.min_elevation_deg
    see, achieved, own, shares, own_shares, feasible_shares = [], [], [], [], [], []
    energy: list[float] = []
    arrival: list[float] = []
    for seed in seeds:
        res = run_missions(env, policy, [seed])
        hist = env.history()
        sc = env.scenario  # this mission's layout
        csi = PerfectCSI(sc)  # the true channel, whatever the policy observes
        rng = np.random.default_rng([int(seed), 1])
        bits = got = 0.0
        for n, pos in enumerate(hist["positions_m"][1:], start=1):
            fading = channel.draw_fast_fading(rng, sc)
            sb = bound(sc, csi, pos, n, fading, min_elev)
            bits += bw * sb.rate_sum_bps_hz * dt
            if method == "exhaustive":
                got += bw * dt * sb.rate_sum_bps_hz
                feasible = sb.links
            else:
                links = hist["links"][n - 1]
                own_now = slot_secrecy_rates(
                    sc, pos, links, hist["ma_positions_m"][n], n, fading, source=csi
                )
                ls = local_search_slot(
                    sc,
                    csi,
                    pos,
                    n,
                    fading,
                    min_elev,
                    [sb.links, links],
                    allow_unserved=allow_unserved,
                )
                own_sum = float(own_now.ergodic_rate().sum())
                got += bw * dt * max(ls.rate_sum_bps_hz, own_sum)
                feasible = ls.links if ls.rate_sum_bps_hz >= own_sum else links
            feasible_shares.append(np.bincount(feasible + 1, minlength=sc.num_bs + 1))
            shares.append(np.bincount(sb.links + 1, minlength=sc.num_bs + 1))
        own_shares.append(np.bincount(hist["links"].ravel() + 1, minlength=sc.num_bs + 1))
        ep = res.episodes[0]
        see.append(bits / ep["energy_j_total"])
        achieved.append(got / ep["energy_j_total"])
        own.append(ep["see_swarm_bpj"])
        energy.append(ep["energy_j_total"])
        arrival.append(ep["arrival_error_m"])
    tot = np.sum(shares, axis=0)
    tot_own = np.sum(own_shares, axis=0)
    tot_feasible = np.sum(feasible_shares, axis=0)
    return BoundResult(
        [int(s) for s in seeds],
        np.array(see),
        np.array(achieved),
        np.array(own),
        tot / tot.sum(),
        tot_feasible / tot_feasible.sum(),
        tot_own / tot_own.sum(),
        np.array(energy),
        np.array(arrival),
    )


def write_bound_evaluation(out: Path, name: str, res: BoundResult) -> None:
    """``evaluation.csv`` / ``.md`` in :func:`sagin.env.missions.write_results`' layout, one row per
    mission: the best known feasible SEE (``achieved_see_bpj``: the exhaustive optimum, or the
    best decision found), so that the experiments read a bound like any other arm."""
    import csv

    from sagin.stats import mean_ci95

    out.mkdir(parents=True, exist_ok=True)
    with open(out / "evaluation.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["policy", "seed", "see_bpj", "secrecy_bits", "energy_j", "arrival_error_m"])
        for seed, see, e, a in zip(
            res.seeds, res.achieved_see_bpj, res.energy_j, res.arrival_error_m, strict=True
        ):
            w.writerow([name, seed, see, see * e, e, a])
    m, h = mean_ci95(res.achieved_see_bpj)
    (out / "evaluation.md").write_text(
        "| policy | missions | SEE mean [bit/J] | 95 % CI |\n|---|---|---|---|\n"
        f"| {name} | {len(res.seeds)} | {m:.1f} | ± {h:.1f} |\n"
    )


def summary_table(root: Path) -> str:
    """Markdown table of every ``bound.json`` under ``root`` (one row per bounded policy).

    A policy's folder holds the exhaustive (or relaxed) result; ``relaxed/`` and
    ``served-only/`` below it hold the other methods' results for the same missions.
    """
    rows: dict[Path, dict[str, dict[str, Any]]] = {}  # folder -> method -> bound.json
    for f in sorted(root.rglob("bound.json")):
        d = json.loads(f.read_text())
        folder = f.parent
        kind = "served-only" if d.get("served_only") else str(d.get("method", "exhaustive"))
        if folder.name in ("relaxed", "served-only"):
            folder = folder.parent
        rows.setdefault(folder, {})[kind] = d

    def mean(d: dict[str, Any] | None, key: str) -> float | None:
        return None if d is None else float(np.mean(d[key]))

    def fmt(x: float | None) -> str:
        return "—" if x is None else f"{x:,.0f}".replace(",", " ")

    def shares(d: dict[str, float]) -> str:
        # none, then the BSs by kind (several GBSs or ABSs are summed, as the satellites are)
        names = list(d)
        kind = [sum(v for n, v in d.items() if n.startswith(p)) for p in ("GBS", "ABS", "LEO")]
        return " / ".join(f"{v:.2f}" for v in (d[names[0]], *kind))

    lines = [
        "| along | policy | exhaustive | relaxed | best feasible found | best feasible, all "
        "served | policy / best known | link shares none / GBS / ABS / LEO: policy → best |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for folder, kinds in rows.items():
        ex, rel, so = kinds.get("exhaustive"), kinds.get("relaxed"), kinds.get("served-only")
        any_ = ex or rel or so
        assert any_ is not None
        policy = mean(any_, "policy_see_bpj")
        feasible = mean(rel, "achieved_see_bpj")
        best = (
            max(
                x
                for x in (mean(ex, "bound_see_bpj"), feasible, mean(so, "achieved_see_bpj"))
                if x is not None
            )
            if (ex or rel or so)
            else None
        )
        best_shares = (
            ex["link_shares"] if ex is not None else (rel or so)["feasible_link_shares"]  # type: ignore[index]
        )
        lines.append(
            f"| {folder.relative_to(root)} | {fmt(policy)} | {fmt(mean(ex, 'bound_see_bpj'))} | "
            f"{fmt(mean(rel, 'bound_see_bpj'))} | {fmt(feasible)} | "
            f"{fmt(mean(so, 'achieved_see_bpj'))} | "
            f"{(policy / best) if policy and best else float('nan'):.3f} | "
            f"{shares(any_['policy_link_shares'])} → {shares(best_shares)} |"
        )
    return "\n".join(lines) + "\n"


def _along(arg: str, profile: str | None, overrides: list[str]) -> tuple[SwarmEnv, Policy]:
    """The environment and policy whose missions are bounded (``--along``)."""
    from sagin.baselines.greedy import GREEDY_OPTIONS, GreedyPolicy

    if arg == "greedy-ckm":
        cfg = load_config(profile or "quick", None, overrides)
        env = SwarmEnv(cfg, GREEDY_OPTIONS)
        return env, GreedyPolicy(env)
    from sagin.env.missions import ANOTHER_MODEL, RunFolderError, model_policy, resolve_run
    from sagin.variants import get_variant

    if profile is not None or overrides:
        raise ConfigError("--profile/--set: a run given to --along brings its own config.yaml")
    try:
        run = resolve_run(arg)
    except RunFolderError as exc:
        raise ConfigError(f"--along: {exc}") from None
    if run.model_path is None:
        raise ConfigError(f"--along: {run.run_dir} holds no model")
    from policies.factory import ModelFileError, load_variant_model

    variant = get_variant(run.variant)
    try:
        model = load_variant_model(run.variant, run.model_path, run.config)
    except ModelFileError as exc:
        raise ConfigError(f"--along: {exc}; {ANOTHER_MODEL}") from None
    env = SwarmEnv(run.config, variant.env_options(run.config, true_metrics=True))
    return env, model_policy(model)


def main(argv: list[str] | None = None) -> int:
    """Bound the link and MA decisions along the missions a reference policy flies."""
    # a run of a plugin's variant can be given to --along
    if (refused := cli.load_plugins()) is not None:
        return refused
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from sagin.env.missions import DEV_SEED
    from sagin.stats import mean_ci95

    ap = argparse.ArgumentParser(
        prog="python -m sagin.baselines.bound",
        description=__doc__.splitlines()[0],
        formatter_class=cli.HelpFormatter,
    )
    cli.add_config_arguments(
        ap, default_profile="quick", profile_help="with --along greedy-ckm", config=False
    )
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument("--eval-seed", type=int, default=DEV_SEED, help="first mission seed")
    ap.add_argument(
        "--along",
        default="greedy-ckm",
        metavar="greedy-ckm|RUN",
        help="the policy whose flown positions are bounded: Greedy-CKM, or a train.py run "
        "folder (or a model .zip in it) flown deterministically",
    )
    ap.add_argument(
        "--method",
        default="auto",
        choices=["auto", *METHODS],
        help=f"slot bound (auto: exhaustive for U <= {MAX_UAVS}, relaxed above)",
    )
    ap.add_argument(
        "--served-only",
        action="store_true",
        help="relaxed method: the local search keeps every UAV served (the learned methods' "
        "action space) instead of allowing none (problem P1)",
    )
    ap.add_argument("--out", default=None, help="write bound.json here")
    ap.add_argument(
        "--summary",
        metavar="ROOT",
        default=None,
        help="only print (and write to ROOT/summary.md) the table of every bound.json under ROOT",
    )
    args = ap.parse_args(argv)
    if args.summary is not None:
        root = Path(args.summary)
        if not root.is_dir():
            print(f"error: --summary: {root} is not a folder", file=sys.stderr)
            return 2
        table = summary_table(root)
        (root / "summary.md").write_text(table)
        print(table, end="")
        return 0
    try:
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
        env, policy = _along(args.along, args.profile, cli.overrides_of(args))
        u = env.scenario.num_uavs
        method = args.method
        if method == "auto":
            method = "exhaustive" if u <= MAX_UAVS else "relaxed"
        if method == "exhaustive" and u > MAX_UAVS:
            raise ConfigError(
                f"--method exhaustive: for at most {MAX_UAVS} UAVs, got {u} (use relaxed)"
            )
    except ConfigError as exc:
        return cli.refuse(exc)
    seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
    t0 = time.perf_counter()
    res = mission_bound(env, policy, seeds, method, allow_unserved=not args.served_only)
    m, h = mean_ci95(res.see_bpj)
    am, ah = mean_ci95(res.achieved_see_bpj)
    pm, ph = mean_ci95(res.policy_see_bpj)
    names = ("none", *env.scenario.names)
    print(
        f"{method} bound along {args.along}: SEE {m:.1f} ± {h:.1f} bit/J (the policy itself "
        f"{pm:.1f} ± {ph:.1f}, {pm / m:.3f} of it) over {len(seeds)} missions "
        f"[{time.perf_counter() - t0:.0f} s]"
    )
    if method == "relaxed":
        print(
            f"best feasible decision found (local search on the true link layer): {am:.1f} ± "
            f"{ah:.1f} bit/J (the policy: {pm / am:.3f} of it)"
        )
    print(
        "link shares, bound:  "
        + ", ".join(f"{n} {s:.3f}" for n, s in zip(names, res.link_shares, strict=True))
    )
    if method == "relaxed":
        print(
            "link shares, best feasible: "
            + ", ".join(
                f"{n} {s:.3f}" for n, s in zip(names, res.feasible_link_shares, strict=True)
            )
        )
    print(
        "link shares, policy: "
        + ", ".join(f"{n} {s:.3f}" for n, s in zip(names, res.policy_link_shares, strict=True))
    )
    if args.out:
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        data = {
            "along": args.along,
            "method": method,
            "served_only": args.served_only,
            "profile": args.profile,
            "overrides": cli.overrides_of(args),
            "seeds": res.seeds,
            "bound_see_bpj": res.see_bpj.tolist(),
            "achieved_see_bpj": res.achieved_see_bpj.tolist(),
            "policy_see_bpj": res.policy_see_bpj.tolist(),
            "link_shares": dict(zip(names, res.link_shares.tolist(), strict=True)),
            "feasible_link_shares": dict(
                zip(names, res.feasible_link_shares.tolist(), strict=True)
            ),
            "policy_link_shares": dict(zip(names, res.policy_link_shares.tolist(), strict=True)),
        }
        (out / "bound.json").write_text(json.dumps(data, indent=2))
        write_bound_evaluation(out, f"bound-{method}", res)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
