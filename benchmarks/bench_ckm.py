"""CKM query cost as a fraction of one slot's link-layer evaluation (issue: CKM, Performance).

Measures, in one run on the same machine: the time to query the map for all U UAVs' paths
of both A2G base stations, the time of the CKM-based per-candidate gains of the whole swarm
(the observation features), and the time of one slot's secrecy-rate evaluation at N_ff
realizations. Prints the ratios. Target: query <= 5 % of the slot.

    python benchmarks/bench_ckm.py [--uavs 20] [--realizations 100]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from summary import emit  # benchmarks/summary.py (the script's folder)

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_link import _best_time

from sagin.ckm.csi import CKMCSI, PerfectCSI
from sagin.ckm.map import load_or_build
from sagin.config import load_config
from sagin.phy.channel import draw_fast_fading
from sagin.phy.link import slot_secrecy_rates
from sagin.phy.scenario import ABS, GBS, build_scenario


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", type=int, default=20)
    ap.add_argument("--realizations", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--cache-dir", default=None, help="CKM cache (default: a temporary folder)")
    args = ap.parse_args()
    cfg = load_config(
        "paper",
        overrides=[
            f"scenario.uav.count={args.uavs}",
            f"scenario.channel.num_realizations={args.realizations}",
        ],
    )
    sc = build_scenario(cfg.scenario)
    with tempfile.TemporaryDirectory() as tmp:
        ckm_cfg = dataclasses.replace(cfg.ckm, cache_dir=args.cache_dir or tmp)
        t0 = time.perf_counter()
        ckm = load_or_build(sc, ckm_cfg, progress=False)
        build_s = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    pos = sc.starts_m + np.array([200.0, 0.0])
    links = np.repeat(np.arange(sc.num_bs), sc.capacity)[: args.uavs]
    ma = (
        sc.ma_nominal_m[None]
        + sc.ma_shifts_m[rng.integers(0, len(sc.ma_shifts_m), args.uavs)][:, None]
    )
    cand = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
    fading = draw_fast_fading(rng, sc)
    mapped, perfect = CKMCSI(sc, ckm), PerfectCSI(sc)

    t_query = _best_time(lambda: ckm.all_paths(pos), args.repeats)  # as CKMCSI asks
    t_query_each = _best_time(lambda: [ckm.paths(b, pos) for b in (GBS, ABS)], args.repeats)
    t_feat_ckm = _best_time(lambda: mapped.candidate_gains(pos, 0, cand), args.repeats)
    t_feat_true = _best_time(lambda: perfect.candidate_gains(pos, 0, cand), args.repeats)
    t_slot = _best_time(
        lambda: slot_secrecy_rates(sc, pos, links, ma, 0, fading, PerfectCSI(sc)),
        max(3, args.repeats // 4),
    )
    print(
        f"U={args.uavs} N_ff={args.realizations}; CKM build {build_s:.1f} s "
        f"({'cached' if np.isnan(ckm.build_seconds) else 'built'})"
    )
    print(
        f"map query, both A2G BSs: {t_query * 1e3:7.3f} ms (one evaluation; "
        f"{t_query_each * 1e3:.3f} ms as two per-BS queries)"
    )
    print(f"candidate gains (CKM):   {t_feat_ckm * 1e3:7.3f} ms", end="")
    print(f"  (true channel: {t_feat_true * 1e3:.3f} ms)")
    print(f"slot link layer:         {t_slot * 1e3:7.3f} ms")
    ratio = t_query / t_slot
    print(
        f"query / slot = {100 * ratio:.2f} % (target <= 5 %): {'PASS' if ratio <= 0.05 else 'FAIL'}"
    )
    print(f"candidate gains (CKM) / slot = {100 * t_feat_ckm / t_slot:.2f} %")
    emit(
        "bench_ckm",
        uavs=args.uavs,
        realizations=args.realizations,
        query_ms=t_query * 1e3,
        slot_ms=t_slot * 1e3,
        query_share_pct=100 * ratio,
        candidate_gains_share_pct=100 * t_feat_ckm / t_slot,
    )


if __name__ == "__main__":
    main()
