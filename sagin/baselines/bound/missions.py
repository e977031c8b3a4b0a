"""The bound over missions a policy flies (:func:`mission_bound`), its files
(:func:`run_bound`: ``bound.json`` and ``evaluation.csv``) and the table of several
(:func:`summary_table`); see :mod:`sagin.baselines.bound`."""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from sagin.baselines.bound.slots import local_search_slot, relaxed_slot_bound, slot_bound
from sagin.ckm.csi import PerfectCSI
from sagin.config import ConfigError
from sagin.env.missions import Policy
from sagin.env.swarm import SwarmEnv
from sagin.phy import channel
from sagin.phy.link import slot_secrecy_rates

__all__ = [
    "METHODS",
    "BoundResult",
    "mission_bound",
    "run_bound",
    "summary_table",
    "write_bound_evaluation",
]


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
    if env.scenario.config.mission.changing_swarm:
        raise ConfigError(
            "scenario.mission.late_joiners / early_leavers: the per-slot bound serves every "
            "UAV of the swarm; it does not cover UAVs on the ground"
        )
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


def resolve_method(method: str, num_uavs: int) -> str:
    """``auto`` -> ``exhaustive`` for at most :data:`~sagin.baselines.bound.slots.MAX_UAVS`
    UAVs, else ``relaxed``.

    :raises ValueError: ``exhaustive`` for a larger swarm, or an unknown method.
    """
    from sagin.baselines.bound.slots import MAX_UAVS

    if method == "auto":
        return "exhaustive" if num_uavs <= MAX_UAVS else "relaxed"
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    if method == "exhaustive" and num_uavs > MAX_UAVS:
        raise ValueError(
            f"--method exhaustive: for at most {MAX_UAVS} UAVs, got {num_uavs} (use relaxed)"
        )
    return method


def run_bound(
    env: SwarmEnv,
    policy: Policy,
    seeds: Sequence[int],
    *,
    method: str = "auto",
    served_only: bool = False,
    out: Path | None = None,
    along: str = "",
    profile: str | None = None,
    overrides: Sequence[str] = (),
) -> BoundResult:
    """Bound the slots ``policy`` flies on ``env`` over missions ``seeds``, print the result,
    and with ``out`` write ``bound.json`` and ``evaluation.csv`` / ``.md`` there.

    :param policy: the reference policy, a callable ``(obs, masks) -> actions`` (a learned
        model wrapped by :func:`sagin.env.missions.model_policy`, Greedy-CKM, ...).
    :param method: ``auto`` (:func:`resolve_method`), ``exhaustive`` or ``relaxed``.
    :param served_only: the relaxed method's local search keeps every UAV served.
    :param along: the reference policy's name, with ``profile`` and ``overrides`` (for
        ``bound.json`` and the printed lines).
    """
    from sagin.stats import mean_ci95

    method = resolve_method(method, env.scenario.num_uavs)
    t0 = time.perf_counter()
    res = mission_bound(env, policy, list(seeds), method, allow_unserved=not served_only)
    m, h = mean_ci95(res.see_bpj)
    am, ah = mean_ci95(res.achieved_see_bpj)
    pm, ph = mean_ci95(res.policy_see_bpj)
    names = ("none", *env.scenario.names)
    print(
        f"{method} bound along {along}: SEE {m:.1f} ± {h:.1f} bit/J (the policy itself "
        f"{pm:.1f} ± {ph:.1f}, {pm / m:.3f} of it) over {len(seeds)} missions "
        f"[{time.perf_counter() - t0:.0f} s]"
    )
    if method == "relaxed":
        print(
            f"best feasible decision found (local search on the true link layer): {am:.1f} ± "
            f"{ah:.1f} bit/J (the policy: {pm / am:.3f} of it)"
        )

    def shares(values: NDArray[np.float64]) -> str:
        return ", ".join(f"{n} {s:.3f}" for n, s in zip(names, values, strict=True))

    print("link shares, bound:  " + shares(res.link_shares))
    if method == "relaxed":
        print("link shares, best feasible: " + shares(res.feasible_link_shares))
    print("link shares, policy: " + shares(res.policy_link_shares))
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        data = {
            "along": along,
            "method": method,
            "served_only": served_only,
            "profile": profile,
            "overrides": list(overrides),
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
    return res
