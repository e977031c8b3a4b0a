"""SwarmEnv: the whole UAV swarm as arrays (Sec. IV-B, Algorithm 1 lines 4-13).

==================== ===================================================================
agents               ``U`` UAVs (``scenario.uav.count``), homogeneous
action (per UAV)     MultiDiscrete ``[K_dir, B, N_sh]`` (``shift`` mode) or
                     ``[K_dir, B, G, ..., G]`` (``antenna`` mode); see :mod:`sagin.env.actions`
masks                ``action_masks()``: (U, sum(nvec)) bool, sb3-contrib's flattened form
local observation    (U, D_local) float32, eq. uav_observation_feature: own state ``x_u``
                     (position, goal, slack, remaining slots, last link, candidate channel
                     gains of every (link, shift), last MA configuration), the ``K_nb`` nearest
                     neighbours within range (relative position, present flag), BS loads;
                     with ``lookahead=True`` also the candidate gains of every (link, shift)
                     at the position each heading leads to (``K_dir B N_sh`` more values);
                     with ``rank_feature=True`` the UAV's rank on every BS among the swarm
                     (``B`` more values, :meth:`SwarmEnv.gain_ranks`)
global state         (U, D_global) float32, eq. uav_state_feature: every UAV's ``x_v``
                     (same order for all agents) and the BS loads; for the centralized critic
reward               ``beta r_ind + (1 - beta) mean_v r_ind`` (eq. reward_sec and the hybrid
                     reward), ``r_ind = SEE_u / SEE_ref`` with ``SEE_ref = B / P(v)``: the SEE of
                     1 bit/s/Hz at cruise power, so a reward is a power-weighted spectral
                     efficiency of O(1-20)
episode              ``N`` slots; the last step lands every UAV on its goal; it ends with
                     ``truncated=True`` (a time limit), ``terminated=False``
==================== ===================================================================

Observations and rewards come from the configured CSI source (``ckm`` or ``perfect``); the
metrics in ``info`` are always computed on the true channel (``true_metrics=True``), so CKM
error shows up as lost SEE. ``reset(seed=s)`` makes the whole episode a function of ``s`` and
the actions.

Version history: v0 first release; v1 (this) the ``lookahead`` observation and ``credit``
reward options, per-mission layouts (``mission.layout: random``) and the planning API
:meth:`SwarmEnv.lookahead_gains` (the defaults' missions unchanged).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, NamedTuple, TypedDict

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from sagin.ckm.csi import CKMCSI, CSISource, MissionWorld, PerfectCSI
from sagin.ckm.map import ChannelKnowledgeMap, load_or_build
from sagin.config import Config, ConfigError
from sagin.env import actions as act
from sagin.env.options import EnvOptions
from sagin.env.reward import SlotOutcome, check_rewards, get_reward
from sagin.phy import channel
from sagin.phy.energy import propulsion_power_w
from sagin.phy.link import (
    SlotRates,
    dominant_left_singular_vectors,
    effective_channels,
    visible_links,
)
from sagin.phy.scenario import GBS, Scenario, build_scenario, random_start_goal_layout

__all__ = ["EnvOptions", "SlotPlan", "SwarmEnv"]


class SlotPlan(NamedTuple):
    """What one slot executes after the masks and the joint resolver (:meth:`SwarmEnv.preview`)."""

    positions_m: NDArray[np.float64]
    """(U, 2) positions at the next slot instant [m]."""
    flown_m: NDArray[np.float64]
    """(U,) distance flown in the slot [m]."""
    links: NDArray[np.int64]
    """(U,) serving BS, -1 for unserved."""
    ma_index: NDArray[np.int64]
    """(U, 1) shift index or (U, M) grid indices of the MA configuration."""
    ma_positions_m: NDArray[np.float64]
    """(U, M, 2) MA positions [m]."""
    overrides: act.Overrides
    """What the resolver changed."""
    features: NDArray[np.float64] | None
    """(U, B, N_sh) candidate gains at the new positions (None when not needed)."""
    config_gains: NDArray[np.float64]
    """(U, B) channel gain of each UAV's executed MA configuration on every BS (linear)."""


class _EpisodeTotals(TypedDict):
    """The episode's running totals, summed in place slot by slot."""

    bits: NDArray[np.float64]
    """(U,) secrecy bits delivered to each UAV."""
    joules: NDArray[np.float64]
    """(U,) propulsion energy of each UAV [J]."""
    overrides: NDArray[np.int64]
    """(len(Overrides._fields),) int64 :class:`~sagin.env.actions.Overrides` counts, summed."""


class SwarmEnv:
    """The swarm POMDP of Sec. IV-B stepped for all UAVs at once.

    :param config: the run's configuration (scenario, CKM settings).
    :param options: the variant (CSI source, ablations).
    :param scenario: a prebuilt scenario of ``config.scenario`` (built if None).
    :param ckm: a prebuilt map (loaded from the cache or built if None and ``csi == "ckm"``).
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}
    render_mode: str | None = None
    """No interactive rendering; PNG plots are in :mod:`sagin.plots.render`."""

    def __init__(
        self,
        config: Config,
        options: EnvOptions | None = None,
        scenario: Scenario | None = None,
        ckm: ChannelKnowledgeMap | None = None,
    ) -> None:
        self.config = config
        self.options = options or EnvOptions()
        sc = scenario or build_scenario(config.scenario)
        self.world = MissionWorld(sc)
        """The current mission's world, shared with the CSI source and the true channel: a
        mission that draws its own layout or Eves replaces it once, for all of them."""
        self._base_scenario = sc
        opt = self.options
        s_cfg = sc.config
        self.csi: CSISource
        self.ckm: ChannelKnowledgeMap | None
        if opt.csi == "ckm":
            self.ckm = ckm or load_or_build(sc, config.ckm, progress=False)
            self.csi = CKMCSI(self.world, self.ckm)
        else:
            self.ckm = ckm
            self.csi = PerfectCSI(self.world)
        # The true channel that scores every slot (a source never asked to acquire: no counts).
        self._truth = self.csi if self.csi.is_true_channel else PerfectCSI(self.world)
        self._reward = get_reward(opt.credit)
        """The reward function named by ``options.credit`` (:data:`sagin.env.reward.REWARDS`)."""
        self.num_agents = sc.num_uavs
        self.num_slots = s_cfg.mission.num_slots
        self.step_m = s_cfg.uav.speed_mps * s_cfg.mission.slot_s
        if opt.trajectory == "straight" and s_cfg.uav.edge_margin_m < self.step_m:
            raise ConfigError(
                f"scenario.uav.edge_margin_m: straight trajectories overshoot the goal by up to "
                f"v*delta_D = {self.step_m} m, more than the margin {s_cfg.uav.edge_margin_m} m"
            )
        a = s_cfg.area
        self.area_lo = np.array([a.x_min_m, a.y_min_m])
        self.area_hi = np.array([a.x_max_m, a.y_max_m])
        self.directions = act.heading_vectors(s_cfg.mission.num_headings)
        self.layout = act.ActionLayout(
            num_headings=s_cfg.mission.num_headings,
            num_links=sc.num_bs,
            ma_mode=opt.ma_mode,
            num_shifts=len(sc.ma_shifts_m),
            num_grid_points=len(sc.ma_grid_m),
            num_antennas=sc.config.ma.num_antennas,
        )
        half = sc.ma_region_half_width_m + act.TOL_M
        shifted = sc.ma_nominal_m[None] + sc.ma_shifts_m[:, None, :]
        self._shift_ok = np.all(np.abs(shifted) <= half, axis=(1, 2))  # eq. mask_ma
        self._grid_ok = np.all(np.abs(sc.ma_grid_m) <= half, axis=1)
        self.nominal_shift = int(np.argmin(np.linalg.norm(sc.ma_shifts_m, axis=1)))
        """Index of the rigid-body shift closest to zero: the array at its nominal place."""
        self._set_layout(sc.starts_m, sc.goals_m)
        self._reserve_m = act.slack_reserve_m(s_cfg.uav.min_separation_m)
        self._segment: act.SegmentPaths | None = None
        """The slot's future paths when ``mission.collision_check`` is ``segment``."""
        self._nominal_grid = np.argmin(
            np.linalg.norm(sc.ma_grid_m[None] - sc.ma_nominal_m[:, None], axis=-1), axis=1
        )
        self._probe_configs = shifted  # (S, M, 2): candidate configurations for features
        self._snr_scale = sc.tx_power_w / sc.uav_noise_w  # (B,)
        cruise = float(propulsion_power_w(s_cfg.uav.speed_mps, s_cfg.uav.propulsion))
        self.see_ref_bpj = s_cfg.uav.bandwidth_hz / cruise
        # Spaces, built once and returned as the same objects.
        self.action_space = spaces.MultiDiscrete(self.layout.nvec)
        d_state = self._state_dim()
        self._lookahead_dim = (
            self.layout.num_headings * sc.num_bs * len(sc.ma_shifts_m) if opt.lookahead else 0
        )
        self._eve_dim = (
            (1 + (self.layout.num_headings if opt.lookahead else 0)) * len(sc.eavesdropped)
            if opt.eve_feature
            else 0
        )
        self._rank_dim = sc.num_bs if opt.rank_feature else 0
        d_local = (
            d_state
            + self._lookahead_dim
            + self._eve_dim
            + self._rank_dim
            + 3 * opt.num_neighbors
            + sc.num_bs
        )
        d_global = self.num_agents * d_state + sc.num_bs
        self.observation_space = spaces.Dict(
            {
                "local": spaces.Box(-np.inf, np.inf, (d_local,), np.float32),
                "global": spaces.Box(-np.inf, np.inf, (d_global,), np.float32),
            }
        )
        self._rng = np.random.default_rng()
        self._started = False

    @property
    def scenario(self) -> Scenario:
        """The static world of the current mission (:attr:`world`; its starts, goals and Eves
        change per mission with ``mission.layout`` or ``mission.eve: random``; the channel
        geometry never does)."""
        return self.world.scenario

    # ------------------------------------------------------------------ state features

    def _ma_dim(self) -> int:
        return (
            self.layout.num_shifts
            if self.options.ma_mode == "shift"
            else 2 * self.layout.num_antennas
        )

    def _state_dim(self) -> int:
        sc = self.scenario
        return 2 + 2 + 2 + (sc.num_bs + 1) + sc.num_bs * len(sc.ma_shifts_m) + self._ma_dim()

    def link_feature_columns(self) -> NDArray[np.int64]:
        """(B, F) columns of ``obs["local"]`` that describe BS ``b``, the same kinds in the
        same order for every BS: whether ``b`` is the UAV's current link, its candidate gain
        features of every rigid-body shift, with ``lookahead`` those at every heading's next
        position (heading-major), with ``rank_feature`` its rank (:meth:`gain_ranks`), and
        its load.

        For link heads that score every BS with one shared function of its own features
        (``MAPPOPolicy(link_head_columns=...)``, ``train.link_head: per_bs``).
        """
        sc = self.scenario
        nb, ns, nk = sc.num_bs, len(sc.ma_shifts_m), self.layout.num_headings
        link0 = 2 + 2 + 2  # position, goal, slack, remaining slots
        gains0 = link0 + nb + 1
        d_local = int(self.observation_space["local"].shape[0])  # type: ignore[index]
        rows = []
        for b in range(nb):
            cols = [link0 + 1 + b] + [gains0 + b * ns + s for s in range(ns)]
            if self.options.lookahead:
                la0 = self._state_dim()
                cols += [la0 + (k * nb + b) * ns + s for k in range(nk) for s in range(ns)]
            if self.options.rank_feature:
                cols.append(self._state_dim() + self._lookahead_dim + self._eve_dim + b)
            cols.append(d_local - nb + b)
            rows.append(cols)
        return np.asarray(rows, np.int64)

    # ------------------------------------------------------------------ gym-like API

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        """Start a mission at the start positions; fast fading seeded by ``seed``.

        ``options`` is accepted for the Gymnasium/PettingZoo signature and not used.
        """
        del options
        if seed is not None or not self._started:
            ss = np.random.SeedSequence(seed)
            true_ss, ckm_ss, layout_ss = ss.spawn(3)
            self._rng = np.random.default_rng(true_ss)
            self._rng_csi = np.random.default_rng(ckm_ss)
            self._rng_layout = np.random.default_rng(layout_ss)
        mission = self.config.scenario.mission
        if mission.layout == "random" or mission.eve == "random":
            starts, goals = (
                random_start_goal_layout(self.config.scenario, self._rng_layout)
                if mission.layout == "random"
                else (self._base_scenario.starts_m, self._base_scenario.goals_m)
            )
            eve = None
            if mission.eve == "random":  # after the layout: its draws stay as they were
                base = self._base_scenario.eve_positions_m
                eve = np.empty_like(base)
                for e in range(len(base)):  # Eve 0 first: one Eve draws as she always did
                    xy = self._rng_layout.uniform(self.area_lo, self.area_hi)
                    eve[e] = [xy[0], xy[1], base[e, 2]]
            self._set_layout(starts, goals, eve)
        sc = self.scenario
        u = self.num_agents
        self.slot = 0
        self.positions = sc.starts_m.copy()
        if sc.config.mission.collision_check == "segment":
            self._check_fallback_paths_clear()
        self.links = np.full(u, -1, np.int64)
        self.load = np.zeros(sc.num_bs, np.int64)
        if self.options.ma_mode == "shift":
            self.ma_index = np.full((u, 1), self.nominal_shift, np.int64)
        else:
            self.ma_index = np.broadcast_to(
                self._nominal_grid, (u, self.layout.num_antennas)
            ).copy()
        self.ma_positions = np.broadcast_to(sc.ma_nominal_m, (u, *sc.ma_nominal_m.shape)).copy()
        self.csi.reset_counters()
        self._history: dict[str, list[NDArray[Any]]] = {
            "positions_m": [self.positions.copy()],
            "ma_positions_m": [self.ma_positions.copy()],
            "links": [],
            "secrecy_rate_bps_hz": [],
        }
        self._episode: _EpisodeTotals = {
            "bits": np.zeros(u),
            "joules": np.zeros(u),
            "overrides": np.zeros(len(act.Overrides._fields), np.int64),
        }
        self._observe()
        self._started = True
        return self._obs(), {"slot": 0}

    def action_masks(self) -> NDArray[np.bool_]:
        """(U, sum(nvec)) masks of the current slot (eqs. mask_dir, mask_link, mask_ma).

        After the mission's last slot no action follows; the last slot's masks stay. Returns a
        copy: editing it cannot change what the environment accepts.
        """
        return self._masks.copy()

    def step(
        self, actions: NDArray[np.int64]
    ) -> tuple[dict[str, NDArray[np.float32]], NDArray[np.float64], bool, bool, dict[str, Any]]:
        """Execute one slot for all UAVs: ``(obs, rewards (U,), terminated, truncated, info)``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.slot >= self.num_slots:
            raise RuntimeError("the mission is over: call reset()")
        sc, opt = self.scenario, self.options
        a, invalid = self._check_masked(self.layout.check(actions, self.num_agents))
        n_next = self.slot + 1
        plan = self._plan(a, acquire=True)
        nxt, links, ma_pos, flown = plan.positions_m, plan.links, plan.ma_positions_m, plan.flown_m
        feats_next = plan.features
        assert feats_next is not None

        reward_rates, true_rates = self._slot_rates(plan)
        speed = flown / sc.config.mission.slot_s
        power = propulsion_power_w(speed, sc.config.uav.propulsion)
        bw, dt = sc.config.uav.bandwidth_hz, sc.config.mission.slot_s
        r_true = true_rates.ergodic_rate()
        outcome = SlotOutcome(
            reward_rates.ergodic_rate(),
            power,
            links,
            plan.config_gains,
            self._snr_scale,
            bw,
            self.see_ref_bpj,
        )
        rewards = self._reward(outcome, opt)
        check_rewards(rewards, self.num_agents, n_next)

        # Commit the new state.
        self.positions, self.links, self.slot = nxt, links, n_next
        self.load = np.bincount(links[links >= 0], minlength=sc.num_bs)
        self.ma_index, self.ma_positions = plan.ma_index, ma_pos
        self._feats = feats_next
        bits, joules = bw * r_true * dt, power * dt
        ep = self._episode
        ep["bits"] += bits
        ep["joules"] += joules
        overrides = plan.overrides._replace(invalid=invalid)
        ep["overrides"] += np.array(overrides)
        hist = self._history
        hist["positions_m"].append(nxt.copy())
        hist["ma_positions_m"].append(ma_pos.copy())
        hist["links"].append(links.copy())
        hist["secrecy_rate_bps_hz"].append(r_true.copy())
        truncated = self.slot >= self.num_slots
        if not truncated:
            self._observe(feats=feats_next)
        info = self._info(bits, joules, power, links, overrides, true_rates.ergodic_rate())
        if truncated:
            info["episode"] = self._episode_info()
        return self._obs(), rewards, False, truncated, info

    def _slot_rates(self, plan: SlotPlan) -> tuple[SlotRates, SlotRates]:
        """``(reward's, true)`` link-layer rates of the executed ``plan``.

        The reward comes from the CSI source, the metrics from the true channel. The reward
        scores the decision at the next position, or (``reward_position: current``) at the
        position the observation describes, with the same fading draw. A source that is the
        true channel (:attr:`~sagin.ckm.csi.CSISource.is_true_channel`) draws the true fading
        stream once for both; any other draws its own stream, and the true stream feeds
        nothing else, so it is drawn only where it is used (``true_metrics``).
        """
        sc, opt = self.scenario, self.options
        nxt, links, ma_pos, n_next = (
            plan.positions_m,
            plan.links,
            plan.ma_positions_m,
            self.slot + 1,
        )
        at, at_slot = (
            (nxt, n_next) if opt.reward_position == "next" else (self.positions, self.slot)
        )
        if self.csi.is_true_channel:
            fading = channel.draw_fast_fading(self._rng, sc)
            true_rates = self.csi.slot_rates(nxt, links, ma_pos, n_next, fading)
            if opt.reward_position == "next":
                return true_rates, true_rates
            return self.csi.slot_rates(at, links, ma_pos, at_slot, fading), true_rates
        fading_csi = channel.draw_fast_fading(self._rng_csi, sc)
        reward_rates = self.csi.slot_rates(at, links, ma_pos, at_slot, fading_csi)
        if not opt.true_metrics:
            return reward_rates, reward_rates
        fading = channel.draw_fast_fading(self._rng, sc)
        return reward_rates, self._truth.slot_rates(nxt, links, ma_pos, n_next, fading)

    # ------------------------------------------------------------------ for optimizers
    # The planning API: what an optimizer or a heuristic may read besides the observation
    # (masks, positions, links, loads and the attributes above are public too):
    # :meth:`preview`, :meth:`visible_links`, :attr:`candidate_gains`, :attr:`nominal_shift`,
    # :meth:`lookahead_positions`, :meth:`lookahead_gains`, :meth:`proposed_positions`.

    @property
    def candidate_gains(self) -> NDArray[np.float64]:
        """(U, B, N_sh) static beamforming gain (linear) of every (link, rigid-body shift) at
        the current positions, as the UAVs know it (the map under the CKM, the true channel
        under perfect CSI): what the observation's features are made of. Read-only."""
        if not self._started:
            raise RuntimeError("call reset() before candidate_gains")
        view = self._feats.view()
        view.flags.writeable = False
        return view

    def preview(self, actions: NDArray[np.int64]) -> SlotPlan:
        """What :meth:`step` would execute for ``actions``, without committing anything.

        For optimizers that score candidate decisions (the AO baselines): the resolved
        positions, links and MA configuration of the next slot. Counts no CSI acquisition
        (the caller counts its own probes) and draws no randomness.

        :raises InvalidActionError: as :meth:`step` with ``invalid_action="raise"``.
        """
        if not self._started:
            raise RuntimeError("call reset() before preview()")
        if self.slot >= self.num_slots:
            raise RuntimeError("the mission is over: call reset()")
        a, invalid = self._check_masked(self.layout.check(actions, self.num_agents))
        plan = self._plan(a, acquire=False)
        return plan._replace(overrides=plan.overrides._replace(invalid=invalid))

    def lookahead_positions(self) -> NDArray[np.float64]:
        """(U, K_dir, 2) position each heading leads to in this slot (before the collision
        resolver): :meth:`proposed_positions` of every heading at once [m]."""
        k = self.layout.num_headings
        u = self.num_agents
        per_heading = [self._proposed(np.full(u, h, np.int64))[0] for h in range(k)]
        return np.stack(per_heading, axis=1)

    def lookahead_gains(self, acquire: bool = True) -> NDArray[np.float64]:
        """(U, K_dir, B, N_sh) candidate gains of every (link, rigid-body shift) at the position
        each heading leads to, from the environment's CSI source (linear, as
        :meth:`sagin.ckm.csi.CSISource.candidate_gains`).

        What a one-step look-ahead needs: the reward of a slot is scored at the next position.
        Under the CKM this reads the map only; under perfect CSI it counts ``K_dir``
        acquisitions per UAV when ``acquire`` (the AO baselines' accounting of probed
        positions). A heading that would leave the area (masked) is read at the nearest point
        of the area.
        """
        if not self._started:
            raise RuntimeError("call reset() before lookahead_gains()")
        return self._lookahead_gains(acquire)

    def _lookahead_gains(self, acquire: bool) -> NDArray[np.float64]:
        # A heading that leaves the area is masked; its features are read at the boundary
        # point instead (the map ends there), never at a position the UAV can fly to.
        pos = np.clip(self.lookahead_positions(), self.area_lo, self.area_hi)  # (U, K, 2)
        u, k = pos.shape[:2]
        gains = self.csi.candidate_gains(
            pos.reshape(u * k, 2),
            min(self.slot + 1, self.num_slots),
            self._probe_configs,
            agents=[],
        )
        if acquire:
            self.csi.acquire(None, count=k)
        return gains.reshape(u, k, *gains.shape[1:])

    def eve_margins(
        self, positions_m: NDArray[np.float64], ma_positions_m: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(n, G) single-user secrecy margin on each GBS link at each position [bit/s/Hz].

        ``log2(1 + P_G G / sigma^2) - max_e log2(1 + P_G |g_e w|^2 / sigma_e^2)``: the UAV's
        rate if the GBS served it alone with the matched beam ``w`` of its static channel (fast
        fading set to 1; gain ``G = sigma_max^2``), minus the strongest Eve's rate on that beam
        from the known Eve channels (their static parts). Negative where an Eve would hear the
        beam better than the UAV. From the CSI source's paths (the map under the CKM): no
        acquisition. ``G`` is the number of eavesdropped links (1 in the paper: the GBS).

        :param positions_m: (n, 2) positions [m]. :param ma_positions_m: (n, M, 2) MA
            configurations [m].
        """
        sc = self.scenario
        n = len(positions_m)
        paths = sc.config.channel.num_paths
        out = np.empty((n, len(sc.eavesdropped)))
        for g, b in enumerate(sc.eavesdropped):
            h = self.csi.a2g_factors(b, positions_m, ma_positions_m, np.ones((1, n, paths)))
            h_eff = effective_channels(h, dominant_left_singular_vectors(h))[0]  # (n, K)
            gain = np.sum(np.abs(h_eff) ** 2, axis=-1)  # sigma_max^2
            p = float(sc.tx_power_w[b])
            g_e = np.stack(  # (E, K): each Eve's static channel
                [self.csi.eve_channel(np.ones((1, paths)), b, e)[0] for e in range(sc.num_eves)]
            )
            leak = np.abs(np.conj(h_eff) @ g_e.T) ** 2 / np.maximum(gain, 1e-300)[:, None]
            eve_rate = np.max(np.log2(1.0 + p * leak / sc.eve_noises_w), axis=1)  # strongest
            out[:, g] = np.log2(1.0 + p * gain / sc.uav_noise_w) - eve_rate
        return out

    def gain_ranks(self, gains: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(U, B) where each UAV's best candidate gain on each BS ranks among the swarm's:
        the fraction of the other UAVs whose gain is lower (ties count half), so 0 is the
        weakest UAV on that BS and 1 the strongest; 0.5 for a swarm of one.

        :param gains: (U, B, N_sh) candidate gains (default: :attr:`candidate_gains`).
        """
        g = (self._feats if gains is None else gains).max(axis=-1)  # (U, B)
        u = g.shape[0]
        if u == 1:
            return np.full_like(g, 0.5)
        lower = (g[None, :, :] < g[:, None, :]).sum(axis=1)  # (U, B): others below u
        ties = (g[None, :, :] == g[:, None, :]).sum(axis=1) - 1
        return (lower + 0.5 * ties) / (u - 1)

    def _eve_feature(self) -> NDArray[np.float64]:
        """(U, G [+ G K_dir]) :meth:`eve_margins` at the current (and look-ahead) positions."""
        u = self.num_agents
        out = [self.eve_margins(self.positions, self.ma_positions)]
        if self.options.lookahead:
            pos = np.clip(self.lookahead_positions(), self.area_lo, self.area_hi)
            k = pos.shape[1]
            ma = np.repeat(self.ma_positions, k, axis=0)
            out.append(self.eve_margins(pos.reshape(u * k, 2), ma).reshape(u, -1))
        return np.concatenate(out, axis=1)

    @property
    def snr_scale(self) -> NDArray[np.float64]:
        """(B,) transmit power over the UAV's noise power, ``P_b / sigma^2``: a candidate gain
        times this is the single-user receive SNR (linear)."""
        return self._snr_scale

    def proposed_positions(self, headings: NDArray[np.int64]) -> NDArray[np.float64]:
        """(U, 2) positions after the move with heading indices ``headings`` (U,), before the
        collision resolver: the goal direction where the heading is forced (fallback, NoTra),
        the goal itself in the last slot."""
        return self._proposed(np.asarray(headings, np.int64))[0]

    # ------------------------------------------------------------------ internals

    def _proposed(
        self, headings: NDArray[np.int64]
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
        sc = self.scenario
        # On the goal the goal direction is undefined: keep the constant speed along the
        # start-goal line (away and back; the edge margin covers one step, checked for NoTra).
        goal_dir = act.goal_directions(self.positions, sc.goals_m, self._line_dir)
        if self.options.trajectory == "straight":
            dirs = goal_dir
            forced = np.ones(self.num_agents, bool)
        else:
            dirs = self.directions[headings]
            forced = self._heading_fallback.copy()
            dirs = np.where(forced[:, None], goal_dir, dirs)
        if self.slot + 1 >= self.num_slots:  # the last move lands on the goal
            return sc.goals_m.copy(), forced
        return self.positions + self.step_m * dirs, forced

    def _plan(self, a: NDArray[np.int64], acquire: bool) -> SlotPlan:
        """Resolve checked actions ``a`` into the next slot's executed decisions."""
        sc, opt = self.scenario, self.options
        n_next = self.slot + 1

        # Trajectory: masked heading -> proposed move -> joint collision resolution.
        proposed, forced = self._proposed(a[:, 0])
        allowed_dirs = None
        if opt.trajectory == "learned" and n_next < self.num_slots:
            chosen = a[:, 0]

            def allowed_dirs(i: int) -> NDArray[np.float64]:
                return self._ranked_allowed_dirs(i, int(chosen[i]))

        if self._segment is not None:
            seg = self._segment
            agents = np.arange(self.num_agents)
            hard = forced | (opt.trajectory != "learned") | (n_next >= self.num_slots)
            requested = np.where(
                hard[:, None, None], seg.plans, seg.headings[agents, np.where(hard, 0, a[:, 0])]
            )
            reach = (self.num_slots - n_next) * self.step_m
            slack = reach - np.linalg.norm(proposed - sc.goals_m, axis=-1)
            alternatives = None
            if opt.trajectory == "learned":

                def alternatives(i: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
                    ks = self._ranked_allowed(i, int(a[i, 0]))
                    return seg.headings[i, ks, 1], seg.headings[i, ks]

            nxt, moved = act.resolve_segment_collisions(
                proposed,
                hard,
                requested,
                seg.plans,
                slack,
                sc.config.uav.min_separation_m,
                alternatives,
            )
        else:
            nxt, moved = act.resolve_collisions(
                self.positions,
                proposed,
                sc.goals_m,
                self.slot,
                self.num_slots,
                self.step_m,
                sc.config.uav.min_separation_m,
                self.area_lo,
                self.area_hi,
                allowed_dirs,
            )
        flown = np.linalg.norm(nxt - self.positions, axis=-1)
        heading_overrides = int(np.sum((forced & (opt.trajectory == "learned")) | moved))

        # MA configuration.
        ma_moved = 0
        if opt.ma == "fixed":
            ma_index = self.ma_index.copy()
            ma_pos = np.broadcast_to(sc.ma_nominal_m, self.ma_positions.shape).copy()
        elif opt.ma_mode == "shift":
            ma_index = a[:, 2:3].copy()
            ma_pos = sc.ma_nominal_m[None] + sc.ma_shifts_m[ma_index[:, 0]][:, None, :]
        else:
            ma_index, ma_moved = act.resolve_ma_spacing(a[:, 2:], sc.ma_grid_m, sc.ma_min_spacing_m)
            ma_pos = sc.ma_grid_m[ma_index]

        # Links: requests -> capacity resolution, by the chosen configuration's channel gain.
        feats_next = None
        if acquire or opt.ma_mode == "shift":
            # The observation's features at the new position: the slot's CSI acquisition.
            feats_next = self.csi.candidate_gains(
                nxt, n_next, self._probe_configs, agents=None if acquire else []
            )  # (U, B, S)
        chosen_gain = self._config_gains(nxt, n_next, ma_index, ma_pos, feats_next)
        visible = self.visible_links(nxt, n_next)
        requested = np.full(self.num_agents, GBS, np.int64) if opt.link == "gbs" else a[:, 1]
        links, link_changed = act.resolve_capacity(
            requested,
            self.links,
            chosen_gain,
            sc.capacity,
            self._link_mask & visible,
            reassign=opt.link == "learned",
        )
        overrides = act.Overrides(
            heading_overrides,
            int(moved.sum()),
            int(link_changed.sum()),
            int(np.sum(links < 0)),
            ma_moved,
            0,
        )
        return SlotPlan(nxt, flown, links, ma_index, ma_pos, overrides, feats_next, chosen_gain)

    def _set_layout(
        self,
        starts_m: NDArray[np.float64],
        goals_m: NDArray[np.float64],
        eve_m: NDArray[np.float64] | None = None,
    ) -> None:
        """Use ``starts_m`` and ``goals_m`` (U, 2) (and the Eves at ``eve_m`` (E, 3), if given)
        for the next missions: one new world, which the CSI source and the true channel read
        (:class:`~sagin.ckm.csi.MissionWorld`; Eve's channel is known to the GBS)."""
        if (
            starts_m is not self.scenario.starts_m
            or goals_m is not self.scenario.goals_m
            or eve_m is not None
        ):
            eve = self._base_scenario.eve_positions_m if eve_m is None else eve_m
            eve.setflags(write=False)
            self.world.scenario = dataclasses.replace(
                self._base_scenario, starts_m=starts_m, goals_m=goals_m, eve_positions_m=eve
            )
        line = goals_m - starts_m
        norm = np.linalg.norm(line, axis=1, keepdims=True)
        self._line_dir = np.where(norm > 0, line / np.maximum(norm, 1e-300), [1.0, 0.0])

    def _check_fallback_paths_clear(self) -> None:
        """The segment check's invariant at the start: the UAVs' straight start-goal flights
        (their fallback paths) keep ``d_min`` at every time, or no step is guaranteed."""
        sc = self.scenario
        paths = act.fallback_paths_m(
            self.positions, sc.goals_m, self._line_dir, 0, self.num_slots, self.step_m
        )
        hit = act.path_conflicts(paths, paths, sc.config.uav.min_separation_m)
        np.fill_diagonal(hit, False)
        if hit.any():
            i, j = (int(x) for x in np.argwhere(hit)[0])
            raise act.InfeasibleStepError(
                f"scenario.mission.collision_check=segment: UAVs {i} and {j} come within d_min "
                f"flying straight from their starts to their goals; the layout needs start-goal "
                f"lines that keep d_min at constant speed"
            )

    def visible_links(self, positions: NDArray[np.float64], slot: int) -> NDArray[np.bool_]:
        """(U, B) bool: which BSs UAVs at ``positions`` (U, 2) [m] can be served by at ``slot``
        (:func:`sagin.phy.link.visible_links` at this scenario's minimum elevation)."""
        sc = self.scenario
        return visible_links(sc, positions, slot, sc.config.leo.min_elevation_deg)

    def _observe(self, feats: NDArray[np.float64] | None = None) -> None:
        """Masks and features of the current slot (CKM/CSI features at the current position)."""
        sc = self.scenario
        if feats is None:
            feats = self.csi.candidate_gains(self.positions, self.slot, self._probe_configs)
        self._feats = feats
        h_mask, self._heading_fallback = act.heading_masks(
            self.positions,
            sc.goals_m,
            self.slot,
            self.num_slots,
            self.step_m,
            self.area_lo,
            self.area_hi,
            self.directions,
            self._reserve_m,
        )
        self._segment = None
        if sc.config.mission.collision_check == "segment":
            self._segment = act.segment_paths(
                self.positions,
                sc.goals_m,
                self._line_dir,
                self.slot,
                self.num_slots,
                self.step_m,
                self.directions,
            )
            if self.options.trajectory == "learned":
                h_mask, self._heading_fallback = act.segment_safe_heading_masks(
                    h_mask,
                    self._heading_fallback,
                    self._segment,
                    sc.goals_m,
                    self.positions,
                    self.directions,
                    sc.config.uav.min_separation_m,
                )
        if self.options.trajectory == "straight":
            h_mask = np.zeros_like(h_mask)
            h_mask[:, 0] = True  # the heading is ignored: one valid placeholder
        self._link_mask = act.link_masks(
            self.links, self.load, sc.capacity, self.visible_links(self.positions, self.slot)
        )
        l_mask = self._link_mask.copy()
        if self.options.link == "gbs":
            l_mask[:] = False
            l_mask[:, GBS] = True
        u = self.num_agents
        if self.options.ma_mode == "shift":
            m_mask = np.broadcast_to(self._shift_ok, (u, self.layout.num_shifts))
            if self.options.ma == "fixed":
                m_mask = np.zeros_like(m_mask)
                m_mask[:, self.nominal_shift] = True
            parts = [h_mask, l_mask, m_mask]
        else:
            g = np.broadcast_to(self._grid_ok, (u, self.layout.num_grid_points))
            parts = [h_mask, l_mask]
            for m in range(self.layout.num_antennas):
                gm = g.copy()
                if self.options.ma == "fixed":
                    gm[:] = False
                    gm[:, self._nominal_grid[m]] = True
                parts.append(gm)
        self._masks = np.concatenate(parts, axis=1)
        if self.options.lookahead:
            self._lookahead = self._lookahead_gains(acquire=True)
        if self.options.eve_feature:
            self._eve = self._eve_feature()

    def _check_masked(self, a: NDArray[np.int64]) -> tuple[NDArray[np.int64], int]:
        """Refuse (or resolve) sub-actions the current masks forbid; ``(actions, replaced)``.

        Resolution takes the allowed value nearest to the requested one: by angle for the
        heading, by index for the other dimensions.
        """
        offsets = self.layout.offsets
        allowed = self._masks[np.arange(len(a))[:, None], offsets[None] + a]
        if np.all(allowed):
            return a, 0
        if self.options.invalid_action == "raise":
            u, d = np.argwhere(~allowed)[0]
            raise act.InvalidActionError(
                f"UAV {u}: action[{d}] = {a[u, d]} is masked out in slot {self.slot}"
            )
        a = a.copy()
        bad = np.argwhere(~allowed)
        for u, d in bad:
            n = self.layout.nvec[d]
            ok = np.flatnonzero(self._masks[u, offsets[d] : offsets[d] + n])
            gap = np.abs(ok - a[u, d])
            if d == 0:  # headings are on a circle
                gap = np.minimum(gap, n - gap)
            a[u, d] = ok[np.argmin(gap)]
        return a, len(bad)

    def _ranked_allowed(self, i: int, chosen: int) -> NDArray[np.int64]:
        """UAV i's allowed heading indices, nearest in angle to its chosen one first."""
        k = self.layout.num_headings
        ok = np.flatnonzero(self._masks[i, :k])
        gap = np.minimum((ok - chosen) % k, (chosen - ok) % k)
        return ok[np.argsort(gap, kind="stable")]

    def _ranked_allowed_dirs(self, i: int, chosen: int) -> NDArray[np.float64]:
        """UAV i's allowed headings, nearest in angle to its chosen one first; (k, 2)."""
        return self.directions[self._ranked_allowed(i, chosen)]

    def _config_gains(
        self,
        positions: NDArray[np.float64],
        slot: int,
        ma_index: NDArray[np.int64],
        ma_pos: NDArray[np.float64],
        feats: NDArray[np.float64] | None,
    ) -> NDArray[np.float64]:
        """(U, B) gain of each UAV's executed MA configuration on every BS."""
        if self.options.ma_mode == "shift":
            assert feats is not None  # step acquires the features whenever ma_mode is "shift"
            return feats[np.arange(self.num_agents), :, ma_index[:, 0]]
        return self.csi.candidate_gains(positions, slot, ma_pos[:, None], agents=[])[:, :, 0]

    def _state_features(self) -> NDArray[np.float32]:
        """(U, D_state) ``x_u`` of eq. uav_state_feature, normalized to O(1)."""
        sc = self.scenario
        span = self.area_hi - self.area_lo
        remaining = self.num_slots - self.slot
        reach = max(remaining * self.step_m, self.step_m)
        pos = (self.positions - self.area_lo) / span
        goal = (sc.goals_m - self.area_lo) / span
        slack = (reach - np.linalg.norm(sc.goals_m - self.positions, axis=-1)) / reach
        link = np.zeros((self.num_agents, sc.num_bs + 1))
        link[np.arange(self.num_agents), self.links + 1] = 1.0
        feats = self._gain_features(self._feats).reshape(self.num_agents, -1)
        if self.options.ma_mode == "shift":
            ma = np.zeros((self.num_agents, self.layout.num_shifts))
            ma[np.arange(self.num_agents), self.ma_index[:, 0]] = 1.0
        else:
            ma = (self.ma_positions / sc.ma_region_half_width_m).reshape(self.num_agents, -1)
        rem = np.full((self.num_agents, 1), remaining / self.num_slots)
        x = np.concatenate([pos, goal, slack[:, None], rem, link, feats, ma], axis=1)
        return x.astype(np.float32)

    def _gain_features(self, gains: NDArray[np.float64]) -> NDArray[np.float64]:
        """Candidate gains (U, ..., B, S) as single-user SNRs in dB, scaled to O(1)."""
        snr = gains * self._snr_scale[:, None]
        return (10 * np.log10(np.maximum(snr, 1e-30)) - 50.0) / 30.0

    def _neighbours(self) -> NDArray[np.float32]:
        k = self.options.num_neighbors
        u = self.num_agents
        out = np.zeros((u, k, 3), np.float32)
        if k == 0 or u == 1:
            return out.reshape(u, -1)
        rng_m = self.scenario.config.uav.communication_range_m
        rel = self.positions[None] - self.positions[:, None]  # (U, U, 2): j relative to i
        d = np.linalg.norm(rel, axis=-1)
        np.fill_diagonal(d, np.inf)
        order = np.argsort(d, axis=1, kind="stable")[:, :k]
        dd = np.take_along_axis(d, order, 1)
        rr = rel[np.arange(u)[:, None], order] / rng_m
        present = dd <= rng_m
        n = min(k, u - 1)
        out[:, :n, :2] = np.where(present[..., None], rr, 0.0)[:, :n]
        out[:, :n, 2] = present[:, :n]
        return out.reshape(u, -1)

    def _obs(self) -> dict[str, NDArray[np.float32]]:
        x = self._state_features()
        load = (self.load / self.scenario.capacity).astype(np.float32)
        parts: list[NDArray[np.floating[Any]]] = [x]
        if self.options.lookahead:
            parts.append(self._gain_features(self._lookahead).reshape(self.num_agents, -1))
        if self.options.eve_feature:
            parts.append(self._eve / 10.0)  # bit/s/Hz, to O(1)
        if self.options.rank_feature:
            parts.append(self.gain_ranks())
        parts += [self._neighbours(), np.broadcast_to(load, (self.num_agents, load.size))]
        local = np.concatenate(parts, 1, dtype=np.float32)
        if not np.all(np.isfinite(local)):
            u, d = np.argwhere(~np.isfinite(local))[0]
            raise FloatingPointError(
                f"slot {self.slot}: UAV {u}'s observation entry {d} is {local[u, d]!r}"
            )
        glob = np.concatenate([x.ravel(), load])
        return {
            "local": local,
            "global": np.broadcast_to(glob, (self.num_agents, glob.size)).copy(),
        }

    def _info(
        self,
        bits: NDArray[np.float64],
        joules: NDArray[np.float64],
        power: NDArray[np.float64],
        links: NDArray[np.int64],
        overrides: act.Overrides,
        rate_true: NDArray[np.float64],
    ) -> dict[str, Any]:
        sc = self.scenario
        shares = np.bincount(links + 1, minlength=sc.num_bs + 1) / self.num_agents
        return {
            "slot": self.slot,
            "see_per_uav_bpj": bits / joules,
            "see_swarm_bpj": float(bits.sum() / joules.sum()),
            "secrecy_rate_bps_hz": rate_true,
            "secrecy_bits": bits,
            "energy_j": joules,
            "power_w": power,
            "link_shares": dict(zip(("none", *sc.names), shares.tolist(), strict=True)),
            "overrides": overrides._asdict(),
            "violations": self.constraint_violations(),
            "csi_acquisitions": self.csi.total_acquisitions,
        }

    def _episode_info(self) -> dict[str, Any]:
        ep = self._episode
        return {
            "see_swarm_bpj": float(ep["bits"].sum() / ep["joules"].sum()),
            "see_per_uav_bpj": ep["bits"] / ep["joules"],
            "secrecy_bits_total": float(ep["bits"].sum()),
            "energy_j_total": float(ep["joules"].sum()),
            "arrival_error_m": float(
                np.max(np.linalg.norm(self.positions - self.scenario.goals_m, axis=-1))
            ),
            "overrides": dict(zip(act.Overrides._fields, ep["overrides"].tolist(), strict=True)),
            "csi_acquisitions": self.csi.total_acquisitions,
            "length": self.slot,
        }

    def mission_totals(self) -> tuple[float, float]:
        """(secrecy bits [bit], energy [J]) of the whole swarm in the slots flown so far, on the
        true channel: the numerator and denominator of the mission's SEE (problem P1)."""
        ep = self._episode
        return float(ep["bits"].sum()), float(ep["joules"].sum())

    def history(self) -> dict[str, NDArray[Any]]:
        """The episode so far: ``positions_m`` (n+1, U, 2), ``ma_positions_m`` (n+1, U, M, 2),
        ``links`` (n, U) and true ``secrecy_rate_bps_hz`` (n, U), slot instants 0..n."""
        return {k: np.array(v) for k, v in self._history.items()}

    def constraint_violations(self) -> dict[str, int]:
        """Constraint checks on the current state, independent of the resolver (all must be 0)."""
        sc = self.scenario
        p = self.positions
        tol = act.TOL_M
        out_of_area = ~np.all((p >= self.area_lo - tol) & (p <= self.area_hi + tol), axis=1)
        d = np.linalg.norm(p[:, None] - p[None], axis=-1)
        iu = np.triu_indices(self.num_agents, 1)
        collisions = int(np.sum(d[iu] < sc.config.uav.min_separation_m - tol))
        load = np.bincount(self.links[self.links >= 0], minlength=sc.num_bs)
        region = np.any(np.abs(self.ma_positions) > sc.ma_region_half_width_m + tol, axis=(1, 2))
        m = self.ma_positions
        dm = np.linalg.norm(m[:, :, None] - m[:, None], axis=-1)
        im = np.triu_indices(m.shape[1], 1)
        spacing = np.sum(dm[:, im[0], im[1]] < sc.ma_min_spacing_m - tol)
        remaining = (self.num_slots - self.slot) * self.step_m
        unreachable = np.linalg.norm(p - sc.goals_m, axis=-1) > remaining + tol
        return {
            "boundary": int(out_of_area.sum()),
            "collision": collisions,
            "capacity": int(np.sum(np.maximum(load - sc.capacity, 0))),
            "ma_region": int(region.sum()),
            "ma_spacing": int(spacing),
            "arrival": int(unreachable.sum()),
        }

    def close(self) -> None:
        """Nothing to release."""

    @property
    def speed_mps(self) -> float:
        """Cruise speed v."""
        return self.step_m / self.scenario.config.mission.slot_s

    def __repr__(self) -> str:
        o = self.options
        return (
            f"SwarmEnv(U={self.num_agents}, N={self.num_slots}, csi={o.csi}, "
            f"ma={o.ma_mode}/{o.ma}, trajectory={o.trajectory}, link={o.link}, "
            f"beta={o.reward_beta})"
        )
