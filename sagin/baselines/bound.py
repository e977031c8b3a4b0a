"""Per-slot upper bound of the link and MA decisions, with perfect CSI, along a trajectory.

    python -m sagin.baselines.bound --profile quick --episodes 10 --along greedy-ckm

A reference point for every method ("what is possible", issue 13): a policy flies its
missions; at every slot of them the bound replaces that policy's link and MA decisions by the
best ones for the positions it flew, on the true channel:

- **links: exhaustive.** Every assignment of the U UAVs to the B base stations or to none
  that respects the capacities and the satellites' visibility, ``(B + 1)^U`` of them; the
  value of an assignment is the sum of its served sets' ergodic secrecy rates, each served
  set evaluated by the link layer (:func:`sagin.link.slot_secrecy_rates`; RZF, MMSE, Eve),
  so each of the ``B 2^U`` sets is evaluated once and the assignments are sums of table
  entries;
- **MA: per UAV and BS**, the rigid-body shift of largest static beamforming gain toward
  that BS (the shift is searched jointly with the link only through this choice, the
  "where tractable" of the issue; interference is suppressed by the precoder, so a UAV's
  shift matters mostly to itself).

The energy of a slot is fixed by the positions, so the slot's best swarm SEE is the best sum
of rates. The mission's bound is ``sum of the slots' best bits / the flown energy``. Its
fading is its own draw from the mission seed (the same statistics as the environment's, not
the same sample). Exhaustive search is tractable for small swarms only (U <= 8; the quick
profile's 5 UAVs: 3125 assignments and at most 4 x 31 link-layer evaluations per slot).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin import channel
from sagin.config import PROFILES, ConfigError, load_config
from sagin.csi import PerfectCSI
from sagin.env.swarm import SwarmEnv
from sagin.evaluate import Policy
from sagin.link import satellite_elevations_deg, slot_secrecy_rates
from sagin.scenario import LEO0, Scenario

__all__ = ["MAX_UAVS", "BoundResult", "SlotBound", "mission_bound", "slot_bound"]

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
    elev = satellite_elevations_deg(sc, slot, positions_m)  # (S_sat, U)
    visible = np.ones((u, b_count), bool)
    visible[:, LEO0:] = (elev >= min_elevation_deg).T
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


class BoundResult(NamedTuple):
    """The bound over missions flown by a policy."""

    seeds: list[int]
    see_bpj: NDArray[np.float64]
    """(K,) each mission's bound [bit/J]."""
    policy_see_bpj: NDArray[np.float64]
    """(K,) the policy's own SEE on those missions [bit/J]."""
    link_shares: NDArray[np.float64]
    """(B + 1,) share of UAV-slots per link under the bound: none, then the BSs."""
    policy_link_shares: NDArray[np.float64]
    """(B + 1,) the policy's own shares."""


def mission_bound(env: SwarmEnv, policy: Policy, seeds: list[int]) -> BoundResult:
    """Fly ``policy`` on ``env`` (true-channel metrics) and bound every slot it flew."""
    from sagin.evaluate import run_missions

    sc = env.scenario
    csi = PerfectCSI(env.scenario)  # the true channel, whatever the policy observes
    bw, dt = sc.config.uav.bandwidth_hz, sc.config.mission.slot_s
    min_elev = sc.config.leo.min_elevation_deg
    see, own, shares, own_shares = [], [], [], []
    for seed in seeds:
        res = run_missions(env, policy, [seed])
        hist = env.history()
        rng = np.random.default_rng([int(seed), 1])
        bits = 0.0
        for n, pos in enumerate(hist["positions_m"][1:], start=1):
            fading = channel.draw_fast_fading(rng, sc)
            sb = slot_bound(env.scenario, csi, pos, n, fading, min_elev)
            bits += bw * sb.rate_sum_bps_hz * dt
            shares.append(np.bincount(sb.links + 1, minlength=sc.num_bs + 1))
        own_shares.append(np.bincount(hist["links"].ravel() + 1, minlength=sc.num_bs + 1))
        ep = res.episodes[0]
        see.append(bits / ep["energy_j_total"])
        own.append(ep["see_swarm_bpj"])
    tot = np.sum(shares, axis=0)
    tot_own = np.sum(own_shares, axis=0)
    return BoundResult(
        [int(s) for s in seeds],
        np.array(see),
        np.array(own),
        tot / tot.sum(),
        tot_own / tot_own.sum(),
    )


def main(argv: list[str] | None = None) -> int:
    """Bound the link and MA decisions along the missions a reference policy flies."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    from sagin.baselines.greedy import GREEDY_OPTIONS, GreedyPolicy
    from sagin.evaluate import TEST_SEED, mean_ci95

    ap = argparse.ArgumentParser(
        prog="python -m sagin.baselines.bound", description=__doc__.splitlines()[0]
    )
    ap.add_argument("--profile", default="quick", choices=list(PROFILES))
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--episodes", type=int, default=5, help="missions (one per seed)")
    ap.add_argument("--eval-seed", type=int, default=TEST_SEED, help="first mission seed")
    ap.add_argument(
        "--along",
        default="greedy-ckm",
        choices=["greedy-ckm"],
        help="the policy whose flown positions are bounded",
    )
    ap.add_argument("--out", default=None, help="write bound.json here")
    args = ap.parse_args(argv)
    try:
        cfg = load_config(args.profile, None, args.overrides)
        if cfg.scenario.uav.count > MAX_UAVS:
            raise ConfigError(
                f"scenario.uav.count: the exhaustive bound is for at most {MAX_UAVS} UAVs"
            )
        if args.episodes < 1:
            raise ConfigError(f"--episodes: must be >= 1, got {args.episodes}")
    except ConfigError as exc:
        print(f"invalid configuration: {exc}", file=sys.stderr)
        return 2
    env = SwarmEnv(cfg, GREEDY_OPTIONS)
    seeds = list(range(args.eval_seed, args.eval_seed + args.episodes))
    t0 = time.perf_counter()
    res = mission_bound(env, GreedyPolicy(env), seeds)
    m, h = mean_ci95(res.see_bpj)
    pm, ph = mean_ci95(res.policy_see_bpj)
    names = ("none", *env.scenario.names)
    print(
        f"bound along {args.along}: SEE {m:.1f} ± {h:.1f} bit/J ({args.along} itself "
        f"{pm:.1f} ± {ph:.1f}) over {len(seeds)} missions [{time.perf_counter() - t0:.0f} s]"
    )
    print(
        "link shares, bound:  "
        + ", ".join(f"{n} {s:.3f}" for n, s in zip(names, res.link_shares, strict=True))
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
            "profile": args.profile,
            "overrides": args.overrides,
            "seeds": res.seeds,
            "bound_see_bpj": res.see_bpj.tolist(),
            "policy_see_bpj": res.policy_see_bpj.tolist(),
            "link_shares": dict(zip(names, res.link_shares.tolist(), strict=True)),
            "policy_link_shares": dict(zip(names, res.policy_link_shares.tolist(), strict=True)),
        }
        (out / "bound.json").write_text(json.dumps(data, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
