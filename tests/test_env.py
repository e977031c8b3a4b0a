"""SwarmEnv (Sec. II-C constraints, Sec. IV-B masks, resolver and reward): example-based tests.

Every constraint is checked independently of the environment's own counters
(``info["violations"]`` must be zero as well, but it is not what the tests rely on): from
``env.positions``, ``env.links``, ``env.ma_positions``, ``env.history()`` and the scenario's
area, goals, capacities, ``d_min``, MA region half-width and minimum MA spacing:

* eq. mobility_init_final: starts at ``q_ini``, exactly on ``q_fin`` after slot N, and the goal
  stays reachable at the constant speed, ``||q[n] - q_fin|| <= (N - n) v delta_D``;
* eq. mobility_speed: every flown step is exactly ``v delta_D`` long, except the landing
  (``<= v delta_D``, the documented deviation of ``sagin.env.actions``);
* eq. mobility_boundary, eq. mobility_collision, eq. association_capacity, eq. problem_c7 and
  the MA region ``[-D, D]^2``.

:class:`Checker` is shared with ``test_env_properties.py``. Environments use the ``quick``
profile (5 UAVs) and ``csi="perfect"``; where the physics does not matter they use the cheap
:data:`CHEAP` overrides, the physics checks use :data:`FAST`. The paper-size runs (U = 20,
N = 40, N_ff = 2) are marked ``slow``.
"""

from __future__ import annotations

import dataclasses
import itertools
import warnings
from collections.abc import Callable

import numpy as np
import pytest

from sagin.ckm.csi import PerfectCSI
from sagin.config import ConfigError, load_config
from sagin.env.actions import InvalidActionError
from sagin.env.swarm import EnvOptions, SwarmEnv
from sagin.phy.energy import propulsion_power_w
from sagin.phy.link import satellite_elevations_deg
from sagin.phy.scenario import GBS

FAST = ("scenario.channel.num_realizations=2",)
"""The physical model as configured, with 2 fast-fading realizations."""
CHEAP = (
    "scenario.channel.num_realizations=1",
    "scenario.leo.array_shape=[2,2]",
    "scenario.uav.ula_elements=2",
)
"""The default of :func:`make_env`: a 2-element A2S link makes LEO service cheap (the
64 x 64 SVDs dominate a step); no constraint depends on the array sizes."""
TOL_M = 1e-6
"""Geometric tolerance of the independent checks [m] (the env's own TOL_M)."""
RESERVE_M = 2.0
"""Slack the heading masks keep beyond d_min: r = 2 m + d_min (sagin.env.actions docstring)."""
MA_TOL_M = 1e-9
"""MA geometry is exact up to rounding [m]."""
OVERRIDE_KEYS = ("heading", "collision", "link", "unserved", "ma_spacing", "invalid")
VIOLATION_KEYS = ("boundary", "collision", "capacity", "ma_region", "ma_spacing", "arrival")
Policy = Callable[[SwarmEnv], np.ndarray]


def make_env(*overrides: str, profile: str = "quick", fast: tuple[str, ...] = CHEAP, **options):
    """A SwarmEnv of ``profile`` with ``overrides``; ``options`` go to EnvOptions."""
    cfg = load_config(profile, overrides=[*fast, *overrides])
    return SwarmEnv(cfg, EnvOptions(**{"csi": "perfect", **options}))


def segments(env: SwarmEnv) -> list[slice]:
    """Slices of each action dimension in the flattened (U, sum(nvec)) mask."""
    edges = np.concatenate([[0], np.cumsum(env.action_space.nvec)])
    return [slice(int(a), int(b)) for a, b in itertools.pairwise(edges)]


def random_actions(env: SwarmEnv, rng: np.random.Generator) -> np.ndarray:
    """Uniformly random allowed sub-actions (UAV-major, dimension-minor draw order)."""
    m = env.action_masks()
    return np.array(
        [[rng.choice(np.flatnonzero(m[u, s])) for s in segments(env)] for u in range(len(m))],
        dtype=np.int64,
    )


def random_policy(seed: int) -> Policy:
    rng = np.random.default_rng(seed)
    return lambda env: random_actions(env, rng)


def heading_towards(env: SwarmEnv, u: int, vec: np.ndarray) -> int:
    """The allowed heading of UAV ``u`` closest in angle to ``vec`` (first allowed if 0)."""
    k = int(env.action_space.nvec[0])
    ok = np.flatnonzero(env.action_masks()[u, :k])
    if not np.any(vec):
        return int(ok[0])
    theta = 2 * np.pi * ok / k
    return int(ok[np.argmax(np.cos(theta) * vec[0] + np.sin(theta) * vec[1])])


def steer(targets: Callable[[SwarmEnv], np.ndarray], base: Policy, link: int | None = None):
    """``base``'s actions, with every UAV heading for its row of ``targets(env)`` (U, 2), and
    requesting BS ``link`` whenever its mask allows it."""

    def policy(env: SwarmEnv) -> np.ndarray:
        a = base(env)
        tgt = np.broadcast_to(targets(env), env.positions.shape)
        lm = env.action_masks()[:, segments(env)[1]]
        for u in range(env.num_agents):
            a[u, 0] = heading_towards(env, u, tgt[u] - env.positions[u])
            if link is not None and lm[u, link]:
                a[u, 1] = link
        return a

    return policy


def area_centre(env: SwarmEnv) -> np.ndarray:
    a = env.scenario.config.area
    return np.array([(a.x_min_m + a.x_max_m) / 2, (a.y_min_m + a.y_max_m) / 2])


def outward_targets(env: SwarmEnv) -> np.ndarray:
    """Per UAV, a point far beyond the nearest area edge ("most outward" heading)."""
    a = env.scenario.config.area
    p = env.positions
    gaps = np.stack(
        [p[:, 0] - a.x_min_m, a.x_max_m - p[:, 0], p[:, 1] - a.y_min_m, a.y_max_m - p[:, 1]], 1
    )
    dirs = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]])
    return p + 1e4 * dirs[np.argmin(gaps, axis=1)]


def area_bounds(env: SwarmEnv) -> tuple[np.ndarray, np.ndarray]:
    a = env.scenario.config.area
    return np.array([a.x_min_m, a.y_min_m]), np.array([a.x_max_m, a.y_max_m])


def snapshot(env: SwarmEnv) -> dict[str, object]:
    """The observable state, to check that a refused step changed nothing."""
    h = env.history()
    return {
        "slot": env.slot,
        "positions": env.positions.copy(),
        "links": env.links.copy(),
        "ma_positions": env.ma_positions.copy(),
        "masks": env.action_masks().copy(),
        "acq": env.csi.total_acquisitions,
        "hist": {k: v.copy() for k, v in h.items()},
    }


def assert_same_state(a: dict[str, object], b: dict[str, object]) -> None:
    assert a["slot"] == b["slot"]
    assert a["acq"] == b["acq"]
    for key in ("positions", "links", "ma_positions", "masks"):
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)
    for key, v in a["hist"].items():  # type: ignore[union-attr]
        np.testing.assert_array_equal(v, b["hist"][key], err_msg=key)  # type: ignore[index]


def all_finite(x: object) -> bool:
    """Every number in a (nested) info structure is finite."""
    if isinstance(x, dict):
        return all(all_finite(v) for v in x.values())
    if isinstance(x, (list, tuple)):
        return all(all_finite(v) for v in x)
    if isinstance(x, (int, float, np.ndarray, np.number)):
        return bool(np.all(np.isfinite(np.asarray(x, dtype=np.float64))))
    return True


class Checker:
    """Independent constraint and bookkeeping checks of one episode of ``env``.

    Call :meth:`start` after ``reset``, :meth:`step` with each step's return value and the
    masks that step was taken under, :meth:`finish` after the last one.
    """

    def __init__(self, env: SwarmEnv, csi_counts: bool | None = None) -> None:
        self.env = env
        sc = env.scenario
        cfg = sc.config
        self.u = cfg.uav.count
        self.n_slots = cfg.mission.num_slots
        self.dt = cfg.mission.slot_s
        self.step_m = cfg.uav.speed_mps * cfg.mission.slot_s
        self.lo, self.hi = area_bounds(env)
        self.d_min = cfg.uav.min_separation_m
        self.capacity = np.array(
            [cfg.gbs.capacity, cfg.abs.capacity] + [cfg.leo.capacity] * cfg.leo.count
        )
        self.num_bs = 2 + cfg.leo.count
        self.half_width = sc.ma_region_half_width_m
        self.ma_spacing = sc.ma_min_spacing_m
        self.goals = sc.goals_m
        self.csi_counts = env.options.csi == "perfect" if csi_counts is None else csi_counts
        self.cruise_w = float(propulsion_power_w(cfg.uav.speed_mps, cfg.uav.propulsion))

    # -- per state ---------------------------------------------------------------------

    def check_state(self) -> None:
        """The constraints of the current instant ``env.slot``."""
        env, n = self.env, self.env.slot
        p = env.positions
        assert p.shape == (self.u, 2) and np.all(np.isfinite(p))
        assert np.all(p >= self.lo - TOL_M) and np.all(p <= self.hi + TOL_M), "boundary"
        if self.u > 1:
            d = np.linalg.norm(p[:, None] - p[None], axis=-1)[np.triu_indices(self.u, 1)]
            assert d.min() >= self.d_min - TOL_M, f"collision at slot {n}: {d.min()}"
        reach = (self.n_slots - n) * self.step_m
        gap = np.linalg.norm(p - self.goals, axis=-1)
        assert np.all(gap <= reach + TOL_M), f"goal unreachable at slot {n}: {gap - reach}"
        links = env.links
        assert links.shape == (self.u,) and np.all((links >= -1) & (links < self.num_bs))
        load = np.bincount(links[links >= 0], minlength=self.num_bs)
        assert np.all(load <= self.capacity), f"capacity at slot {n}: {load}"
        m = env.ma_positions
        assert np.all(np.abs(m) <= self.half_width + MA_TOL_M), "MA region"
        k = m.shape[1]
        if k > 1:
            iu = np.triu_indices(k, 1)
            dm = np.linalg.norm(m[:, :, None] - m[:, None], axis=-1)[:, iu[0], iu[1]]
            assert dm.min() >= self.ma_spacing - MA_TOL_M, f"MA spacing at slot {n}: {dm.min()}"
        if env.options.ma_mode == "shift":  # a rigid body: one common shift per UAV
            offset = m - env.scenario.ma_nominal_m[None]
            np.testing.assert_allclose(offset, offset[:, :1].repeat(k, 1), atol=MA_TOL_M)
            shifts = env.scenario.ma_shifts_m
            dist = np.linalg.norm(offset[:, 0, None] - shifts[None], axis=-1).min(axis=1)
            assert np.all(dist <= MA_TOL_M), "MA offset is no rigid-body shift"

    def check_masks(self, masks: np.ndarray) -> None:
        env = self.env
        assert masks.shape == (self.u, int(env.action_space.nvec.sum()))
        assert masks.dtype == np.bool_
        for s in segments(env):
            assert np.all(masks[:, s].any(axis=1)), f"an all-false mask dimension {s}"

    def expected_masks(self) -> list[np.ndarray]:
        """The masks of the current slot re-derived from the rules of sagin.env.actions."""
        env, sc, opt = self.env, self.env.scenario, self.env.options
        n, p = env.slot, env.positions
        nvec = env.action_space.nvec
        k = int(nvec[0])
        theta = 2 * np.pi * np.arange(k) / k
        dirs = np.stack([np.cos(theta), np.sin(theta)], -1)
        nearest = np.argmax((self.goals - p) @ dirs.T, axis=1)
        heading = np.zeros((self.u, k), bool)
        self.fallback = np.ones(self.u, bool)  # the move is the goal direction / the landing
        if opt.trajectory == "straight":
            heading[:, 0] = True
        elif n + 1 >= self.n_slots:  # the landing: only the heading nearest the goal
            heading[np.arange(self.u), nearest] = True
        else:
            nxt = p[:, None] + self.step_m * dirs[None]
            heading = np.all((nxt >= self.lo - TOL_M) & (nxt <= self.hi + TOL_M), axis=-1)
            reserve = RESERVE_M + sc.config.uav.min_separation_m
            budget = (self.n_slots - n - 1) * self.step_m - reserve
            heading &= np.linalg.norm(nxt - self.goals[:, None], axis=-1) <= budget + TOL_M
            none = ~heading.any(axis=1)
            heading[none, nearest[none]] = True
            self.fallback = none
        visible = np.ones((self.u, self.num_bs), bool)
        elev = satellite_elevations_deg(sc, n, p)
        visible[:, 2:] = (elev >= sc.config.leo.min_elevation_deg).T
        load = np.bincount(env.links[env.links >= 0], minlength=self.num_bs)
        incumbent = env.links[:, None] == np.arange(self.num_bs)[None]
        link = visible & ((load < self.capacity)[None] | incumbent)
        empty = ~link.any(axis=1)
        link[empty] = visible[empty]
        if opt.link == "gbs":
            link = np.zeros_like(link)
            link[:, GBS] = True
        out = [heading, link]
        if opt.ma_mode == "shift":
            shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None]
            ok = np.all(np.abs(shifted) <= self.half_width + TOL_M, axis=(1, 2))
            if opt.ma == "fixed":
                ok = np.arange(len(ok)) == np.argmin(np.linalg.norm(sc.ma_shifts_m, axis=1))
            out.append(np.broadcast_to(ok, (self.u, ok.size)))
        else:
            grid = sc.ma_grid_m
            for m in range(sc.config.ma.num_antennas):
                ok = np.all(np.abs(grid) <= self.half_width + TOL_M, axis=1)
                if opt.ma == "fixed":
                    near = np.argmin(np.linalg.norm(grid - sc.ma_nominal_m[m], axis=1))
                    ok = np.arange(len(grid)) == near
                out.append(np.broadcast_to(ok, (self.u, ok.size)))
        return out

    def check_mask_rules(self) -> None:
        """The env's current masks: well formed and equal to :meth:`expected_masks`."""
        masks = self.env.action_masks()
        self.check_masks(masks)
        names = ["heading", "link"] + ["ma"] * (len(segments(self.env)) - 2)
        for s, want, name in zip(segments(self.env), self.expected_masks(), names, strict=True):
            np.testing.assert_array_equal(
                masks[:, s], want, err_msg=f"{name} mask, slot {self.env.slot}"
            )

    def check_obs(self, obs: dict[str, np.ndarray]) -> None:
        space = self.env.observation_space
        for key in ("local", "global"):
            x = obs[key]
            assert x.dtype == np.float32 and x.shape == (self.u, *space[key].shape)
            assert np.all(np.isfinite(x)), key
            for row in x:
                assert space[key].contains(row), key
        np.testing.assert_array_equal(
            obs["global"], np.broadcast_to(obs["global"][0], obs["global"].shape)
        )

    # -- episode -----------------------------------------------------------------------

    def start(self, obs: dict[str, np.ndarray], info: dict[str, object]) -> None:
        env = self.env
        assert env.slot == 0 and info["slot"] == 0
        np.testing.assert_array_equal(env.positions, env.scenario.starts_m)  # q[0] = q_ini
        np.testing.assert_array_equal(env.links, -1)
        np.testing.assert_allclose(
            env.ma_positions, np.broadcast_to(env.scenario.ma_nominal_m, env.ma_positions.shape)
        )
        self.check_state()
        self.check_obs(obs)
        self.check_mask_rules()
        self.positions = [env.positions.copy()]
        self.ma = [env.ma_positions.copy()]
        self.links: list[np.ndarray] = []
        self.rates: list[np.ndarray] = []
        self.bits = np.zeros(self.u)
        self.joules = np.zeros(self.u)
        self.overrides = dict.fromkeys(OVERRIDE_KEYS, 0)
        self.infos: list[dict[str, object]] = []

    def check_overrides(
        self, actions: np.ndarray, masks: np.ndarray, prev: np.ndarray, info: dict[str, object]
    ) -> None:
        """Every change the resolver made to allowed ``actions`` is counted (actions.py)."""
        env, sc, opt = self.env, self.env.scenario, self.env.options
        a = np.asarray(actions)
        flat = np.concatenate([[0], np.cumsum(env.action_space.nvec)[:-1]]) + a
        if not masks[np.arange(self.u)[:, None], flat].all():
            return  # resolved masked-out sub-actions: the intent is not known here
        ov = info["overrides"]
        k = int(env.action_space.nvec[0])
        to_goal = self.goals - prev
        dist = np.linalg.norm(to_goal, axis=1, keepdims=True)
        # On the goal the UAV keeps the constant speed along its start-goal line (MODEL.md).
        line = self.goals - sc.starts_m
        line_dir = line / np.linalg.norm(line, axis=1, keepdims=True)
        goal_dir = np.where(dist > TOL_M, to_goal / np.maximum(dist, 1e-300), line_dir)
        theta = 2 * np.pi * a[:, 0] / k
        own = np.stack([np.cos(theta), np.sin(theta)], -1)
        fallback = self.fallback  # of the slot the actions were taken in
        if env.slot == self.n_slots:
            intended = self.goals
        else:
            intended = prev + self.step_m * np.where(fallback[:, None], goal_dir, own)
        changed = np.linalg.norm(env.positions - intended, axis=1) > TOL_M
        assert ov["collision"] == int(changed.sum())
        learned = opt.trajectory == "learned"
        assert ov["heading"] == int(np.sum((fallback & learned) | changed))
        requested = np.full(self.u, GBS) if opt.link == "gbs" else a[:, 1]
        assert ov["link"] == int(np.sum(env.links != requested))
        if opt.ma_mode == "antenna" and opt.ma == "learned":
            grid = sc.ma_grid_m
            got = np.argmin(np.linalg.norm(env.ma_positions[:, :, None] - grid, axis=-1), axis=-1)
            assert ov["ma_spacing"] == int(np.sum(got != a[:, 2:]))
        else:
            assert ov["ma_spacing"] == 0

    def step(self, out: tuple, masks: np.ndarray, actions: np.ndarray | None = None):
        """Check one step's result; ``masks`` and ``actions``: what it was taken under/with."""
        obs, rewards, terminated, truncated, info = out
        env = self.env
        n = env.slot
        self.check_masks(masks)
        self.check_state()
        self.check_obs(obs)
        assert len(self.positions) == n  # exactly one slot per step
        prev = self.positions[-1]
        flown = np.linalg.norm(env.positions - prev, axis=-1)
        if n < self.n_slots:
            np.testing.assert_allclose(flown, self.step_m, atol=TOL_M, err_msg=f"slot {n}")
        else:  # the landing
            assert np.all(flown <= self.step_m + TOL_M)
            np.testing.assert_allclose(env.positions, self.goals, rtol=0, atol=1e-9)
        assert terminated is False and truncated is (n == self.n_slots)
        assert rewards.shape == (self.u,) and np.all(np.isfinite(rewards))
        # info ---------------------------------------------------------------------------
        assert info["slot"] == n
        assert all_finite(info), "NaN/inf in info"
        assert info["violations"] == dict.fromkeys(VIOLATION_KEYS, 0)
        power = propulsion_power_w(flown / self.dt, env.scenario.config.uav.propulsion)
        np.testing.assert_allclose(info["power_w"], power, rtol=1e-12)
        np.testing.assert_allclose(info["energy_j"], power * self.dt, rtol=1e-12)
        rate = info["secrecy_rate_bps_hz"]
        assert rate.shape == (self.u,) and np.all(rate >= 0)
        bw = env.scenario.config.uav.bandwidth_hz
        np.testing.assert_allclose(info["secrecy_bits"], bw * rate * self.dt, rtol=1e-12)
        assert info["see_per_uav_bpj"].shape == (self.u,)
        np.testing.assert_allclose(
            info["see_per_uav_bpj"], info["secrecy_bits"] / info["energy_j"], rtol=1e-12
        )
        np.testing.assert_allclose(
            info["see_swarm_bpj"], info["secrecy_bits"].sum() / info["energy_j"].sum(), rtol=1e-12
        )
        assert np.all(rate[env.links < 0] == 0), "an unserved UAV has a secrecy rate"
        shares = info["link_shares"]
        assert tuple(shares) == ("none", *env.scenario.names)
        assert sum(shares.values()) == pytest.approx(1.0)
        counts = np.bincount(env.links + 1, minlength=self.num_bs + 1)
        np.testing.assert_allclose(list(shares.values()), counts / self.u)
        ov = info["overrides"]
        assert tuple(ov) == OVERRIDE_KEYS and all(int(v) >= 0 for v in ov.values())
        assert ov["collision"] <= ov["heading"] <= self.u
        assert ov["unserved"] == int(np.sum(env.links < 0))
        if self.csi_counts:  # one per agent per candidate_gains call: reset + every step
            assert info["csi_acquisitions"] == self.u * (n + 1)
        else:
            assert info["csi_acquisitions"] == 0
        # bookkeeping --------------------------------------------------------------------
        self.positions.append(env.positions.copy())
        self.ma.append(env.ma_positions.copy())
        self.links.append(env.links.copy())
        self.rates.append(np.asarray(rate).copy())
        self.bits += info["secrecy_bits"]
        self.joules += info["energy_j"]
        for k in OVERRIDE_KEYS:
            self.overrides[k] += int(ov[k])
        self.infos.append(info)
        if actions is not None:
            self.check_overrides(actions, masks, prev, info)
        if truncated:
            self.finish(info)
        else:
            self.check_mask_rules()
        return info

    def finish(self, info: dict[str, object]) -> None:
        env = self.env
        ep = info["episode"]
        assert ep["length"] == self.n_slots == env.slot
        assert ep["arrival_error_m"] == pytest.approx(0.0, abs=1e-9)
        assert ep["secrecy_bits_total"] == pytest.approx(self.bits.sum(), rel=1e-12)
        assert ep["energy_j_total"] == pytest.approx(self.joules.sum(), rel=1e-12)
        assert ep["see_swarm_bpj"] == pytest.approx(self.bits.sum() / self.joules.sum(), rel=1e-12)
        np.testing.assert_allclose(ep["see_per_uav_bpj"], self.bits / self.joules, rtol=1e-12)
        assert ep["overrides"] == self.overrides
        assert ep["csi_acquisitions"] == (self.u * (self.n_slots + 1) if self.csi_counts else 0)
        assert all_finite(ep)
        h = env.history()
        assert h["positions_m"].shape == (self.n_slots + 1, self.u, 2)
        np.testing.assert_array_equal(h["positions_m"], np.array(self.positions))
        np.testing.assert_array_equal(h["ma_positions_m"], np.array(self.ma))
        np.testing.assert_array_equal(h["links"], np.array(self.links))
        np.testing.assert_array_equal(h["secrecy_rate_bps_hz"], np.array(self.rates))
        np.testing.assert_array_equal(h["positions_m"][0], env.scenario.starts_m)
        np.testing.assert_allclose(h["positions_m"][-1], self.goals, rtol=0, atol=1e-9)


def run_episode(env: SwarmEnv, policy: Policy, seed: int = 0, checker: Checker | None = None):
    """One checked episode; returns the checker (per-slot infos in ``checker.infos``)."""
    chk = checker or Checker(env)
    chk.start(*env.reset(seed=seed))
    for _ in range(env.num_slots):
        masks = env.action_masks().copy()
        a = policy(env)
        chk.step(env.step(a), masks, a)
    with pytest.raises(RuntimeError):
        env.step(policy(env))
    return chk


def individual_rewards(env: SwarmEnv, info: dict[str, object]) -> np.ndarray:
    """``r_ind = SEE_u / SEE_ref``, ``SEE_ref = B / P(v)``, rebuilt from ``info`` (perfect CSI:
    the reward's rates are the true ones)."""
    cfg = env.scenario.config.uav
    see_ref = cfg.bandwidth_hz / float(propulsion_power_w(cfg.speed_mps, cfg.propulsion))
    return info["see_per_uav_bpj"] / see_ref


# --------------------------------------------------------------------------------------
# API, spaces, lifecycle
# --------------------------------------------------------------------------------------


def test_spaces_and_reset():
    env = make_env()
    sc = env.scenario
    assert env.num_agents == 5 and env.num_slots == 40
    np.testing.assert_array_equal(env.action_space.nvec, [8, sc.num_bs, len(sc.ma_shifts_m)])
    obs, info = env.reset(seed=0)
    assert info == {"slot": 0}
    assert set(obs) == {"local", "global"}
    for key in obs:
        assert obs[key].dtype == np.float32
        for row in obs[key]:
            assert env.observation_space[key].contains(row)
    assert env.action_masks().shape == (5, 8 + sc.num_bs + len(sc.ma_shifts_m))
    assert env.observation_space is env.observation_space and env.action_space is env.action_space
    ant = make_env(ma_mode="antenna")
    m = sc.config.ma.num_antennas
    np.testing.assert_array_equal(ant.action_space.nvec, [8, sc.num_bs] + [len(sc.ma_grid_m)] * m)


def test_step_before_reset_raises():
    env = make_env()
    with pytest.raises(RuntimeError):
        env.step(np.zeros((5, 3), np.int64))


def test_step_after_mission_end_raises_and_reset_restarts():
    env = make_env()
    policy = random_policy(1)
    run_episode(env, policy)  # also checks that one more step raises RuntimeError
    with pytest.raises(RuntimeError):
        env.step(policy(env))
    _, info = env.reset(seed=3)
    assert env.slot == 0 and info == {"slot": 0}
    np.testing.assert_array_equal(env.positions, env.scenario.starts_m)
    h = env.history()
    assert h["positions_m"].shape == (1, 5, 2) and h["links"].shape[0] == 0
    assert env.csi.total_acquisitions == 5  # counters restart with the mission
    run_episode(env, policy, seed=3)


@pytest.mark.parametrize("ma_mode", ["shift", "antenna"])
def test_random_episode_keeps_every_constraint(ma_mode):
    env = make_env(fast=FAST, ma_mode=ma_mode)
    run_episode(env, random_policy(7), seed=11)


def test_perfect_csi_acquisitions_count_one_per_uav_per_slot():
    """PerfectCSI counts one acquisition per agent per ``candidate_gains`` call: the env calls
    it at reset and once per step (the next slot's features), so U (n + 1) after step n."""
    env = make_env()
    env.reset(seed=0)
    assert env.csi.total_acquisitions == 5
    policy = random_policy(0)
    for n in range(1, 4):
        info = env.step(policy(env))[4]
        assert info["csi_acquisitions"] == 5 * (n + 1)
        np.testing.assert_array_equal(env.csi.acquisitions, n + 1)


def test_observation_features():
    """eq. uav_observation_feature: own state (position and goal normalized to the area,
    slack, remaining slots, last link one-hot, ...), the K_nb nearest neighbours within range
    (relative position / range, present flag) and the BS loads / capacity; the global state is
    every UAV's own state and the loads, the same row for every agent."""
    env = make_env("scenario.uav.count=8")
    sc, opt = env.scenario, env.options
    env.reset(seed=0)
    policy = steer(area_centre, random_policy(0))
    for _ in range(6):
        obs = env.step(policy(env))[0]
    u, b, nb = 8, sc.num_bs, opt.num_neighbors
    lo, hi = area_bounds(env)
    span = hi - lo
    p, g = env.positions, sc.goals_m
    local = obs["local"]
    d_state = 2 + 2 + 2 + (b + 1) + b * len(sc.ma_shifts_m) + len(sc.ma_shifts_m)
    assert local.shape == (u, d_state + 3 * nb + b)
    np.testing.assert_allclose(local[:, 0:2], (p - lo) / span, rtol=1e-6)
    np.testing.assert_allclose(local[:, 2:4], (g - lo) / span, rtol=1e-6)
    reach = (env.num_slots - env.slot) * env.step_m
    slack = (reach - np.linalg.norm(g - p, axis=1)) / reach
    np.testing.assert_allclose(local[:, 4], slack, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(local[:, 5], (env.num_slots - env.slot) / env.num_slots, rtol=1e-6)
    one_hot = np.zeros((u, b + 1))
    one_hot[np.arange(u), env.links + 1] = 1
    np.testing.assert_array_equal(local[:, 6 : 7 + b], one_hot)
    load = np.bincount(env.links[env.links >= 0], minlength=b) / sc.capacity
    np.testing.assert_allclose(local[:, -b:], np.broadcast_to(load, (u, b)), rtol=1e-6)
    ma = local[:, d_state - len(sc.ma_shifts_m) : d_state]  # one-hot of the executed shift
    assert np.all(ma.sum(axis=1) == 1)
    shift = sc.ma_shifts_m[np.argmax(ma, axis=1)]
    np.testing.assert_allclose(env.ma_positions, sc.ma_nominal_m[None] + shift[:, None], atol=1e-12)
    rng_m = sc.config.uav.communication_range_m
    neigh = local[:, d_state : d_state + 3 * nb].reshape(u, nb, 3)
    for i in range(u):
        d = np.linalg.norm(p - p[i], axis=1)
        d[i] = np.inf
        order = np.argsort(d, kind="stable")[:nb]
        present = d[order] <= rng_m
        np.testing.assert_array_equal(neigh[i, :, 2], present)
        want = np.where(present[:, None], (p[order] - p[i]) / rng_m, 0.0)
        np.testing.assert_allclose(neigh[i, :, :2], want, rtol=1e-5, atol=1e-7)
    assert neigh[..., 2].any() and not neigh[..., 2].all()  # both cases exercised
    glob = obs["global"]
    assert glob.shape == (u, u * d_state + b)
    np.testing.assert_array_equal(glob[0, : u * d_state].reshape(u, d_state), local[:, :d_state])
    np.testing.assert_allclose(glob[0, -b:], load, rtol=1e-6)


def test_single_uav_swarm():
    env = make_env("scenario.uav.count=1")
    run_episode(env, random_policy(0))


def test_single_uav_without_neighbours():
    env = make_env("scenario.uav.count=1", num_neighbors=0)
    run_episode(env, random_policy(0))


@pytest.mark.parametrize(
    "kwargs", [{"reward_beta": -0.1}, {"reward_beta": 1.5}, {"num_neighbors": -1}]
)
def test_env_options_are_validated(kwargs):
    with pytest.raises(ConfigError):
        EnvOptions(**kwargs)


# --------------------------------------------------------------------------------------
# CKM source
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def ckm_env(tmp_path_factory) -> SwarmEnv:
    """A coarse map (50 m campaign, 10 m stored grid) of the quick scenario, cached in tmp."""
    cfg = load_config("quick", overrides=list(CHEAP))
    cfg = dataclasses.replace(
        cfg,
        ckm=dataclasses.replace(
            cfg.ckm,
            spacing_m=50.0,
            map_spacing_m=10.0,
            cache_dir=str(tmp_path_factory.mktemp("ckm")),
        ),
    )
    return SwarmEnv(cfg, EnvOptions(csi="ckm"))


def test_ckm_episode_keeps_constraints_and_acquires_no_csi(ckm_env):
    chk = run_episode(ckm_env, random_policy(5), seed=2)  # csi_acquisitions == 0 every slot
    assert all(i["csi_acquisitions"] == 0 for i in chk.infos)


def test_ckm_rewards_come_from_the_map_metrics_from_the_true_channel(ckm_env):
    """``true_metrics=True``: info is the true channel, the reward is not rebuilt from it;
    ``true_metrics=False``: info and reward come from the same (CKM) rates."""
    cfg = ckm_env.config
    env_t = SwarmEnv(cfg, EnvOptions(csi="ckm"), scenario=ckm_env.scenario, ckm=ckm_env.ckm)
    env_f = SwarmEnv(
        cfg, EnvOptions(csi="ckm", true_metrics=False), scenario=ckm_env.scenario, ckm=ckm_env.ckm
    )
    rebuilt_t, got_t = [], []
    for env, rebuilt, got in ((env_t, rebuilt_t, got_t), (env_f, [], [])):
        env.reset(seed=4)
        policy = random_policy(9)
        for _ in range(5):
            _, r, _, _, info = env.step(policy(env))
            ind = individual_rewards(env, info)
            hybrid = 0.5 * ind + 0.5 * ind.mean()
            if env is env_f:
                np.testing.assert_allclose(r, hybrid, rtol=1e-10, atol=1e-12)
            rebuilt.append(hybrid)
            got.append(r)
    assert not np.allclose(np.array(rebuilt_t), np.array(got_t))


# --------------------------------------------------------------------------------------
# Reward (eq. reward_sec and the hybrid reward)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("beta", [0.5, 1.0, 0.0, 0.2])
def test_hybrid_reward_formula(beta):
    """r_u = beta r_ind_u + (1 - beta) mean_v r_ind_v, r_ind rebuilt from the true SEE."""
    env = make_env(fast=FAST if beta == 0.5 else CHEAP, reward_beta=beta)
    env.reset(seed=3)
    policy = random_policy(3)
    spread = 0.0
    for _ in range(6):
        _, r, _, _, info = env.step(policy(env))
        ind = individual_rewards(env, info)
        np.testing.assert_allclose(r, beta * ind + (1 - beta) * ind.mean(), rtol=1e-10, atol=1e-12)
        spread = max(spread, float(np.ptp(ind)))
    assert spread > 0  # the test could tell beta apart


def test_two_uavs_hybrid_reward():
    """U = 2, beta = 0.5: r_0 = 0.75 r_ind_0 + 0.25 r_ind_1 and symmetrically."""
    env = make_env("scenario.uav.count=2", fast=FAST)
    env.reset(seed=5)
    policy = random_policy(5)
    distinct = False
    for _ in range(8):
        _, r, _, _, info = env.step(policy(env))
        i0, i1 = individual_rewards(env, info)
        assert r[0] == pytest.approx(0.75 * i0 + 0.25 * i1, rel=1e-10, abs=1e-12)
        assert r[1] == pytest.approx(0.25 * i0 + 0.75 * i1, rel=1e-10, abs=1e-12)
        distinct |= not np.isclose(i0, i1)
    assert distinct


def test_individual_reward_is_see_over_cruise_reference():
    """beta = 1 (RB ablation): r_u = SEE_u P(v) / B, so a served UAV at cruise with 1 bit/s/Hz
    gets exactly 1 and an unserved one 0."""
    env = make_env("scenario.gbs.capacity=1", reward_beta=1.0, link="gbs")
    env.reset(seed=0)
    _, r, _, _, info = env.step(np.tile([0, GBS, 4], (5, 1)))
    rate, power = info["secrecy_rate_bps_hz"], info["power_w"]
    cruise = float(propulsion_power_w(20.0, env.scenario.config.uav.propulsion))
    assert 1e6 / cruise == pytest.approx(5608, abs=1)  # SEE_ref of MODEL.md
    np.testing.assert_allclose(r, rate * cruise / power, rtol=1e-12)
    assert np.sum(env.links == GBS) == 1 and np.all(r[env.links < 0] == 0)


# --------------------------------------------------------------------------------------
# Seeding
# --------------------------------------------------------------------------------------


def _record(env: SwarmEnv, seed: int, action_seed: int):
    obs0, _ = env.reset(seed=seed)
    policy = random_policy(action_seed)
    rec = [obs0]
    for _ in range(env.num_slots):
        obs, r, _, _, info = env.step(policy(env))
        numbers = {k: v for k, v in info.items() if k != "episode"}
        rec.append((obs, r, numbers))
    rec.append(info["episode"])
    rec.append(env.history())
    return rec


def _assert_equal_nested(a, b):
    if isinstance(a, dict):
        assert a.keys() == b.keys()
        for k in a:
            _assert_equal_nested(a[k], b[k])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _assert_equal_nested(x, y)
    else:
        np.testing.assert_array_equal(a, b)


def test_same_seed_same_actions_same_episode():
    env = make_env()
    first = _record(env, 21, 4)
    again = _record(env, 21, 4)  # the same env, reseeded
    fresh = _record(make_env(), 21, 4)  # a fresh env
    _assert_equal_nested(first, again)
    _assert_equal_nested(first, fresh)


def test_different_seeds_different_fast_fading():
    env = make_env()
    a = np.tile([0, GBS, 4], (5, 1))
    rewards = []
    for seed in (1, 2):
        env.reset(seed=seed)
        rewards.append(env.step(a)[1])
    assert not np.allclose(rewards[0], rewards[1])


# --------------------------------------------------------------------------------------
# Invalid actions
# --------------------------------------------------------------------------------------


def _valid(env: SwarmEnv) -> np.ndarray:
    return random_actions(env, np.random.default_rng(0))


BAD_ACTIONS: dict[str, Callable[[np.ndarray, np.ndarray], np.ndarray]] = {
    "negative heading": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, -1, a),
    "negative link": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, -1, a),
    "heading == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, nv[0], a),
    "link == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, nv[1], a),
    "shift == nvec": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, nv[2], a),
    "shift huge": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, 10**9, a),
    "float 1.5": lambda a, nv: np.where(np.arange(a.shape[1]) == 1, 1.5, a.astype(float)),
    "float -0.5": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, -0.5, a.astype(float)),
    "NaN": lambda a, nv: np.where(np.arange(a.shape[1]) == 2, np.nan, a.astype(float)),
    "inf": lambda a, nv: np.where(np.arange(a.shape[1]) == 0, np.inf, a.astype(float)),
    "1-D": lambda a, nv: a[0],
    "3-D": lambda a, nv: a[None],
    "missing column": lambda a, nv: a[:, :2],
    "extra column": lambda a, nv: np.concatenate([a, a[:, :1]], axis=1),
    "scalar": lambda a, nv: np.int64(0),
}


@pytest.mark.parametrize("name", list(BAD_ACTIONS))
def test_out_of_range_action_raises_and_leaves_state_unchanged(name):
    env, twin = make_env(), make_env()
    for e in (env, twin):
        e.reset(seed=8)
        e.step(_valid(e))
    before = snapshot(env)
    bad = BAD_ACTIONS[name](_valid(env), env.action_space.nvec)
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))
    # Nothing was drawn either: the next valid step matches the twin's.
    a = _valid(env)
    out, ref = env.step(a), twin.step(a)
    np.testing.assert_array_equal(out[1], ref[1])
    np.testing.assert_array_equal(env.positions, twin.positions)


def test_float_integral_actions_are_accepted():
    env, twin = make_env(), make_env()
    env.reset(seed=1)
    twin.reset(seed=1)
    a = _valid(env)
    np.testing.assert_array_equal(env.step(a.astype(np.float64))[1], twin.step(a)[1])


@pytest.mark.parametrize("rows", [6, 4, 0])
def test_wrong_number_of_rows_raises_invalid_action(rows):
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = np.tile(_valid(env)[:1], (rows, 1))
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))


def test_float_beyond_int64_raises_invalid_action_cleanly():
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = _valid(env).astype(np.float64)
    bad[0, 2] = 1e30
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        with pytest.raises(InvalidActionError, match="1e"):
            env.step(bad)
    assert_same_state(before, snapshot(env))


@pytest.mark.parametrize("dtype", [complex, object])
def test_non_real_action_dtypes_raise_invalid_action(dtype):
    env = make_env()
    env.reset(seed=0)
    before = snapshot(env)
    bad = _valid(env).astype(dtype)
    if dtype is complex:
        bad = bad + 1j
    with pytest.raises(InvalidActionError):
        env.step(bad)
    assert_same_state(before, snapshot(env))


def test_list_actions_are_accepted():
    env, twin = make_env(), make_env()
    env.reset(seed=2)
    twin.reset(seed=2)
    a = _valid(env)
    np.testing.assert_array_equal(env.step(a.tolist())[1], twin.step(a)[1])


def _fly_west_once(env: SwarmEnv) -> None:
    """From the start line (x = 25 m) one 20 m step west: now heading west is masked out."""
    a = _valid(env)
    a[:, 0] = 4  # theta = pi
    env.step(a)
    np.testing.assert_allclose(env.positions[:, 0], 5.0)


def test_masked_out_actions_raise_by_default():
    env = make_env()
    env.reset(seed=0)
    _fly_west_once(env)
    m = env.action_masks()
    assert not m[:, 4].any() and not m[:, 3].any() and not m[:, 5].any()
    before = snapshot(env)
    a = _valid(env)
    a[2, 0] = 3
    with pytest.raises(InvalidActionError, match="masked"):
        env.step(a)
    assert_same_state(before, snapshot(env))
    # NoLink: only the GBS may be requested; NoMA: only the zero shift.
    for opts, dim, value in (({"link": "gbs"}, 1, 2), ({"ma": "fixed"}, 2, 0)):
        e = make_env(**opts)
        e.reset(seed=0)
        a = _valid(e)
        a[0, dim] = value
        before = snapshot(e)
        with pytest.raises(InvalidActionError):
            e.step(a)
        assert_same_state(before, snapshot(e))


def test_masked_out_action_is_resolved_to_the_nearest_allowed_one():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    _fly_west_once(env)
    chk = Checker(env)
    a = _valid(env)
    a[:, 0] = 4  # masked; allowed {0, 1, 2, 6, 7}: nearest index 2 and 6, the first wins
    p = env.positions.copy()
    env.step(a)
    np.testing.assert_allclose(env.positions - p, np.tile([0.0, 20.0], (5, 1)), atol=1e-9)
    chk.check_state()
    # The rest of the mission with every sub-action drawn ignoring the masks.
    rng = np.random.default_rng(0)
    nvec = env.action_space.nvec
    while env.slot < env.num_slots:
        env.step(rng.integers(0, nvec, size=(5, nvec.size)))
        chk.check_state()
    np.testing.assert_allclose(env.positions, env.scenario.goals_m, atol=1e-9)


def test_resolved_actions_are_counted_in_info():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    _fly_west_once(env)
    a = _valid(env)
    a[:, 0] = 4  # masked for all 5 UAVs, replaced by heading 2
    info = env.step(a)[4]
    assert sum(info["overrides"].values()) >= 5, info["overrides"]


def test_resolved_heading_is_the_angularly_nearest_allowed_one():
    env = make_env(invalid_action="resolve")
    env.reset(seed=0)
    a = np.tile([2, GBS, 4], (5, 1))  # one step north: UAV 4 at y = 495
    env.step(a)
    a[:, 0] = 0
    for _ in range(23):  # then east to x = 485
        env.step(a)
    np.testing.assert_allclose(env.positions[4], [485.0, 495.0])
    np.testing.assert_array_equal(env.action_masks()[4, :8], [0, 0, 0, 0, 1, 1, 1, 1])
    p = env.positions[4].copy()
    a[:, 0] = 6
    a[4, 0] = 1
    env.step(a)
    theta = np.pi / 4 * 7  # SE
    np.testing.assert_allclose(
        env.positions[4] - p, 20 * np.array([np.cos(theta), np.sin(theta)]), atol=1e-9
    )


# --------------------------------------------------------------------------------------
# Capacity (eq. association_capacity) and the link masks
# --------------------------------------------------------------------------------------

SMALL_CAPACITY = ("scenario.gbs.capacity=2", "scenario.abs.capacity=2", "scenario.leo.capacity=1")


@pytest.mark.parametrize("bs", [0, 1, 2, 3])
def test_every_uav_asks_the_same_bs(bs):
    """All 5 UAVs ask BS ``bs`` (C = 2, 2, 1, 1): it keeps the C with the largest gain of their
    chosen configuration, the others move to an allowed BS with room (6 places for 5)."""
    env = make_env(*SMALL_CAPACITY)
    sc = env.scenario
    env.reset(seed=bs)
    rng = np.random.default_rng(bs)
    a = random_actions(env, rng)
    a[:, 1] = bs
    info = env.step(a)[4]
    cap = int(sc.capacity[bs])
    served = np.flatnonzero(env.links == bs)
    # Independent priority: the chosen configuration's gain at the new positions.
    configs = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
    gains = PerfectCSI(sc).candidate_gains(env.positions, 1, configs)[np.arange(5), :, a[:, 2]]
    order = np.lexsort((np.arange(5), -gains[:, bs]))
    np.testing.assert_array_equal(np.sort(served), np.sort(order[:cap]))
    assert np.all(env.links >= 0) and info["overrides"]["link"] == 5 - cap
    load = np.bincount(env.links, minlength=sc.num_bs)
    assert np.all(load <= sc.capacity)
    # The full BS is masked for the others, incumbents keep it; then the whole mission.
    m = env.action_masks()[:, segments(env)[1]]
    np.testing.assert_array_equal(m[:, bs], env.links == bs)
    chk = Checker(env)
    chk.start(*env.reset(seed=bs))
    policy = steer(lambda e: e.scenario.goals_m, random_policy(bs), link=bs)
    for _ in range(env.num_slots):
        masks = env.action_masks().copy()
        chk.step(env.step(policy(env)), masks)


def test_capacity_below_swarm_size_leaves_uavs_unserved():
    """C = 1 everywhere, 4 places for 5 UAVs all asking the GBS: one unserved per slot; when
    every BS is full the unserved UAV's mask allows every visible BS (never all false)."""
    env = make_env("scenario.gbs.capacity=1", "scenario.abs.capacity=1", "scenario.leo.capacity=1")
    chk = Checker(env)
    chk.start(*env.reset(seed=0))
    policy = steer(lambda e: e.scenario.goals_m, random_policy(0), link=GBS)
    first = None
    for n in range(env.num_slots):
        masks = env.action_masks().copy()
        info = chk.step(env.step(policy(env)), masks)
        assert info["overrides"]["unserved"] == 1 and np.sum(env.links < 0) == 1
        if first is None:
            first = env.links.copy()
        lm = env.action_masks()[:, segments(env)[1]]
        if n + 1 < env.num_slots:
            out = np.flatnonzero(env.links < 0)[0]
            assert lm[out].all()  # every BS full: all visible BSs allowed
        served = first >= 0
        np.testing.assert_array_equal(env.links[served], first[served])  # incumbents stay


def test_nolink_variant_serves_at_most_capacity_on_the_gbs():
    env = make_env("scenario.gbs.capacity=2", link="gbs")
    chk = Checker(env)
    chk.start(*env.reset(seed=1))
    policy = random_policy(1)
    kept = None
    for _ in range(env.num_slots):
        masks = env.action_masks().copy()
        lm = masks[:, segments(env)[1]]
        assert lm[:, GBS].all() and not lm[:, GBS + 1 :].any()
        info = chk.step(env.step(policy(env)), masks)
        assert set(np.unique(env.links)) == {-1, GBS}
        assert np.sum(env.links == GBS) == 2 and info["overrides"]["unserved"] == 3
        assert info["link_shares"]["none"] == pytest.approx(0.6)
        kept = env.links.copy() if kept is None else kept
        np.testing.assert_array_equal(env.links, kept)  # incumbents keep their place
    full = make_env(link="gbs")  # C_GBS = 8 >= 5: everyone on the GBS
    run_episode(full, random_policy(2))
    assert np.all(full.history()["links"] == GBS)


# --------------------------------------------------------------------------------------
# Ablation variants
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("ma_mode", ["shift", "antenna"])
def test_fixed_ma_stays_nominal(ma_mode):
    env = make_env(ma="fixed", ma_mode=ma_mode)
    chk = run_episode(env, random_policy(4), seed=4)
    nominal = env.scenario.ma_nominal_m
    for ma in chk.ma:
        np.testing.assert_array_equal(ma, np.broadcast_to(nominal, ma.shape))
    env.reset(seed=0)
    for s in segments(env)[2:]:
        assert np.all(env.action_masks()[:, s].sum(axis=1) == 1)


def test_straight_trajectory_stays_on_the_start_goal_line():
    """NoTra (MODEL.md): the exact goal direction every slot at the constant speed; once there it
    overshoots (by < v delta_D, covered by the edge margin) and returns along the same line,
    landing on the goal at slot N. The heading is ignored: one valid placeholder (index 0)."""
    env = make_env(trajectory="straight")
    chk = run_episode(env, random_policy(6))
    sc = env.scenario
    p = np.array(chk.positions)
    line = sc.goals_m - sc.starts_m
    rel = p - sc.starts_m[None]
    cross = rel[..., 0] * line[None, :, 1] - rel[..., 1] * line[None, :, 0]
    np.testing.assert_allclose(cross, 0.0, atol=1e-6)
    along = np.linalg.norm(p - sc.goals_m[None], axis=-1)
    assert np.all(p[..., 0] <= sc.goals_m[None, :, 0] + env.step_m)
    first = int(np.argmax(np.all(along < env.step_m, axis=1)))
    assert first == int(np.ceil(np.linalg.norm(line, axis=1).max() / env.step_m)) - 1
    assert np.all(along[first:] < env.step_m)
    env.reset(seed=0)
    m = env.action_masks()[:, segments(env)[0]]
    assert m[:, 0].all() and not m[:, 1:].any()


def test_straight_trajectory_requires_the_edge_margin():
    with pytest.raises(ConfigError, match="edge_margin"):
        make_env("scenario.uav.edge_margin_m=10", trajectory="straight")


@pytest.mark.parametrize(
    ("overrides", "options", "heading"),
    [
        # NoTra at 15 m/s: 450 m = 30 steps, on the goal at slot 30, then hovers to slot 39.
        (("scenario.uav.speed_mps=15",), {"trajectory": "straight"}, 0),
        # 4 headings at 22.5 m/s, N = 22: 20 steps east land on the goal at slot 20 = N - 2; no
        # heading keeps the reserve (2 m + d_min); on the goal the fallback keeps flying its line.
        (
            (
                "scenario.mission.num_headings=4",
                "scenario.uav.speed_mps=22.5",
                "scenario.mission.num_slots=22",
            ),
            {},
            0,
        ),
    ],
    ids=["notra-15mps", "learned-4-headings"],
)
def test_uav_on_its_goal_early_keeps_the_constant_speed(overrides, options, heading):
    env = make_env(*overrides, **options)
    base = random_policy(0)

    def east(e: SwarmEnv) -> np.ndarray:
        a = base(e)
        m = e.action_masks()
        a[:, 0] = np.where(m[:, heading], heading, a[:, 0])
        return a

    run_episode(env, east)


# --------------------------------------------------------------------------------------
# Per-antenna MA mode (eq. problem_c7)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("point", [0, 24, 48, 6])
def test_all_antennas_on_one_grid_point(point):
    """Every UAV puts its M antennas on grid point ``point`` (corner, centre, corners): the
    resolver moves M - 1 of them; spacing and region hold."""
    env = make_env(ma_mode="antenna")
    m = env.scenario.config.ma.num_antennas

    def policy(e: SwarmEnv) -> np.ndarray:
        a = random_actions(e, np.random.default_rng(e.slot))
        a[:, 2:] = point
        return a

    chk = run_episode(env, policy)
    assert all(i["overrides"]["ma_spacing"] == 5 * (m - 1) for i in chk.infos)


def test_adjacent_grid_points_closer_than_the_minimum_spacing():
    """A 21 x 21 grid (pitch 0.4 lambda < d~_min = 0.5 lambda): antennas on a 2 x 2 block of
    adjacent points all conflict; the resolver restores the spacing."""
    env = make_env("scenario.ma.grid_points_per_axis=21", ma_mode="antenna")
    n = 21
    pitch = np.diff(np.unique(env.scenario.ma_grid_m[:, 0]))[0]
    assert pitch < env.scenario.ma_min_spacing_m

    def policy(e: SwarmEnv) -> np.ndarray:
        a = random_actions(e, np.random.default_rng(e.slot))
        g = 10 * n + 10 + (e.slot % 5)
        a[:, 2:] = [g, g + 1, g + n, g + n + 1]
        return a

    chk = run_episode(env, policy)
    assert all(i["overrides"]["ma_spacing"] > 0 for i in chk.infos)


def test_ma_spacing_resolver_on_a_saturated_grid():
    env = make_env(
        "scenario.ma.grid_points_per_axis=3",
        "scenario.ma.min_spacing_wavelengths=6",
        "scenario.ma.nominal_spacing_wavelengths=6",
        ma_mode="antenna",
    )
    chk = Checker(env)
    chk.start(*env.reset(seed=0))
    a = random_actions(env, np.random.default_rng(0))
    a[:, 2:] = 1
    masks = env.action_masks().copy()
    chk.step(env.step(a), masks)


# --------------------------------------------------------------------------------------
# Collision resolver (eq. mobility_collision)
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("target", ["centre", "uav0", "uav2", "outward"])
def test_adversarial_headings_quick(target):
    env = make_env()
    targets = {
        "centre": area_centre,
        "uav0": lambda e: e.positions[0],
        "uav2": lambda e: e.positions[2],
        "outward": outward_targets,
    }[target]
    chk = run_episode(env, steer(targets, random_policy(3), link=GBS), seed=3)
    if target == "centre":
        assert chk.overrides["collision"] > 0  # the resolver was exercised


def _mirror_targets(e: SwarmEnv) -> np.ndarray:
    """Every UAV heads for the middle of the area at its mirrored goal height: neighbours
    swap sides and their paths must cross again late, with little slack left."""
    g = e.scenario.goals_m
    return np.stack([np.full(len(g), 250.0), 500.0 - g[:, 1]], 1)


def test_crossing_paths_late_in_the_mission_u8_dmin10():
    env = make_env("scenario.uav.count=8", "scenario.uav.min_separation_m=10")

    def policy(e: SwarmEnv) -> np.ndarray:
        a = np.zeros((e.num_agents, 3), np.int64)
        a[:, 2] = 4  # zero shift
        lm = e.action_masks()[:, segments(e)[1]]
        a[:, 1] = np.argmax(lm, axis=1)
        tgt = _mirror_targets(e)
        for u in range(e.num_agents):
            a[u, 0] = heading_towards(e, u, tgt[u] - e.positions[u])
        return a

    run_episode(env, policy)


def test_random_policy_u20_dmin5_infeasible():
    env = make_env("scenario.uav.count=20", "scenario.uav.min_separation_m=5")
    run_episode(env, random_policy(462891), seed=341)


# --------------------------------------------------------------------------------------
# Paper-size runs (U = 20, N = 40, N_ff = 2)
# --------------------------------------------------------------------------------------


def paper_env(fast: tuple[str, ...] = FAST, **options) -> SwarmEnv:
    return make_env(profile="paper", fast=fast, **options)


@pytest.mark.slow
def test_paper_size_random_policy():
    env = paper_env()
    assert env.num_agents == 20 and env.num_slots == 40
    run_episode(env, random_policy(2026), seed=2026)


@pytest.mark.slow
def test_paper_size_everyone_to_the_centre_on_the_gbs():
    """20 UAVs converge on the area centre and all ask the GBS (C = 8): capacity binds, the
    collision resolver works; every constraint holds."""
    env = paper_env(fast=CHEAP)
    chk = run_episode(env, steer(area_centre, random_policy(1), link=GBS), seed=1)
    assert chk.overrides["collision"] > 0 and chk.overrides["link"] > 0
    assert max(int(np.sum(links == GBS)) for links in chk.links) == 8


@pytest.mark.slow
def test_paper_size_nolink_and_notra():
    env = paper_env(link="gbs", trajectory="straight")
    chk = run_episode(env, random_policy(3), seed=3)
    for links in chk.links:
        assert np.sum(links == GBS) == 8 and np.sum(links < 0) == 12
