"""Shared checks of the SwarmEnv tests (Sec. II-C constraints, Sec. IV-B masks and resolver).

Every constraint is checked independently of the environment's own counters
(``info["violations"]`` must be zero as well, but it is not what the tests rely on): from
``env.positions``, ``env.links``, ``env.ma_positions``, ``env.history()`` and the scenario's
area, goals, capacities, ``d_min``, MA region half-width and minimum MA spacing:

* eq. mobility_init_final: starts at ``q_ini``, exactly on ``q_fin`` after slot N, and the goal
  stays reachable at the constant speed, ``||q[n] - q_fin|| <= (N - n) v delta_D``;
* eq. mobility_speed: every flown step is exactly ``v delta_D`` long, except the landing
  (``<= v delta_D``, the documented deviation of ``sagin.env.actions``);
* eq. mobility_boundary, eq. mobility_collision, eq. association_capacity, eq. problem_c7 and
  the MA region ``[-D, D]^2``;
* with ``scenario.mission.collision_check: segment``, ``d_min`` on the flown segments too
  (their closest approach, every pair and slot), and heading masks that keep each UAV's move
  followed by its forced flight to the goal clear of the others' forced flights.

:class:`Checker` and the helpers here serve ``test_env_*.py`` and ``test_env_properties.py``.
Environments use the ``quick`` profile (5 UAVs) and ``csi="perfect"``; where the physics does not
matter they use the cheap :data:`CHEAP` overrides, the physics checks use :data:`FAST`. The
paper-size runs (U = 20, N = 40, N_ff = 2) are marked ``slow``.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import pytest
from hypothesis import HealthCheck, settings

from sagin.config import load_config
from sagin.env.resolver import closest_approach_m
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


def hyp(n: int) -> settings:
    """Hypothesis settings of the environment's property tests: ``n`` derandomized examples."""
    return settings(
        derandomize=True,
        deadline=None,
        max_examples=n,
        suppress_health_check=[HealthCheck.too_slow],
    )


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
        self.csi_counts = env.options.csi == "perfect" if csi_counts is None else csi_counts
        self.cruise_w = float(propulsion_power_w(cfg.uav.speed_mps, cfg.uav.propulsion))
        self.segment = cfg.mission.collision_check == "segment"

    @property
    def goals(self) -> np.ndarray:
        """The mission's goals (``mission.layout: random`` draws them at every reset)."""
        return self.env.scenario.goals_m

    def forced_paths(self, q: np.ndarray, n: int) -> np.ndarray:
        """Instants ``n ... N`` of UAVs at ``q`` (..., U, 2) that fly the forced move in every
        slot: one step toward the goal (through it, when closer; along the start-goal line on
        it), onto the goal in the last slot; (..., U, N - n + 1, 2)."""
        line = self.goals - self.env.scenario.starts_m
        line_dir = line / np.linalg.norm(line, axis=1, keepdims=True)
        out = [q]
        for m in range(n, self.n_slots):
            if m + 1 == self.n_slots:
                q = np.broadcast_to(self.goals, q.shape)
            else:
                to_goal = self.goals - q
                dist = np.linalg.norm(to_goal, axis=-1, keepdims=True)
                q = q + self.step_m * np.where(
                    dist > TOL_M, to_goal / np.maximum(dist, 1e-300), line_dir
                )
            out.append(q)
        return np.stack(out, axis=-2)

    def closest(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Closest approach over all slots of paths ``a`` and ``b`` (..., T + 1, 2)."""
        return closest_approach_m(a[..., :-1, :], a[..., 1:, :], b[..., :-1, :], b[..., 1:, :]).min(
            axis=-1
        )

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
            if self.segment:
                # every pair (i, j): i's move with heading k then its forced flight, against
                # j's forced flight from where it is now
                plans = self.forced_paths(p, n)  # (U, T + 1, 2)
                tails = self.forced_paths(nxt.transpose(1, 0, 2), n + 1)  # (K, U, T, 2)
                cand = np.concatenate([np.broadcast_to(p[None, :, None], (k, self.u, 1, 2)),
                                       tails], axis=2).transpose(1, 0, 2, 3)  # fmt: skip
                gap = self.closest(cand[:, :, None], plans[None, None])  # (U, K, U)
                gap[np.arange(self.u), :, np.arange(self.u)] = np.inf
                clear = gap.min(axis=2) >= self.d_min - TOL_M
                had = heading.any(axis=1)  # UAVs with a heading before the segment rule
                heading &= np.where(had[:, None], clear, True)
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
        """Every change the resolver made to allowed ``actions`` is counted (resolver.py)."""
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
        if self.segment and self.u > 1:
            iu = np.triu_indices(self.u, 1)
            d = closest_approach_m(prev[:, None], env.positions[:, None], prev[None],
                                   env.positions[None])[iu]  # fmt: skip
            assert d.min() >= self.d_min - TOL_M, f"collision between slots {n - 1}, {n}: {d.min()}"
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
