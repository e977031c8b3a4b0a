"""The dynamics (sagin.env.dynamics) and the joint resolver (sagin.env.resolver) on their own:
masks and plans from a SwarmState, and the constraints each resolver guarantees."""

from __future__ import annotations

import numpy as np
import pytest

# pytest puts tests/ on sys.path (rootdir conftest, no package).
from envcheck import make_env

from sagin.env import resolver as rs
from sagin.env.actions import random_masked_actions
from sagin.env.dynamics import Dynamics, SwarmState

LO, HI = np.array([0.0, 0.0]), np.array([1000.0, 1000.0])


def test_collision_resolution_keeps_d_min_and_moves_only_the_conflicting():
    """Two UAVs proposing the same point: one keeps it, the other is moved at most one step,
    d_min apart, inside the area and with its goal reachable."""
    pos = np.array([[100.0, 500.0], [140.0, 500.0], [500.0, 100.0]])
    proposed = np.array([[120.0, 500.0], [120.0, 500.0], [500.0, 120.0]])
    goals = np.array([[900.0, 500.0], [900.0, 520.0], [500.0, 900.0]])
    nxt, changed = rs.resolve_collisions(pos, proposed, goals, 3, 60, 20.0, 10.0, LO, HI)
    d = np.linalg.norm(nxt[:, None] - nxt[None], axis=-1)[np.triu_indices(3, 1)]
    assert d.min() >= 10.0 - 1e-6
    assert changed.sum() == 1 and not changed[2]
    np.testing.assert_array_equal(nxt[~changed], proposed[~changed])
    moved = int(np.flatnonzero(changed)[0])
    assert np.linalg.norm(nxt[moved] - pos[moved]) == pytest.approx(20.0)
    assert np.all(np.linalg.norm(nxt - goals, axis=-1) <= (60 - 3 - 1) * 20.0 + 1e-6)


def test_collision_resolution_without_conflict_changes_nothing():
    pos = np.array([[100.0, 100.0], [300.0, 300.0]])
    proposed = pos + 20.0
    nxt, changed = rs.resolve_collisions(pos, proposed, pos + 500, 0, 60, 20.0, 10.0, LO, HI)
    np.testing.assert_array_equal(nxt, proposed)
    assert not changed.any()


def test_capacity_keeps_incumbents_then_the_strongest_and_reassigns_the_rest():
    requested = np.array([0, 0, 0, 1])
    prev = np.array([-1, 0, -1, -1])
    gains = np.array([[5.0, 1.0], [1.0, 1.0], [3.0, 2.0], [1.0, 1.0]])
    capacity = np.array([2, 2])
    allowed = np.ones((4, 2), bool)
    links, changed = rs.resolve_capacity(requested, prev, gains, capacity, allowed)
    np.testing.assert_array_equal(links, [0, 0, 1, 1])  # UAV 1 incumbent, UAV 0 strongest
    np.testing.assert_array_equal(changed, [False, False, True, False])
    links, _ = rs.resolve_capacity(requested, prev, gains, capacity, allowed, reassign=False)
    np.testing.assert_array_equal(links, [0, 0, -1, 1])
    assert np.all(np.bincount(links[links >= 0], minlength=2) <= capacity)


def test_ma_spacing_is_restored_on_the_grid():
    n = 5
    axis = np.linspace(-1.0, 1.0, n)
    grid = np.stack(np.meshgrid(axis, axis, indexing="ij"), -1).reshape(-1, 2)  # pitch 0.5
    wanted = np.array([[12, 12, 13, 7], [0, 4, 20, 24]])  # UAV 0 crowded, UAV 1 already apart
    idx, moved = rs.resolve_ma_spacing(wanted, grid, 0.9)
    for row in grid[idx]:
        d = np.linalg.norm(row[:, None] - row[None], axis=-1)[np.triu_indices(4, 1)]
        assert d.min() >= 0.9 - 1e-9
    np.testing.assert_array_equal(idx[1], wanted[1])
    assert moved == int(np.sum(idx != wanted)) > 0


@pytest.fixture(scope="module")
def env():
    return make_env()


def test_dynamics_masks_and_plans_agree_with_the_environment(env):
    """The env's masks and preview are its Dynamics' of its SwarmState."""
    env.reset(seed=1)
    d = env.dynamics
    assert isinstance(d, Dynamics)
    rng = np.random.default_rng(0)
    for _ in range(5):
        s = SwarmState(env.slot, env.positions, env.links, env.load, env.ma_index, env.ma_positions)
        m = d.masks(s)
        np.testing.assert_array_equal(m.masks, env.action_masks())
        a = random_masked_actions(m.masks, env.layout.nvec, rng)
        plan = d.plan(s, m, a, acquire=False)
        prev = env.preview(a)
        for got, want in zip(plan, prev, strict=True):
            if isinstance(got, np.ndarray):
                np.testing.assert_array_equal(got, want)
        env.step(a)
        np.testing.assert_array_equal(env.positions, plan.positions_m)
        np.testing.assert_array_equal(env.links, plan.links)


def test_constraints_hold_after_every_plan(env):
    """Every plan of random masked actions over a mission keeps every constraint."""
    env.reset(seed=2)
    rng = np.random.default_rng(2)
    d = env.dynamics
    sc = env.scenario
    zero = dict.fromkeys(
        ("boundary", "collision", "capacity", "ma_region", "ma_spacing", "arrival"), 0
    )
    while env.slot < env.num_slots:
        s = SwarmState(env.slot, env.positions, env.links, env.load, env.ma_index, env.ma_positions)
        m = d.masks(s)
        a = random_masked_actions(m.masks, env.layout.nvec, rng)
        plan = d.plan(s, m, a, acquire=False)
        after = s._replace(
            slot=s.slot + 1,
            positions_m=plan.positions_m,
            links=plan.links,
            ma_index=plan.ma_index,
            ma_positions_m=plan.ma_positions_m,
        )
        assert d.constraint_violations(after) == zero
        assert np.all(plan.flown_m <= env.step_m + 1e-9)
        assert np.all(np.bincount(plan.links[plan.links >= 0], minlength=sc.num_bs) <= sc.capacity)
        env.step(a)


def test_the_last_slot_lands_every_uav_on_its_goal(env):
    env.reset(seed=3)
    rng = np.random.default_rng(3)
    while env.slot < env.num_slots - 1:
        env.step(random_masked_actions(env.action_masks(), env.layout.nvec, rng))
    s = SwarmState(env.slot, env.positions, env.links, env.load, env.ma_index, env.ma_positions)
    m = env.dynamics.masks(s)
    assert np.all(m.masks[:, : env.layout.num_headings].sum(axis=1) == 1)
    a = random_masked_actions(m.masks, env.layout.nvec, rng)
    plan = env.dynamics.plan(s, m, a, acquire=False)
    np.testing.assert_array_equal(plan.positions_m, env.scenario.goals_m)
