"""A scripted mission over the physical model: straight lines, greedy links, nominal MAs.

Not one of the paper's methods: a transparent reference that runs the whole Sec. II model end
to end (ephemerides, channels, link layer, energy, SEE) without any learning. Each UAV flies
the straight line from its start to its goal at the uniform speed that lands it on the goal
at slot N; each slot, (UAV, BS) pairs are assigned greedily by the UAV's single-user ergodic
rate, honouring the capacities; the MA array stays at its nominal position.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from sagin import channel, link
from sagin.energy import propulsion_power_w, swarm_secrecy_energy_efficiency
from sagin.scenario import ABS, GBS, Scenario

__all__ = ["MissionResult", "greedy_links", "run_scripted_mission", "single_user_rates"]


class MissionResult(NamedTuple):
    """Outcome of one mission (N slots)."""

    rate: NDArray[np.float64]
    """(N, U) ergodic secrecy rates [bit/s/Hz]."""
    links: NDArray[np.int64]
    """(N, U) serving BS per slot (-1 = none)."""
    power_w: NDArray[np.float64]
    """(U,) propulsion power [W]."""
    see_bpj: float
    """Swarm SEE of P1 [bit/J]."""


def single_user_rates(
    scenario: Scenario,
    positions_m: NDArray[np.float64],
    ma_m: NDArray[np.float64],
    slot: int,
    fading: channel.FastFading,
) -> NDArray[np.float64]:
    """(U, B) ergodic rate of each UAV if it were the only UAV served by each BS [bit/s/Hz]."""
    cfg = scenario.config
    out = np.zeros((positions_m.shape[0], scenario.num_bs))
    elev = link.satellite_elevations_deg(scenario, slot, positions_m)
    for b in range(scenario.num_bs):
        if b in (GBS, ABS):
            h = channel.a2g_channels(scenario, b, positions_m, ma_m, fading.uav[b])
        else:
            h = channel.a2s_channels(scenario, b, slot, positions_m)
        g_eve = channel.eve_channel(scenario, fading.eve)[:, None, :] if b == GBS else None
        res = link.serve_users(
            h[:, :, None],
            float(scenario.tx_power_w[b]),
            scenario.uav_noise_w,
            cfg.link,
            g_eve,
            scenario.eve_noise_w,
        )
        out[:, b] = res.rate[..., 0].mean(axis=0)
        if b not in (GBS, ABS):
            out[:, b] *= elev[b - 2] >= cfg.leo.min_elevation_deg
    return out


def greedy_links(rates: NDArray[np.float64], capacity: NDArray[np.int64]) -> NDArray[np.int64]:
    """Assign (UAV, BS) pairs in decreasing rate order within the capacities; (U,) links."""
    u_count, _ = rates.shape
    links = np.full(u_count, -1, dtype=np.int64)
    load = np.zeros_like(capacity)
    for flat in np.argsort(-rates, axis=None, kind="stable"):
        u, b = divmod(int(flat), rates.shape[1])
        if links[u] == -1 and load[b] < capacity[b] and rates[u, b] > 0:
            links[u] = b
            load[b] += 1
    return links


def run_scripted_mission(scenario: Scenario, seed: int = 0, progress: bool = True) -> MissionResult:
    """Fly the scripted mission once on the true channel; fast fading seeded by ``seed``."""
    cfg = scenario.config
    n_slots = cfg.mission.num_slots
    rng = np.random.default_rng(seed)
    start, goal = scenario.starts_m, scenario.goals_m
    ma = np.broadcast_to(scenario.ma_nominal_m, (scenario.num_uavs, *scenario.ma_nominal_m.shape))
    speed = np.linalg.norm(goal - start, axis=-1) / cfg.mission.duration_s
    rates = np.zeros((n_slots, scenario.num_uavs))
    links = np.zeros((n_slots, scenario.num_uavs), dtype=np.int64)
    for n in tqdm(
        range(1, n_slots + 1), desc="scripted mission", unit="slot", disable=not progress
    ):
        pos = start + (goal - start) * (n / n_slots)
        fading = channel.draw_fast_fading(rng, scenario)
        links[n - 1] = greedy_links(
            single_user_rates(scenario, pos, ma, n, fading), scenario.capacity
        )
        rates[n - 1] = link.slot_secrecy_rates(
            scenario, pos, links[n - 1], ma, n, fading
        ).ergodic_rate()
    power = propulsion_power_w(speed, cfg.uav.propulsion)
    see = swarm_secrecy_energy_efficiency(rates, power, cfg.uav.bandwidth_hz, cfg.mission.slot_s)
    return MissionResult(rates, links, power, see)
