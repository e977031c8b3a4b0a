"""SwarmEnv properties under hypothesis-drawn seeds, swarm sizes and policies.

Every episode runs through :class:`test_env.Checker`, which checks each slot's constraints
independently of the environment's counters (eqs. mobility_init_final, mobility_boundary,
mobility_collision, association_capacity, problem_c7, the MA region, the constant speed), the
masks (shape, no dimension all false), observations (in their spaces, float32, finite) and the
``info`` bookkeeping. The physics is the cheap :data:`test_env.CHEAP` variant (tiny A2S arrays,
one fast-fading realization): no constraint depends on it, and it keeps an episode ~0.1 s.

Scenario draws stay where the environment is expected to work: the paper's speed (20 m/s, so
no heading lattice lands exactly on a goal, see ``test_uav_on_its_goal_early_keeps_the_constant
_speed``) and its d_min = 3 m (larger d_min: ``test_crossing_paths_late_in_the_mission_u8_dmin10``).
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package), so envcheck imports directly.
from envcheck import (
    CHEAP,
    FAST,
    Checker,
    area_centre,
    assert_same_state,
    hyp,
    make_env,
    outward_targets,
    random_actions,
    random_policy,
    run_episode,
    segments,
    snapshot,
    steer,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.env.actions import InvalidActionError
from sagin.env.swarm import SwarmEnv


@functools.lru_cache(maxsize=64)
def env_for(
    overrides: tuple[str, ...],
    options: tuple[tuple[str, object], ...] = (),
    fast: tuple[str, ...] = CHEAP,
) -> SwarmEnv:
    """Envs are reused across examples: ``reset(seed=s)`` must make each episode independent."""
    return make_env(*overrides, fast=fast, **dict(options))


seeds = st.integers(0, 2**31 - 1)


# --------------------------------------------------------------------------------------
# Uniformly random masked actions
# --------------------------------------------------------------------------------------


@hyp(60)
@given(
    u=st.sampled_from([2, 3, 5, 8]),
    k=st.sampled_from([4, 6, 8, 12]),
    n_slots=st.sampled_from([25, 40]),
    ma_mode=st.sampled_from(["shift", "antenna"]),
    seed=seeds,
    policy_seed=seeds,
)
def test_random_masked_policy_keeps_every_constraint(u, k, n_slots, ma_mode, seed, policy_seed):
    env = env_for(
        (
            f"scenario.uav.count={u}",
            f"scenario.mission.num_headings={k}",
            f"scenario.mission.num_slots={n_slots}",
        ),
        (("ma_mode", ma_mode),),
    )
    run_episode(env, random_policy(policy_seed), seed=seed)


@hyp(6)
@given(u=st.sampled_from([2, 5]), ma_mode=st.sampled_from(["shift", "antenna"]), seed=seeds)
def test_random_masked_policy_full_physics(u, ma_mode, seed):
    """The same with the configured arrays (64-element A2S links) and 2 realizations."""
    env = env_for((f"scenario.uav.count={u}",), (("ma_mode", ma_mode),), FAST)
    run_episode(env, random_policy(seed), seed=seed)


# --------------------------------------------------------------------------------------
# Adversarial masked actions: one common target, outward headings, one common BS
# --------------------------------------------------------------------------------------

targets = st.one_of(
    st.just(("centre",)),
    st.just(("outward",)),
    st.tuples(st.just("uav"), st.integers(0, 7)),
    st.tuples(st.just("point"), st.floats(0, 500), st.floats(0, 500)),
)


def _target_fn(spec):
    if spec[0] == "centre":
        return area_centre
    if spec[0] == "outward":
        return outward_targets
    if spec[0] == "uav":
        return lambda e: e.positions[spec[1] % e.num_agents]
    return lambda e: np.array([spec[1], spec[2]])


@hyp(60)
@given(
    u=st.sampled_from([2, 5, 8]),
    target=targets,
    link=st.sampled_from([None, 0, 1, 2, 3]),
    caps=st.tuples(st.integers(1, 3), st.integers(1, 3), st.integers(1, 3)),
    seed=seeds,
)
def test_adversarial_policies_keep_every_constraint(u, target, link, caps, seed):
    """Every UAV takes the allowed heading closest to one common target (the centre, a UAV, a
    point) or towards its nearest edge, and asks one common BS whenever allowed; capacities
    are small (possibly fewer places than UAVs)."""
    env = env_for(
        (
            f"scenario.uav.count={u}",
            f"scenario.gbs.capacity={caps[0]}",
            f"scenario.abs.capacity={caps[1]}",
            f"scenario.leo.capacity={caps[2]}",
        ),
    )
    chk = run_episode(env, steer(_target_fn(target), random_policy(seed), link=link), seed=seed)
    places = caps[0] + caps[1] + 2 * caps[2]
    assert all(np.sum(links >= 0) <= places for links in chk.links)
    if link is not None:  # first slot: everyone asks ``link``, it keeps min(U, C) of them
        first = chk.links[0]
        assert np.sum(first == link) == min(u, env.scenario.capacity[link])


# --------------------------------------------------------------------------------------
# Unmasked actions under invalid_action="resolve", in every variant
# --------------------------------------------------------------------------------------


@hyp(40)
@given(
    u=st.sampled_from([2, 5, 8]),
    ma_mode=st.sampled_from(["shift", "antenna"]),
    trajectory=st.sampled_from(["learned", "straight"]),
    ma=st.sampled_from(["learned", "fixed"]),
    link=st.sampled_from(["learned", "gbs"]),
    seed=seeds,
)
def test_resolve_mode_turns_any_in_range_action_into_a_feasible_one(
    u, ma_mode, trajectory, ma, link, seed
):
    env = env_for(
        (f"scenario.uav.count={u}",),
        (
            ("ma_mode", ma_mode),
            ("trajectory", trajectory),
            ("ma", ma),
            ("link", link),
            ("invalid_action", "resolve"),
        ),
    )
    rng = np.random.default_rng(seed)
    nvec = env.action_space.nvec
    chk = run_episode(env, lambda e: rng.integers(0, nvec, size=(u, nvec.size)), seed=seed)
    sc = env.scenario
    for ma_pos, links in zip(chk.ma[1:], chk.links, strict=True):
        if ma == "fixed":
            np.testing.assert_array_equal(ma_pos, np.broadcast_to(sc.ma_nominal_m, ma_pos.shape))
        if link == "gbs":
            assert set(np.unique(links)) <= {-1, 0}
            assert np.sum(links == 0) == min(u, sc.capacity[0])
    if trajectory == "straight":
        p = np.array(chk.positions)
        np.testing.assert_allclose(p[..., 1], np.broadcast_to(sc.starts_m[:, 1], p.shape[:2]))


# --------------------------------------------------------------------------------------
# Per-antenna MA mode: all antennas on one point or on adjacent points
# --------------------------------------------------------------------------------------


@hyp(30)
@given(
    u=st.sampled_from([2, 5]),
    n=st.sampled_from([7, 11, 21]),
    pattern=st.sampled_from(["same", "block", "row"]),
    anchor=st.tuples(st.floats(0, 1), st.floats(0, 1)),
    seed=seeds,
)
def test_antennas_on_one_or_adjacent_grid_points(u, n, pattern, anchor, seed):
    env = env_for(
        (f"scenario.uav.count={u}", f"scenario.ma.grid_points_per_axis={n}"),
        (("ma_mode", "antenna"),),
    )
    m = env.scenario.config.ma.num_antennas
    r = min(int(anchor[0] * (n - 1)), n - 2)
    c = min(int(anchor[1] * (n - 1)), n - 2)
    g = r * n + c
    pts = {
        "same": [g] * m,
        "block": [g, g + 1, g + n, g + n + 1],
        "row": [r * n + min(c + j, n - 1) for j in range(m)],
    }[pattern][:m]
    rng = np.random.default_rng(seed)

    def policy(e: SwarmEnv) -> np.ndarray:
        a = random_actions(e, rng)
        a[:, 2:] = pts
        return a

    chk = run_episode(env, policy, seed=seed)
    if pattern == "same":
        assert all(i["overrides"]["ma_spacing"] == u * (m - 1) for i in chk.infos)


# --------------------------------------------------------------------------------------
# Seeding
# --------------------------------------------------------------------------------------


def _episode(env: SwarmEnv, seed: int, action_seed: int, slots: int):
    obs, _ = env.reset(seed=seed)
    policy = random_policy(action_seed)
    out = [obs["local"], obs["global"]]
    for _ in range(slots):
        obs, r, _, _, info = env.step(policy(env))
        out += [
            obs["local"],
            obs["global"],
            r,
            info["secrecy_rate_bps_hz"],
            info["energy_j"],
            info["see_swarm_bpj"],
            info["csi_acquisitions"],
            np.array(list(info["overrides"].values())),
        ]
    return out, env.history()


@hyp(20)
@given(
    u=st.sampled_from([2, 5]),
    ma_mode=st.sampled_from(["shift", "antenna"]),
    seed=seeds,
    other=seeds,
    action_seed=seeds,
)
def test_seeded_episodes_are_reproducible_and_seeds_matter(u, ma_mode, seed, other, action_seed):
    env = env_for((f"scenario.uav.count={u}",), (("ma_mode", ma_mode),))
    a, ha = _episode(env, seed, action_seed, 12)
    _episode(env, other, action_seed + 1, 3)  # something in between
    b, hb = _episode(env, seed, action_seed, 12)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    for key in ha:
        np.testing.assert_array_equal(ha[key], hb[key])
    if other != seed:  # same actions, another seed: other fast fading, other rewards
        env.reset(seed=seed)
        a0 = random_actions(env, np.random.default_rng(action_seed))  # slot-0 masks: geometry
        a0[:, 1] = other % 2  # the GBS or ABS: A2G links fade (the A2S LoS links do not)
        r1 = env.step(a0)[1]
        env.reset(seed=other)
        r2 = env.step(a0)[1]
        assert not np.array_equal(r1, r2)


# --------------------------------------------------------------------------------------
# Invalid actions
# --------------------------------------------------------------------------------------

bad_values = st.one_of(
    st.integers(-(2**40), -1).map(lambda v: ("int", v)),
    st.integers(0, 2**40).map(lambda v: ("over", v)),
    st.floats(-1e6, 1e6, allow_nan=False).filter(lambda v: v != round(v)).map(lambda v: ("f", v)),
    st.sampled_from([np.nan, np.inf, -np.inf]).map(lambda v: ("f", v)),
)


@hyp(80)
@given(
    u=st.sampled_from([2, 3, 5]),
    options=st.sampled_from(
        [(), (("link", "gbs"),), (("ma", "fixed"),), (("ma_mode", "antenna"),)]
    ),
    steps=st.integers(0, 4),
    where=st.tuples(st.integers(0, 7), st.integers(0, 7)),
    bad=bad_values,
    masked=st.booleans(),
    seed=seeds,
)
def test_invalid_actions_raise_and_change_nothing(u, options, steps, where, bad, masked, seed):
    env = env_for((f"scenario.uav.count={u}",), options)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        env.step(random_actions(env, rng))
    nvec = env.action_space.nvec
    a = random_actions(env, rng)
    i, d = where[0] % u, where[1] % nvec.size
    masks = env.action_masks()
    seg = segments(env)[d]
    forbidden = np.flatnonzero(~masks[i, seg])
    if masked and forbidden.size:  # in range but masked out (the default "raise")
        a[i, d] = forbidden[seed % forbidden.size]
        match = "masked"
    else:
        kind, v = bad
        if kind == "over":
            a[i, d] = nvec[d] + v
        elif kind == "int":
            a[i, d] = v
        else:
            a = a.astype(np.float64)
            a[i, d] = v
        match = None
    before = snapshot(env)
    with pytest.raises(InvalidActionError, match=match):
        env.step(a)
    assert_same_state(before, snapshot(env))
    # The env is still usable.
    chk = Checker(env)
    if env.slot < env.num_slots:
        env.step(random_actions(env, rng))
        chk.check_state()


@pytest.mark.parametrize(
    "corner",
    [
        dict(tx=-30.0, noise=-100.0, eta=60.0, k=-30.0, nf=30.0),  # the weakest link allowed
        dict(tx=100.0, noise=-220.0, eta=0.0, k=40.0, nf=0.0),  # the strongest
        dict(tx=100.0, noise=-100.0, eta=60.0, k=40.0, nf=0.0),
    ],
)
def test_every_allowed_physical_corner_gives_finite_rewards_and_observations(corner):
    from sagin.config import load_config
    from sagin.env.missions import random_policy
    from sagin.env.swarm import EnvOptions, SwarmEnv

    c = corner
    cfg = load_config(
        "quick",
        overrides=[
            "scenario.uav.count=2",
            "scenario.channel.num_realizations=2",
            *(f"scenario.{b}.tx_power_dbm={c['tx']}" for b in ("gbs", "abs", "leo")),
            f"scenario.channel.noise_psd_dbm_hz={c['noise']}",
            f"scenario.channel.eta_los_db={c['eta']}",
            f"scenario.channel.eta_nlos_db={c['eta']}",
            f"scenario.channel.rician_k_db={c['k']}",
            f"scenario.uav.noise_figure_db={c['nf']}",
            f"scenario.eve.noise_figure_db={c['nf']}",
        ],
    )
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    obs, _ = env.reset(seed=0)
    pol = random_policy(env.layout.nvec, seed=0)
    for _ in range(3):
        obs, r, *_ = env.step(pol(obs, env.action_masks()))
        assert np.all(np.isfinite(r)) and np.all(np.isfinite(obs["local"]))


def test_a_non_finite_reward_is_refused_with_its_slot_and_uav(monkeypatch):
    from sagin.config import load_config
    from sagin.env.missions import random_policy
    from sagin.env.swarm import EnvOptions, SwarmEnv
    from sagin.phy import link

    cfg = load_config(
        "quick", overrides=["scenario.uav.count=2", "scenario.channel.num_realizations=2"]
    )
    env = SwarmEnv(cfg, EnvOptions(csi="perfect"))
    obs, _ = env.reset(seed=0)
    real = env.csi.slot_rates

    def nan_rates(*a, **k):
        r = real(*a, **k)
        return link.SlotRates(r.rate * np.nan, r.sinr, r.eve_sinr)

    monkeypatch.setattr(env.csi, "slot_rates", nan_rates)
    with pytest.raises(FloatingPointError, match="slot 1: UAV 0 got a non-finite reward"):
        env.step(random_policy(env.layout.nvec)(obs, env.action_masks()))


_xy = st.tuples(st.floats(-50, 50, allow_nan=False), st.floats(-50, 50, allow_nan=False)).map(
    np.array
)


@settings(max_examples=200, deadline=None)
@given(_xy, _xy, _xy, _xy)
def test_closest_approach_is_the_minimum_over_the_slot(a0, a1, b0, b1):
    from sagin.env.resolver import closest_approach_m

    t = np.linspace(0.0, 1.0, 2001)[:, None]
    sampled = np.min(np.linalg.norm((a0 + t * (a1 - a0)) - (b0 + t * (b1 - b0)), axis=1))
    got = float(closest_approach_m(a0, a1, b0, b1))
    assert got <= sampled + 1e-9  # never above a sampled distance
    # and no further below than the sampling step allows (|d'| <= |dv|)
    dv = np.linalg.norm((a1 - a0) - (b1 - b0))
    assert got >= sampled - dv / 2000 - 1e-9
    assert got <= min(np.linalg.norm(a0 - b0), np.linalg.norm(a1 - b1)) + 1e-12
