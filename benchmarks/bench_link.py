"""Vectorized vs per-UAV-loop secrecy rates of one slot (issue: foundation, Performance).

Evaluates all U UAVs' secrecy rates for one slot at N_ff realizations both ways on the same
fast fading, checks that they agree, and prints the speed ratio measured in this run.
Target: the vectorized path is >= 20x faster. Also prints, in the same run, what the path
form of the channels (``LowRankChannels``, the hot path) gains over serving the expanded
(M x K) matrices with the same code, and what the compiled kernel (``sagin.phy.kernels``) gains
over the NumPy path form.

    python benchmarks/bench_link.py [--uavs 20] [--realizations 100] [--repeats 5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from summary import emit  # benchmarks/summary.py (the script's folder)

from sagin.ckm.csi import PerfectCSI
from sagin.config import load_config
from sagin.phy import kernels
from sagin.phy.channel import LowRankChannels, draw_fast_fading
from sagin.phy.link import slot_secrecy_rates
from sagin.phy.reference import slot_secrecy_rates_loop
from sagin.phy.scenario import build_scenario


def _setup(num_uavs: int, num_realizations: int, seed: int = 0):
    cfg = load_config(
        "paper",
        overrides=[
            f"scenario.uav.count={num_uavs}",
            f"scenario.channel.num_realizations={num_realizations}",
        ],
    ).scenario
    sc = build_scenario(cfg)
    rng = np.random.default_rng(seed)
    fading = draw_fast_fading(rng, sc)
    pos = sc.starts_m + np.array([200.0, 0.0])
    # Fill the BSs up to capacity in turn: GBS, ABS, LEO1, LEO2, ...
    caps = np.repeat(np.arange(sc.num_bs), sc.capacity)
    links = caps[:num_uavs].astype(np.int64)
    shifts = sc.ma_shifts_m[rng.integers(0, len(sc.ma_shifts_m), num_uavs)]
    ma = sc.ma_nominal_m[None] + shifts[:, None, :]
    return sc, pos, links, ma, fading


def _best_time(fn, repeats: int) -> float:
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--uavs", type=int, default=20)
    ap.add_argument("--realizations", type=int, default=100)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    sc, pos, links, ma, fading = _setup(args.uavs, args.realizations)

    vec = slot_secrecy_rates(sc, pos, links, ma, 0, fading, PerfectCSI(sc)).rate
    ref = slot_secrecy_rates_loop(sc, pos, links, ma, 0, fading)
    err = float(np.max(np.abs(vec - ref)))
    if err > 1e-6:
        raise SystemExit(f"vectorized and loop results differ by {err:.3g} bit/s/Hz")

    t_vec = _best_time(
        lambda: slot_secrecy_rates(sc, pos, links, ma, 0, fading, PerfectCSI(sc)), args.repeats
    )
    t_loop = _best_time(
        lambda: slot_secrecy_rates_loop(sc, pos, links, ma, 0, fading), max(1, args.repeats // 3)
    )
    ratio = t_loop / t_vec
    print(f"U={args.uavs} N_ff={args.realizations} links={np.bincount(links).tolist()}")
    print(f"max |vectorized - loop| = {err:.2e} bit/s/Hz")
    print(f"vectorized: {t_vec * 1e3:8.2f} ms/slot (best of {args.repeats})")
    print(f"per-UAV loop: {t_loop * 1e3:8.2f} ms/slot")
    print(f"speed-up: {ratio:.1f}x (target >= 20x): {'PASS' if ratio >= 20 else 'FAIL'}")

    expanded = _ExpandedCSI(sc)
    dense = slot_secrecy_rates(sc, pos, links, ma, 0, fading, source=expanded).rate
    err_d = float(np.max(np.abs(vec - dense)))
    t_dense = _best_time(
        lambda: slot_secrecy_rates(sc, pos, links, ma, 0, fading, source=expanded), args.repeats
    )
    print(
        f"expanded (M x K) matrices: {t_dense * 1e3:8.2f} ms/slot, max |path - expanded| = "
        f"{err_d:.2e}; path form {t_dense / t_vec:.1f}x faster"
    )

    # The compiled kernel (sagin.phy.kernels) against the NumPy path form it stands in for.
    figures = {
        "uavs": args.uavs,
        "realizations": args.realizations,
        "vectorized_ms": t_vec * 1e3,
        "loop_ms": t_loop * 1e3,
        "vectorized_vs_loop": ratio,
        "path_vs_expanded": t_dense / t_vec,
        "max_error_bit_s_hz": max(err, err_d),
    }
    if not kernels.ENABLED:
        print("compiled kernel: off (SAGIN_NUMBA=0 or numba missing); the times above are NumPy's")
        emit("bench_link", **figures, kernel_vs_numpy=None)
        return
    kernels.ENABLED = False
    try:
        numpy_rate = slot_secrecy_rates(sc, pos, links, ma, 0, fading, PerfectCSI(sc)).rate
        t_numpy = _best_time(
            lambda: slot_secrecy_rates(sc, pos, links, ma, 0, fading, PerfectCSI(sc)), args.repeats
        )
    finally:
        kernels.ENABLED = True
    err_k = float(np.max(np.abs(vec - numpy_rate)))
    print(
        f"NumPy path form (kernel off): {t_numpy * 1e3:8.2f} ms/slot, max |kernel - NumPy| = "
        f"{err_k:.2e}; compiled kernel {t_numpy / t_vec:.1f}x faster"
    )
    emit("bench_link", **figures, kernel_vs_numpy=t_numpy / t_vec)


class _ExpandOnTake(LowRankChannels):
    """Path-form channels whose served subset comes out as expanded matrices."""

    def take(self, index):  # type: ignore[override]
        return LowRankChannels.take(self, index).dense()


class _ExpandedCSI(PerfectCSI):
    """The true channel handed to the link layer as expanded (R, n, M, K) matrices."""

    def a2g_factors(self, bs, uav_positions_m, ma_positions_m, fading):  # type: ignore[override]
        return _ExpandOnTake(*super().a2g_factors(bs, uav_positions_m, ma_positions_m, fading))

    def a2s_factors(self, bs, slot, uav_positions_m):  # type: ignore[override]
        return super().a2s_factors(bs, slot, uav_positions_m).dense()


if __name__ == "__main__":
    main()
