"""Scenarios beyond the paper's: several GBSs, ABSs and Eves (``scenario.extra_*``).

The paper's scenario (one of each) is the default and stays bit for bit as it was: its BS
indices, scatterers, fast-fading draws and CKM key do not move. With extra stations every
index comes from the scenario (``num_a2g``, ``first_satellite``, ``eavesdropped``), and the
batched link layer agrees with the independent per-UAV loops of :mod:`sagin.phy.reference`
against the strongest of several Eves.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sagin.ckm.csi import CKMCSI, PerfectCSI
from sagin.ckm.kriging import VariogramFit
from sagin.ckm.map import ChannelKnowledgeMap, map_key
from sagin.config import ConfigError, load_config
from sagin.env.actions import random_masked_actions
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.phy import channel, fading, link, secrecy
from sagin.phy.reference import slot_secrecy_rates_loop
from sagin.phy.scenario import build_scenario

ROOT = Path(__file__).resolve().parents[1]

EXTRA = (
    "scenario.extra_gbs=[{position_m: [400.0, 100.0, 25.0], carrier_hz: 3.5e9, capacity: 2}]",
    "scenario.extra_abs=[{position_m: [450.0, 450.0, 30.0], capacity: 3}]",
    "scenario.extra_eves=[{position_m: [380.0, 120.0, 1.5], noise_figure_db: 5.0}]",
)
"""A second GBS (with an Eve close to it), a second ABS and a second Eve."""


CHEAP = (
    "scenario.channel.num_realizations=2",
    "scenario.leo.array_shape=[2,2]",
    "scenario.uav.ula_elements=2",
)
"""A 2-element A2S link and 2 realizations: a cheap mission (no constraint depends on them)."""


@pytest.fixture(scope="module")
def multi():
    return build_scenario(load_config("paper", overrides=list(EXTRA)).scenario)


def test_indices_names_and_kinds_follow_the_configuration(multi, scenario):
    assert multi.names == ("GBS1", "GBS2", "ABS1", "ABS2", "LEO1", "LEO2")
    assert multi.a2g_kinds == ("gbs", "gbs", "abs", "abs")
    assert (multi.num_a2g, multi.first_satellite, multi.num_bs) == (4, 4, 6)
    assert multi.eavesdropped == (0, 1) and multi.num_eves == 2
    np.testing.assert_array_equal(multi.capacity, [8, 2, 8, 3, 8, 8])
    np.testing.assert_allclose(multi.carrier_hz[:4], [6.7e9, 3.5e9, 4.7e9, 4.7e9])
    # An extra ABS takes the ABS's defaults (uptilted, 4.7 GHz), not the GBS's.
    assert multi.a2g_configs[3].tilt_deg == scenario.config.abs.tilt_deg
    # The paper's scenario: GBS 0, ABS 1, satellites from 2, one Eve on the GBS.
    assert scenario.names == ("GBS", "ABS", "LEO1", "LEO2")
    assert (scenario.num_a2g, scenario.first_satellite, scenario.eavesdropped) == (2, 2, (0,))


def test_adding_stations_moves_none_of_the_paper_stations(multi, scenario):
    """The first GBS's and ABS's scatterers, and the satellites, are those of the paper's
    scenario; the CKM key of the paper's scenario is unchanged by the new (empty) keys."""
    np.testing.assert_array_equal(multi.scatterers_m[0], scenario.scatterers_m[0])
    np.testing.assert_array_equal(multi.scatterers_m[2], scenario.scatterers_m[1])
    assert not np.array_equal(multi.scatterers_m[1], multi.scatterers_m[0])
    np.testing.assert_array_equal(multi.sat_positions_m, scenario.sat_positions_m)
    np.testing.assert_array_equal(multi.eve_positions_m[0], scenario.eve_position_m)
    assert map_key(multi) != map_key(scenario)
    # The key of a map covers the stations only: a third Eve or more UAVs do not change it.
    more = build_scenario(
        load_config(
            "paper", overrides=[*EXTRA[:2], "scenario.uav.count=5", "scenario.extra_eves=[]"]
        ).scenario
    )
    assert map_key(more) == map_key(multi)


def test_fast_fading_draws_of_the_paper_scenario_are_unchanged(scenario):
    """One Eve on one GBS: the (E, G, R, L) Eve fading holds the numbers the (R, L) draw
    gave, and the A2G factors keep their (2, R, U, L) draw."""
    f = channel.draw_fast_fading(np.random.default_rng(5), scenario, num_realizations=3)
    rng = np.random.default_rng(5)
    u, L = scenario.num_uavs, scenario.config.channel.num_paths
    k = scenario.config.channel.rician_k_db
    uav = fading.rician_fading(rng, (2, 3, u, L), k)
    eve = fading.rician_fading(rng, (3, L), k)
    np.testing.assert_array_equal(f.uav, uav)
    np.testing.assert_array_equal(f.eve[0, 0], eve)
    assert f.eve.shape == (1, 1, 3, L) and f.num_realizations == 3


@pytest.mark.parametrize("seed", [0, 1])
def test_slot_rates_match_the_reference_loops_with_several_stations_and_eves(multi, seed):
    """Batched link layer (the strongest Eve per GBS link) against the per-UAV loops."""
    rng = np.random.default_rng(seed)
    u = multi.num_uavs
    pos = rng.uniform(0.0, 500.0, (u, 2))
    cap = multi.capacity.copy()
    cap[:2] -= 1  # one place on each GBS is taken below: both GBSs serve
    rest = rng.permutation(np.repeat(np.arange(multi.num_bs), cap))[: u - 2]
    links = rng.permutation(np.concatenate([[0, 1], rest]))
    ma = multi.ma_nominal_m[None] + multi.ma_shifts_m[rng.integers(0, 9, u)][:, None]
    fading = channel.draw_fast_fading(rng, multi, num_realizations=4)
    assert fading.uav.shape[0] == 4 and fading.eve.shape[:2] == (2, 2)
    got = PerfectCSI(multi).slot_rates(pos, links, ma, 3, fading)
    ref = slot_secrecy_rates_loop(multi, pos, links, ma, 3, fading)
    np.testing.assert_allclose(got.rate, ref, rtol=1e-8, atol=1e-9)
    assert np.all(got.eve_sinr[:, links >= 2] == 0)  # ABSs and satellites: no Eve
    assert np.any(got.eve_sinr[:, links == 1] > 0)


def test_the_strongest_eve_sets_the_secrecy_rate(multi):
    """Non-colluding Eves: Eve's SINR is the larger of each Eve's alone, the secrecy rate the
    smaller of the two rates against each Eve alone."""
    rng = np.random.default_rng(3)
    u = multi.num_uavs
    pos = np.clip(rng.normal([400.0, 100.0], 40.0, (u, 2)), 0.0, 500.0)
    links = np.full(u, -1)
    links[:2] = 1  # two UAVs near GBS2
    ma = np.broadcast_to(multi.ma_nominal_m, (u, *multi.ma_nominal_m.shape))
    fading = channel.draw_fast_fading(rng, multi, num_realizations=4)
    both = PerfectCSI(multi).slot_rates(pos, links, ma, 0, fading)

    def alone(e: int) -> link.SlotRates:
        sc = dataclasses.replace(
            multi,
            eve_positions_m=multi.eve_positions_m[e : e + 1],
            eve_noises_w=multi.eve_noises_w[e : e + 1],
        )
        own = fading._replace(eve=fading.eve[e : e + 1])
        return PerfectCSI(sc).slot_rates(pos, links, ma, 0, own)

    first, second = alone(0), alone(1)
    # (several Eves take the NumPy link layer, one Eve the compiled kernel: rounding apart)
    np.testing.assert_allclose(
        both.eve_sinr, np.maximum(first.eve_sinr, second.eve_sinr), rtol=1e-9
    )
    np.testing.assert_allclose(
        both.rate, np.minimum(first.rate, second.rate), rtol=1e-9, atol=1e-12
    )
    assert np.any(second.eve_sinr[:, :2] > first.eve_sinr[:, :2])  # each Eve matters somewhere
    assert np.any(first.eve_sinr[:, :2] > second.eve_sinr[:, :2])
    g = channel.eve_channels(multi, 1, fading.eve)  # (E, R, K)
    w = np.linalg.qr(rng.normal(size=(16, 2)) + 0j)[0][None]
    np.testing.assert_array_equal(
        secrecy.strongest_eve_sinr(g, w, np.ones(2), multi.eve_noises_w),
        np.maximum(
            secrecy.eve_sinr(g[0], w, np.ones(2), float(multi.eve_noises_w[0])),
            secrecy.eve_sinr(g[1], w, np.ones(2), float(multi.eve_noises_w[1])),
        ),
    )


def _exact_map(scenario) -> ChannelKnowledgeMap:
    from sagin.ckm.features import path_features

    g = np.linspace(0.0, 500.0, 26)
    xx, yy = np.meshgrid(g, g)
    pts = np.stack([xx, yy], -1)
    feats = np.stack(
        [
            np.moveaxis(path_features(channel.a2g_paths(scenario, bs, pts)), -1, 0)
            for bs in range(scenario.num_a2g)
        ]
    )
    fits = tuple(
        tuple(VariogramFit("constant", (0.0,), 0.0) for _ in range(feats.shape[1]))
        for _ in range(scenario.num_a2g)
    )
    return ChannelKnowledgeMap(
        g, g, feats, scenario.config.channel.num_paths, map_key(scenario), "test", fits
    )


def test_a_map_covers_every_a2g_station_and_round_trips(multi, tmp_path):
    ckm = _exact_map(multi)
    assert ckm.num_stations == 4
    path = ckm.save(tmp_path / "map.npz")
    loaded = ChannelKnowledgeMap.load(path, multi)
    np.testing.assert_array_equal(loaded.features, ckm.features)
    pos = np.array([[120.0, 330.0], [410.0, 95.0]])
    cand = multi.ma_nominal_m[None] + multi.ma_shifts_m[:, None, :]
    g_map = CKMCSI(multi, loaded).candidate_gains(pos, 2, cand, agents=[])
    g_true = PerfectCSI(multi).candidate_gains(pos, 2, cand, agents=[])
    assert g_map.shape == (2, 6, 9)
    np.testing.assert_array_equal(g_map[:, 4:], g_true[:, 4:])
    assert np.max(np.abs(10 * np.log10(g_map[:, :4] / g_true[:, :4]))) < 0.5


def test_a_swarm_flies_a_mission_with_every_station_in_use():
    cfg = load_config("quick", overrides=[*EXTRA, *CHEAP])
    env = SwarmEnv(cfg, EnvOptions(csi="perfect", eve_feature=True))
    sc = env.scenario
    obs, _ = env.reset(seed=1)
    assert env.action_space.nvec[1] == 6 and env.action_masks().shape[1] == sum(env.layout.nvec)
    shapes = {k: (sc.num_uavs, *space.shape) for k, space in env.observation_space.items()}
    assert {k: v.shape for k, v in obs.items()} == shapes
    assert env.eve_margins(env.positions, env.ma_positions).shape == (sc.num_uavs, 2)
    rng = np.random.default_rng(0)
    used = set()
    for _ in range(cfg.scenario.mission.num_slots):
        obs, reward, term, trunc, info = env.step(
            random_masked_actions(env.action_masks(), env.layout.nvec, rng)
        )
        assert np.all(np.isfinite(reward)) and all(np.all(np.isfinite(v)) for v in obs.values())
        assert np.all(np.bincount(env.links[env.links >= 0], minlength=6) <= sc.capacity)
        assert not any(info["violations"].values()), info["violations"]
        used |= set(env.links.tolist())
        if np.all(term) or np.all(trunc):
            break
    assert env.slot == cfg.scenario.mission.num_slots and len(used - {-1}) >= 4


def test_ao_joint_plans_with_several_stations():
    from sagin.baselines.ao.policy import evaluate_ao, get_ao_variant

    cfg = load_config("quick", overrides=[*EXTRA, *CHEAP, "scenario.mission.num_slots=30"])
    res, counters = evaluate_ao(cfg, get_ao_variant("ao-joint-csi"), 1)
    assert np.isfinite(res.see_bpj[0]) and res.see_bpj[0] > 0
    assert counters["acquisitions_per_mission"] > 0


@pytest.mark.parametrize(
    ("override", "key"),
    [
        ("scenario.extra_gbs=[{capacity: 0}]", "scenario.extra_gbs[0].capacity"),
        ("scenario.extra_abs=[{position_m: [1, 1, 500]}]", "scenario.extra_abs[0].position_m[2]"),
        ("scenario.extra_eves=[{position_m: [9000, 0, 1]}]", "scenario.extra_eves[0].position_m"),
        ("scenario.extra_gbs=[{colour: red}]", "scenario.extra_gbs[0].colour"),
        ("scenario.extra_gbs={capacity: 2}", "scenario.extra_gbs"),
    ],
)
def test_bad_extra_stations_name_their_key(override, key):
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        load_config("quick", overrides=[override])


def test_train_cli_refuses_a_bad_extra_station_in_one_line(tmp_path):
    proc = subprocess.run(
        [
            sys.executable,
            str(ROOT / "train.py"),
            "--profile",
            "quick",
            "--logdir",
            str(tmp_path),
            "--set",
            "scenario.extra_gbs=[{capacity: 0}]",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "scenario.extra_gbs[0].capacity" in proc.stderr and "Traceback" not in proc.stderr
    assert not any(tmp_path.iterdir())


def test_the_paper_scenario_keeps_its_map_key(scenario):
    """The map key of the paper's scenario names the same cache file as before the extra
    stations existed (pinned: the key the maps of the committed runs were built under)."""
    assert map_key(scenario) == "968985320a22f61a"


def test_the_scenario_figure_shows_every_station_and_eve(multi, tmp_path):
    import matplotlib

    matplotlib.use("Agg")
    from sagin.plots.render import link_colors, plot_scenario

    colors = link_colors(multi)
    assert len({colors[b] for b in range(multi.num_bs)}) == multi.num_bs  # one colour each
    png = plot_scenario(multi, tmp_path / "scenario.png", grid_points_per_axis=11)
    assert png.is_file() and png.stat().st_size > 10_000
