"""New blockers after the map was measured (``scenario.world_change.new_blockers``): the
geometry against closed forms, the direct path's loss, the map's old world, and refusals."""

from __future__ import annotations

import numpy as np
import pytest

from sagin.ckm.csi import PerfectCSI
from sagin.ckm.map import map_key
from sagin.config import ConfigError, load_config
from sagin.phy import channel
from sagin.phy.blockage import direct_path_blocked, direct_path_power_factor, shadowed_share
from sagin.phy.reference import slot_secrecy_rates_loop
from sagin.phy.scenario import build_scenario

BLOCKED = ("scenario.world_change.new_blockers=6",)


def _scenario(*sets: str):
    return build_scenario(load_config("quick", overrides=list(sets)).scenario)


# ------------------------------------------------------------------------- the geometry

TX = np.array([0.0, 0.0, 25.0])
RX = np.array([200.0, 0.0, 100.0])  # the line rises 0.375 m per m: 62.5 m at x = 100


@pytest.mark.parametrize(
    ("blocker", "blocked"),
    [
        ((100.0, 0.0, 10.0, 70.0), True),  # on the line, taller than it there (62.5 m)
        ((100.0, 0.0, 10.0, 55.0), False),  # on the line, lower: the line passes over
        # the line enters the disc at x = 90 (58.75 m) and leaves at x = 110: 58.75 m counts
        ((100.0, 0.0, 10.0, 59.0), True),
        ((100.0, 10.5, 10.0, 99.0), False),  # beside the line, 0.5 m clear
        ((100.0, 9.5, 10.0, 99.0), True),  # grazing it: 0.5 m inside
        ((250.0, 0.0, 10.0, 99.0), False),  # beyond the receiver
        ((-30.0, 0.0, 10.0, 99.0), False),  # behind the BS
    ],
)
def test_a_segment_through_a_cylinder_against_closed_forms(blocker, blocked):
    assert bool(direct_path_blocked(RX, TX, np.array([blocker]))) is blocked


def test_blockage_is_batched_over_receivers_and_any_blocker_blocks():
    b = np.array([[100.0, 0.0, 10.0, 70.0], [0.0, 150.0, 10.0, 70.0]])
    rx = np.array([[200.0, 0.0, 100.0], [0.0, 300.0, 100.0], [-200.0, 0.0, 100.0]])
    np.testing.assert_array_equal(direct_path_blocked(rx, TX, b), [True, True, False])
    np.testing.assert_array_equal(direct_path_blocked(rx, TX, np.zeros((0, 4))), [0, 0, 0])
    f = direct_path_power_factor(rx, TX, b, 20.0)
    np.testing.assert_allclose(f, [0.01, 0.01, 1.0])
    # receivers straight above the BS: the line never leaves the BS's column
    assert not direct_path_blocked(np.array([0.0, 0.0, 100.0]), TX, b)
    around = np.array([[0.0, 0.0, 10.0, 70.0]])  # a BS inside a blocker: its roof is above
    assert direct_path_blocked(np.array([0.0, 0.0, 100.0]), TX, around)


# --------------------------------------------------------------- the world and the map


def test_no_blockers_is_the_papers_world():
    sc = _scenario()
    assert sc.blockers_m.shape == (0, 4) and sc.as_mapped() is sc


def test_blockers_stand_clear_of_the_stations_and_the_map_is_the_old_world():
    base, aged = _scenario(), _scenario(*BLOCKED)
    b = aged.blockers_m
    assert b.shape == (6, 4) and not b.flags.writeable
    a, wc = aged.config.area, aged.config.world_change
    assert (b[:, 0] >= a.x_min_m).all() and (b[:, 0] <= a.x_max_m).all()
    np.testing.assert_array_equal(b[:, 2:], [[wc.blocker_radius_m, wc.blocker_height_m]] * 6)
    for xy in (*aged.a2g_positions_m[:, :2], *aged.eve_positions_m[:, :2]):
        assert np.all(np.hypot(*(b[:, :2] - xy).T) > b[:, 2])
    # the map was measured before they stood: the same key, an old world without them
    assert aged.mapped_blockers_m.shape == (0, 4)
    assert map_key(aged) == map_key(base)
    assert aged.as_mapped().blockers_m.shape == (0, 4)
    remapped = _scenario(*BLOCKED, "scenario.world_change.remap=true")
    np.testing.assert_array_equal(remapped.mapped_blockers_m, b)
    assert map_key(remapped) != map_key(base)
    other = _scenario(*BLOCKED, "scenario.world_change.seed=1")
    assert not np.array_equal(other.blockers_m, b)


def test_a_blocked_direct_path_loses_exactly_the_loss_and_nothing_else_changes():
    base, aged = _scenario(), _scenario(*BLOCKED, "scenario.world_change.blockage_loss_db=13")
    rng = np.random.default_rng(0)
    xy = rng.uniform(0.0, 500.0, (400, 2))
    shadowed = 0
    for bs in range(base.num_a2g):
        old = channel.a2g_paths(base, bs, xy)
        new = channel.a2g_paths(aged, bs, xy)
        blocked = direct_path_blocked(
            aged.uav_positions_3d(xy), aged.a2g_positions_m[bs], aged.blockers_m
        )
        shadowed += blocked.sum()
        ratio = new.power[:, 0] / old.power[:, 0]
        np.testing.assert_allclose(ratio[blocked], 10**-1.3, rtol=1e-12)
        np.testing.assert_array_equal(ratio[~blocked], 1.0)
        np.testing.assert_array_equal(new.power[:, 1:], old.power[:, 1:])
        np.testing.assert_array_equal(new.phase_length_m, old.phase_length_m)
        # the map's world is the old one
        mapped = channel.a2g_paths(aged.as_mapped(), bs, xy)
        np.testing.assert_array_equal(mapped.power, old.power)
    assert 0 < shadowed < 2 * len(xy)  # some positions are shadowed, not all


def test_the_slot_rates_with_blockers_match_the_per_uav_reference():
    """The batched link layer against the per-UAV loops of :mod:`sagin.phy.reference`, which
    test the segment by sampling it (not the closed form), with tall blockers that shadow
    some UAVs and Eve's GBS link."""
    sc = _scenario(
        "scenario.world_change.new_blockers=12",
        "scenario.world_change.blocker_height_m=90",
        "scenario.world_change.blocker_radius_m=40",
    )
    rng = np.random.default_rng(3)
    u = sc.num_uavs
    pos = rng.uniform(0.0, 500.0, (u, 2))
    links = rng.permutation(np.repeat(np.arange(sc.num_bs), sc.capacity))[:u]
    ma = sc.ma_nominal_m[None] + sc.ma_shifts_m[rng.integers(0, len(sc.ma_shifts_m), u), None]
    fading = channel.draw_fast_fading(rng, sc, 3)
    got = PerfectCSI(sc).slot_rates(pos, links, ma, 4, fading)
    ref = slot_secrecy_rates_loop(sc, pos, links, ma, 4, fading)
    np.testing.assert_allclose(got.rate, ref, rtol=1e-8, atol=1e-9)
    a2g = links < sc.num_a2g
    shadowed = [
        direct_path_blocked(sc.uav_positions_3d(pos[i]), sc.a2g_positions_m[b], sc.blockers_m)
        for i, b in enumerate(links)
        if a2g[i] and b >= 0
    ]
    assert any(shadowed), "the check needs a served UAV in a shadow"


@pytest.mark.parametrize(
    ("key", "value", "needs"),
    [
        ("new_blockers", "-1", ()),
        ("blocker_radius_m", "0", ()),
        ("blocker_height_m", "-5", ()),
        ("blockage_loss_db", "-3", ()),
        ("blocker_height_m", "150", BLOCKED),  # above the UAVs' 100 m
    ],
)
def test_bad_blockers_are_refused_by_key(key, value, needs):
    with pytest.raises(ConfigError, match=rf"scenario\.world_change\.{key}"):
        load_config("quick", overrides=[*needs, f"scenario.world_change.{key}={value}"])


def test_no_room_for_the_blockers_is_refused_by_key():
    cfg = load_config(
        "quick",
        overrides=[*BLOCKED, "scenario.world_change.blocker_radius_m=2000"],
    ).scenario
    with pytest.raises(ValueError, match=r"scenario\.world_change\.blocker_radius_m"):
        build_scenario(cfg)


def test_the_shadowed_share_of_one_blocker_against_its_polar_closed_form():
    """A BS at the area's corner, on the ground; one blocker as tall as the flight altitude,
    centred on the diagonal at d: the shadow at the altitude is the wedge of half-angle
    asin(r / d) around the diagonal beyond the disc's near edge rho(phi) = d cos(phi) -
    sqrt(r^2 - d^2 sin^2(phi)). In the square [0, L]^2 the wedge covers L^2 (1 - tan(45 deg -
    alpha)); the near part is the polar integral of rho^2 / 2."""
    from scipy.integrate import quad

    sets = ["scenario.gbs.position_m=[0.0, 0.0, 0.0]", "scenario.uav.altitude_m=100"]
    cfg = load_config("quick", overrides=sets).scenario
    side, d, r = cfg.area.x_max_m - cfg.area.x_min_m, 200.0, 25.0
    assert cfg.area.x_min_m == cfg.area.y_min_m == 0.0 and cfg.area.y_max_m == side
    blocker = [[d / np.sqrt(2), d / np.sqrt(2), r, 100.0]]
    alpha = np.arcsin(r / d)
    near, _err = quad(lambda p: 0.5 * (d * np.cos(p) - np.sqrt(r * r - (d * np.sin(p)) ** 2)) ** 2,
                      -alpha, alpha)  # fmt: skip
    expected = (side**2 * (1 - np.tan(np.pi / 4 - alpha)) - near) / side**2
    share = shadowed_share(cfg, grid_points=401, blockers_m=blocker)
    assert share[0] == pytest.approx(expected, rel=0.002)
    assert 0.0 <= share[1] < share[0]  # the ABS, elsewhere, sees less of it


def test_the_shadowed_share_grows_with_nested_blockers_and_is_zero_without():
    shares = []
    for n in (0, 2, 8, 32):
        cfg = load_config("swarm20", overrides=[f"scenario.world_change.new_blockers={n}"])
        shares.append(shadowed_share(cfg.scenario, grid_points=41))
    assert np.all(shares[0] == 0.0) and len(shares[0]) == 2  # the GBS and the ABS
    assert np.all(np.diff(np.array(shares), axis=0) >= 0)  # the draws are nested
    assert np.all(shares[-1] <= 1.0) and np.all(shares[-1] > shares[1])
