"""A straightforward per-UAV, per-realization implementation of one slot's secrecy rates.

Written independently of the batched code in :mod:`sagin.phy.channel` and :mod:`sagin.phy.link`
(one matrix at a time, Python loops over realizations, base stations and UAVs, the paper's
equations spelled out). It is the reference the vectorized path is tested against and the
baseline of ``benchmarks/bench_link.py``; it is far too slow for the environment.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from sagin.phy.fading import FastFading
from sagin.phy.scenario import Scenario

__all__ = ["slot_secrecy_rates_loop"]


def _steer(u: NDArray[np.float64], pos: NDArray[np.float64], wl: float) -> NDArray[np.complex128]:
    return np.array([np.exp(-2j * math.pi / wl * float(u @ t)) for t in pos])


def _blocked(
    tx: NDArray[np.float64], rx: NDArray[np.float64], blockers: NDArray[np.float64]
) -> bool:
    """Whether the segment tx-rx passes through a blocker cylinder, by sampling it finely (the
    batched code solves the intersection in closed form)."""
    points = tx + np.linspace(0.0, 1.0, 4001)[:, None] * (rx - tx)  # 4001 points on it
    for x, y, r, h in blockers:
        if np.any((np.hypot(points[:, 0] - x, points[:, 1] - y) <= r) & (points[:, 2] <= h)):
            return True
    return False


def _a2g_matrix(
    scenario: Scenario,
    b: int,
    rx: NDArray[np.float64],
    rx_elems: NDArray[np.float64],
    fading: NDArray[np.complex128],
) -> NDArray[np.complex128]:
    """One receiver's channel (M x K) from A2G BS ``b`` for one realization."""
    ch = scenario.config.channel
    wl = float(scenario.wavelength_m[b])
    tx = scenario.a2g_positions_m[b]
    d = float(np.linalg.norm(rx - tx))
    theta = math.degrees(math.atan2(abs(rx[2] - tx[2]), math.hypot(rx[0] - tx[0], rx[1] - tx[1])))
    p_los = 1.0 / (1.0 + ch.los_a * math.exp(-ch.los_b * (theta - ch.los_a)))
    pl_db = (
        20 * math.log10(4 * math.pi * d / wl) + p_los * ch.eta_los_db + (1 - p_los) * ch.eta_nlos_db
    )
    beta = 10 ** (-pl_db / 10)
    paths = [(tx, rx, d)]  # (departure point target, arrival origin, length)
    for s in scenario.scatterers_m[b]:
        paths.append((s, s, float(np.linalg.norm(s - tx) + np.linalg.norm(rx - s))))
    h = np.zeros((rx_elems.shape[0], scenario.a2g_elements_m[b].shape[0]), np.complex128)
    for li, (via_tx, via_rx, length) in enumerate(paths):
        if li == 0:
            u_t = (rx - tx) / d
            u_r = u_t
            power = p_los if len(paths) > 1 else 1.0
            if _blocked(tx, rx, scenario.blockers_m):  # world_change.new_blockers
                power *= 10 ** (-scenario.config.world_change.blockage_loss_db / 10)
        else:
            u_t = (via_tx - tx) / np.linalg.norm(via_tx - tx)
            u_r = (rx - via_rx) / np.linalg.norm(rx - via_rx)
            power = (1 - p_los) / (len(paths) - 1)
        alpha = math.sqrt(power) * np.exp(-2j * math.pi * length / wl) * fading[li]
        a_r = _steer(u_r, rx_elems, wl)
        a_t = _steer(u_t, scenario.a2g_elements_m[b], wl)
        h += alpha * np.outer(a_r, np.conj(a_t))
    return math.sqrt(beta) * h


def _a2s_matrix(
    scenario: Scenario, b: int, slot: int, rx: NDArray[np.float64]
) -> NDArray[np.complex128]:
    s = b - scenario.first_satellite
    wl = float(scenario.wavelength_m[b])
    q = scenario.sat_positions_m[s, slot]
    d = float(np.linalg.norm(rx - q))
    u = (rx - q) / d
    beta = 10 ** (
        -(20 * math.log10(4 * math.pi * d / wl) + scenario.config.channel.eta_los_db) / 10
    )
    a_s = _steer(u, scenario.sat_elements_m[s, slot], wl)
    a_u = _steer(u, scenario.uav_ula_m, wl)
    return math.sqrt(beta) * np.exp(-2j * math.pi * d / wl) * np.outer(a_u, np.conj(a_s))


def slot_secrecy_rates_loop(
    scenario: Scenario,
    uav_positions_m: NDArray[np.float64],
    links: NDArray[np.int64],
    ma_positions_m: NDArray[np.float64],
    slot: int,
    fading: FastFading,
) -> NDArray[np.float64]:
    """(R, U) secrecy rates [bit/s/Hz], as :func:`sagin.phy.link.slot_secrecy_rates` returns.

    One function longer than the project's usual on purpose: the oracle spells the slot out
    top to bottom, loop by loop (realization, BS, served UAV), in the order of the paper's
    equations (SVD effective channels, RZF, MMSE or SVD combining, SINR, Eve, secrecy rate), so
    that a reader checks it against the paper in one pass. Helpers would give it the structure
    of the batched code it is meant to be independent of.
    """
    cfg = scenario.config
    r_count = fading.num_realizations
    u_count = len(links)
    out = np.zeros((r_count, u_count))
    sigma2 = scenario.uav_noise_w
    for r in range(r_count):
        for b in range(scenario.num_bs):
            served = [u for u in range(u_count) if links[u] == b]
            if not served:
                continue
            n = len(served)
            p_user = float(scenario.tx_power_w[b]) / n
            hs = []
            for u in served:
                rx = np.array([*uav_positions_m[u], scenario.uav_altitude_m])
                if b < scenario.num_a2g:
                    elems = np.array([[x, y, 0.0] for x, y in ma_positions_m[u]])
                    hs.append(_a2g_matrix(scenario, b, rx, elems, fading.uav[b, r, u]))
                else:
                    hs.append(_a2s_matrix(scenario, b, slot, rx))
            # SVD effective channels, then RZF over them (MMSE regularization).
            rows = []
            for h in hs:
                uu, _, _ = np.linalg.svd(h)
                rows.append(np.conj(uu[:, 0]) @ h)
            heff = np.array(rows)
            alpha = (
                n * sigma2 / float(scenario.tx_power_w[b])
                if cfg.link.rzf_regularization == "mmse"
                else 0.0
            )
            w = np.conj(heff.T) @ np.linalg.inv(heff @ np.conj(heff.T) + alpha * np.eye(n))
            w = w / np.linalg.norm(w, axis=0, keepdims=True)
            g_es = []  # one row channel per Eve where the Eves listen (the GBSs)
            if b in scenario.eavesdropped:
                g = scenario.eavesdropped.index(b)
                for e, eve in enumerate(scenario.eve_positions_m):
                    f_e = fading.eve[e, g, r]
                    g_es.append(_a2g_matrix(scenario, b, eve, np.zeros((1, 3)), f_e)[0])
            for i, u in enumerate(served):
                h = hs[i]
                g_own = h @ w[:, i]
                if cfg.link.combining == "mmse":
                    q = sigma2 * np.eye(h.shape[0], dtype=complex)
                    for k in range(n):
                        if k != i:
                            g = h @ w[:, k]
                            q += p_user * np.outer(g, np.conj(g))
                    v = np.linalg.solve(q, g_own)
                else:
                    uu, _, _ = np.linalg.svd(h)
                    v = uu[:, 0]
                v = v / np.linalg.norm(v)
                desired = p_user * abs(np.conj(v) @ g_own) ** 2
                interf = sum(
                    p_user * abs(np.conj(v) @ (h @ w[:, k])) ** 2 for k in range(n) if k != i
                )
                rate = math.log2(1 + desired / (interf + sigma2))
                eve_rates = [0.0]
                for g_e, noise_e in zip(g_es, scenario.eve_noises_w, strict=False):
                    e_des = p_user * abs(g_e @ w[:, i]) ** 2
                    e_int = sum(p_user * abs(g_e @ w[:, k]) ** 2 for k in range(n) if k != i)
                    eve_rates.append(math.log2(1 + e_des / (e_int + float(noise_e))))
                if g_es:  # against the strongest Eve
                    rate = max(rate - max(eve_rates), 0.0)
                if b >= scenario.first_satellite:
                    q_s = scenario.sat_positions_m[b - scenario.first_satellite, slot]
                    rx = np.array([*uav_positions_m[u], scenario.uav_altitude_m])
                    if q_s[2] - rx[2] <= 0:
                        rate = 0.0
                out[r, u] = rate
    return out
