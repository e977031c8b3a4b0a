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
                     (``B`` more values, :meth:`SwarmEnv.gain_ranks`); see
                     :mod:`sagin.env.observation`
global state         (U, D_global) float32, eq. uav_state_feature: every UAV's ``x_v``
                     (same order for all agents) and the BS loads; for the centralized critic
reward               ``beta r_ind + (1 - beta) mean_v r_ind`` (eq. reward_sec and the hybrid
                     reward), ``r_ind = SEE_u / SEE_ref`` with ``SEE_ref = B / P(v)``: the SEE of
                     1 bit/s/Hz at cruise power, so a reward is a power-weighted spectral
                     efficiency of O(1-20); the function named by ``credit`` in
                     :data:`sagin.config.REWARDS`
episode              ``N`` slots; the last step lands every UAV on its goal; it ends with
                     ``truncated=True`` (a time limit), ``terminated=False``
==================== ===================================================================

Observations and rewards come from the configured CSI source (``ckm`` or ``perfect``); the
metrics in ``info`` are always computed on the true channel (``true_metrics=True``), so CKM
error shows up as lost SEE. ``reset(seed=s)`` makes the whole episode a function of ``s`` and
the actions.

The environment composes three parts, as PettingZoo's scenarios compose a world, a reward and
an observation: :class:`~sagin.env.dynamics.Dynamics` (masks, kinematics and the joint
resolver), the reward function (:mod:`sagin.env.reward`) and the
:class:`~sagin.env.observation.Observer`. It holds the mission's state, the CSI sources and
their random streams, and the history.

Version history: v0 first release; v1 (this) the ``lookahead`` observation and ``credit``
reward options, per-mission layouts (``mission.layout: random``) and the planning API
:meth:`SwarmEnv.lookahead_gains` (the defaults' missions unchanged).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar, TypedDict

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from sagin.ckm.csi import CKMCSI, CSISource, MissionWorld, PerfectCSI, PerfectMapCSI
from sagin.ckm.map import ChannelKnowledgeMap, load_or_build
from sagin.ckm.refresh import RefreshedCKMCSI, rate_surprise
from sagin.config import Config
from sagin.env.dynamics import Dynamics, SlotMasks, SlotPlan, SwarmState
from sagin.env.observation import Observer, SlotFeatures, eve_margins, gain_ranks
from sagin.env.options import EnvOptions
from sagin.env.resolver import Overrides
from sagin.env.reward import SlotOutcome, check_rewards, get_reward
from sagin.env.roster import Roster, draw_roster, full_roster, latest_join_slots
from sagin.phy import channel
from sagin.phy.energy import propulsion_power_w
from sagin.phy.link import SlotRates
from sagin.phy.scenario import Scenario, build_scenario, random_start_goal_layout

__all__ = ["EnvOptions", "SlotPlan", "SwarmEnv"]


class _EpisodeTotals(TypedDict):
    """The episode's running totals, summed in place slot by slot."""

    bits: NDArray[np.float64]
    """(U,) secrecy bits delivered to each UAV."""
    joules: NDArray[np.float64]
    """(U,) propulsion energy of each UAV [J]."""
    overrides: NDArray[np.int64]
    """(len(Overrides._fields),) int64 :class:`~sagin.env.resolver.Overrides` counts, summed."""


class SwarmEnv:
    """The swarm POMDP of Sec. IV-B stepped for all UAVs at once.

    :param config: the run's configuration (scenario, CKM settings).
    :param options: the variant (CSI source, ablations).
    :param scenario: a prebuilt scenario of ``config.scenario`` (built if None).
    :param ckm: a prebuilt map (loaded from the cache or built if None and ``csi == "ckm"``).
    :raises ConfigError: ``options.credit`` names no registered reward, or the options do not
        fit the scenario.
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
        self.csi: CSISource
        self.ckm: ChannelKnowledgeMap | None
        self._needs_achieved = False
        if self.options.csi == "ckm" and config.ckm.perfect:
            # a map without error (for evaluations): the true channel, no acquisitions
            self.ckm = ckm
            self.csi = PerfectMapCSI(self.world)
        elif self.options.csi == "ckm":
            self.ckm = ckm or load_or_build(sc, config.ckm, progress=False)
            if config.ckm.refresh.samples_per_slot > 0:
                # the map's online refresh from the UAVs' measurements (ckm.refresh)
                self.csi = RefreshedCKMCSI(self.world, self.ckm, config.ckm)
                # choosing who measures by surprise reads the achieved rates every slot
                self._needs_achieved = config.ckm.refresh.selection == "surprise"
            else:
                self.csi = CKMCSI(self.world, self.ckm)
        else:
            self.ckm = ckm
            self.csi = PerfectCSI(self.world)
        # The true channel that scores every slot (a source never asked to acquire: no counts).
        self._truth = self.csi if self.csi.is_true_channel else PerfectCSI(self.world)
        self._reward = get_reward(self.options.credit)
        """The reward function named by ``options.credit`` (:data:`sagin.config.REWARDS`)."""
        self.dynamics = Dynamics(self.world, self.options, self.csi)
        """Masks, kinematics and the joint resolver of the slots."""
        d = self.dynamics
        self.num_agents = sc.num_uavs
        self.num_slots = d.num_slots
        self.step_m = d.step_m
        self.area_lo, self.area_hi = d.area_lo, d.area_hi
        self.directions = d.directions
        self.layout = d.layout
        self.nominal_shift = d.nominal_shift
        """Index of the rigid-body shift closest to zero: the array at its nominal place."""
        self.observer = Observer(sc, self.options, d.layout, d.area_lo, d.area_hi, d.step_m)
        """The observation space and the observations of the slots."""
        cruise = float(propulsion_power_w(sc.config.uav.speed_mps, sc.config.uav.propulsion))
        self.see_ref_bpj = sc.config.uav.bandwidth_hz / cruise
        # Spaces, built once and returned as the same objects.
        self.action_space = spaces.MultiDiscrete(self.layout.nvec)
        self.observation_space = self.observer.space
        self._lookahead: NDArray[np.float64] | None = None
        self._eve: NDArray[np.float64] | None = None
        self._rng = np.random.default_rng()
        self._rng_roster = np.random.default_rng()
        self.roster: Roster = full_roster(self.num_agents, self.num_slots)
        """Which UAVs act in which slots of the current mission (:mod:`sagin.env.roster`;
        every UAV in every slot unless ``mission.late_joiners`` or ``early_leavers``)."""
        self._active: NDArray[np.bool_] | None = None
        self._started = False

    @property
    def scenario(self) -> Scenario:
        """The static world of the current mission (:attr:`world`; its starts, goals and Eves
        change per mission with ``mission.layout`` or ``mission.eve: random``; the channel
        geometry never does)."""
        return self.world.scenario

    def _state(self) -> SwarmState:
        """The swarm's state now, as the dynamics and the observation read it."""
        return SwarmState(
            self.slot,
            self.positions,
            self.links,
            self.load,
            self.ma_index,
            self.ma_positions,
            self._active,
        )

    @property
    def active(self) -> NDArray[np.bool_]:
        """(U,) bool: the UAVs that act in the current slot (all of them unless the swarm
        changes within the mission, :attr:`roster`). Read-only."""
        out = np.ones(self.num_agents, bool) if self._active is None else self._active.copy()
        out.flags.writeable = False
        return out

    def link_feature_columns(self) -> NDArray[np.int64]:
        """(B, F) columns of ``obs["local"]`` that describe BS ``b``, the same kinds in the
        same order for every BS: whether ``b`` is the UAV's current link, its candidate gain
        features of every rigid-body shift, with ``lookahead`` those at every heading's next
        position (heading-major), with ``rank_feature`` its rank (:meth:`gain_ranks`), and
        its load.

        For link heads that score every BS with one shared function of its own features
        (``MAPPOPolicy(link_head_columns=...)``, ``train.link_head: per_bs``).
        """
        return self.observer.link_feature_columns()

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
            # A fourth child: the first three, and so every other draw, stay as they were.
            self._rng_roster = np.random.default_rng(ss.spawn(1)[0])
        self._draw_mission_layout()
        sc = self.scenario
        u = self.num_agents
        self.roster = draw_roster(
            self._rng_roster,
            sc.config.mission,
            sc.starts_m,
            sc.goals_m,
            self.step_m,
            self.dynamics.slack_reserve_m,
        )
        self._active = self.roster.active(0) if self.roster.changes else None
        if self._active is not None:
            self._latest_join = latest_join_slots(
                sc.starts_m,
                sc.goals_m,
                self.num_slots,
                self.step_m,
                self.dynamics.slack_reserve_m,
            )
        self.slot = 0
        self.positions = sc.starts_m.copy()
        if sc.config.mission.collision_check == "segment":
            self.dynamics.check_fallback_paths_clear(self.positions)
        self.links = np.full(u, -1, np.int64)
        self.load = np.zeros(sc.num_bs, np.int64)
        self.ma_index, self.ma_positions = self.dynamics.initial_ma()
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
            "overrides": np.zeros(len(Overrides._fields), np.int64),
        }
        self._observe()
        self._started = True
        return self._obs(), {"slot": 0}

    def _draw_mission_layout(self) -> None:
        """A mission's own starts, goals and Eves (``mission.layout``/``mission.eve: random``),
        drawn from the layout stream; nothing changes with the fixed layout."""
        mission = self.config.scenario.mission
        if mission.layout != "random" and mission.eve != "random":
            return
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

    def action_masks(self) -> NDArray[np.bool_]:
        """(U, sum(nvec)) masks of the current slot (eqs. mask_dir, mask_link, mask_ma).

        After the mission's last slot no action follows; the last slot's masks stay. Returns a
        copy: editing it cannot change what the environment accepts.
        """
        return self._slot_masks.masks.copy()

    def step(
        self, actions: NDArray[np.int64]
    ) -> tuple[dict[str, NDArray[np.float32]], NDArray[np.float64], bool, bool, dict[str, Any]]:
        """Execute one slot for all UAVs: ``(obs, rewards (U,), terminated, truncated, info)``."""
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self.slot >= self.num_slots:
            raise RuntimeError("the mission is over: call reset()")
        sc = self.scenario
        checked = self.layout.check(actions, self.num_agents)
        a, invalid = self.dynamics.check_masked(self._slot_masks, checked, self.slot)
        plan = self.dynamics.plan(self._state(), self._slot_masks, a, acquire=True)
        assert plan.features is not None
        reward_rates, true_rates = self._slot_rates(plan)
        if isinstance(self.csi, RefreshedCKMCSI):
            self.csi.measure(
                plan.positions_m,
                plan.links,
                self._truth,
                rate_surprise(reward_rates, true_rates),
                in_air=self._active,  # None: every UAV is in the air
            )
        power = self.slot_power_w(plan)
        bw, dt = sc.config.uav.bandwidth_hz, sc.config.mission.slot_s
        r_true = true_rates.ergodic_rate()
        outcome = SlotOutcome(
            reward_rates.ergodic_rate(),
            power,
            plan.links,
            plan.config_gains,
            self.observer.snr_scale,
            bw,
            self.see_ref_bpj,
        )
        rewards = self._rewards(outcome)
        bits, joules = bw * r_true * dt, power * dt
        overrides = plan.overrides._replace(invalid=invalid)
        acting = self._active  # this slot's; _commit moves on to the next slot's
        self._commit(plan, bits, joules, overrides, r_true)
        truncated = self.slot >= self.num_slots
        if acting is not None:
            # The features at the new slot instant, acquired by the UAVs in the air there: the
            # next slot's (a UAV that takes off acquires at its start), or at the end this one's.
            assert self._active is not None
            self.csi.acquire(np.flatnonzero(acting if truncated else self._active))
        if not truncated:
            self._observe(feats=plan.features)
        info = self._info(
            bits, joules, power, plan.links, overrides, true_rates.ergodic_rate(), acting
        )
        if truncated:
            info["episode"] = self._episode_info()
        return self._obs(), rewards, False, truncated, info

    def _hold_joiners_on_an_occupied_start(self) -> None:
        """A UAV due to take off at the slot instant now reached waits one slot more while a
        UAV in the air is within ``d_min`` of its start (eq. mobility_collision holds from
        its first instant in the air), unless that is its last slot to still reach its goal
        (:attr:`roster`'s ``join`` records when it took off)."""
        r, n = self.roster, self.slot
        due = np.flatnonzero(r.join == n)
        if due.size == 0:
            return
        flying = r.active(n) & (r.join < n)
        d_min = self.scenario.config.uav.min_separation_m
        for u in due:
            near = np.linalg.norm(self.positions[flying] - self.positions[u], axis=-1)
            if np.any(near < d_min) and n < self._latest_join[u]:
                r.join[u] += 1

    def _rewards(self, outcome: SlotOutcome) -> NDArray[np.float64]:
        """(U,) the reward function's rewards; in a changing swarm computed over the UAVs
        that act (the team term is their mean) and 0 for the others."""
        act = self._active
        if act is None:
            rewards = self._reward(outcome, self.options)
            check_rewards(rewards, self.num_agents, self.slot + 1)
            return rewards
        rewards = np.zeros(self.num_agents)
        if act.any():
            o = outcome
            sub = o._replace(
                rate_bps_hz=o.rate_bps_hz[act],
                power_w=o.power_w[act],
                links=o.links[act],
                config_gains=o.config_gains[act],
            )
            rewards[act] = self._reward(sub, self.options)
            check_rewards(rewards[act], int(act.sum()), self.slot + 1)
        return rewards

    def slot_power_w(self, plan: SlotPlan) -> NDArray[np.float64]:
        """(U,) propulsion power of each UAV in the slot ``plan`` executes [W] (eq. of the
        rotary-wing power model at the flown speed); 0 for a UAV on the ground (one that has
        not taken off yet or has landed, :attr:`roster`)."""
        sc = self.scenario
        power = propulsion_power_w(
            plan.flown_m / sc.config.mission.slot_s, sc.config.uav.propulsion
        )
        if self._active is not None:
            power = np.where(self._active, power, 0.0)
        return power

    def _commit(
        self,
        plan: SlotPlan,
        bits: NDArray[np.float64],
        joules: NDArray[np.float64],
        overrides: Overrides,
        rate_true: NDArray[np.float64],
    ) -> None:
        """Make ``plan`` the new state and add the slot to the episode's totals and history."""
        self.positions, self.links, self.slot = plan.positions_m, plan.links, self.slot + 1
        if self._active is not None:
            self._hold_joiners_on_an_occupied_start()
            # After the last slot the UAVs that flew it stay "in the air" for the final
            # observation and checks (they are on their goals); nobody acts any more.
            self._active = self.roster.active(min(self.slot, self.num_slots - 1))
            r = self.roster
            landed = (r.leave <= self.slot) & (r.leave < self.num_slots)
            self.links = np.where(landed, -1, plan.links)  # a landed UAV frees its BS slot
        self.load = np.bincount(self.links[self.links >= 0], minlength=self.scenario.num_bs)
        self.ma_index, self.ma_positions = plan.ma_index, plan.ma_positions_m
        assert plan.features is not None
        self._feats = plan.features
        ep = self._episode
        ep["bits"] += bits
        ep["joules"] += joules
        ep["overrides"] += np.array(overrides)
        hist = self._history
        hist["positions_m"].append(plan.positions_m.copy())
        hist["ma_positions_m"].append(plan.ma_positions_m.copy())
        hist["links"].append(plan.links.copy())
        hist["secrecy_rate_bps_hz"].append(rate_true.copy())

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
        nxt, links, ma_pos = plan.positions_m, plan.links, plan.ma_positions_m
        n_next = self.slot + 1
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
        if not opt.true_metrics and not self._needs_achieved:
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
        checked = self.layout.check(actions, self.num_agents)
        a, invalid = self.dynamics.check_masked(self._slot_masks, checked, self.slot)
        plan = self.dynamics.plan(self._state(), self._slot_masks, a, acquire=False)
        return plan._replace(overrides=plan.overrides._replace(invalid=invalid))

    def lookahead_positions(self) -> NDArray[np.float64]:
        """(U, K_dir, 2) position each heading leads to in this slot (before the collision
        resolver): :meth:`proposed_positions` of every heading at once [m]."""
        return self.dynamics.lookahead_positions(self._state(), self._slot_masks)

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
            self.dynamics.probe_configs,
            agents=[],
        )
        if acquire:  # by the UAVs in the air
            self.csi.acquire(None if self._active is None else np.flatnonzero(self._active), k)
        return gains.reshape(u, k, *gains.shape[1:])

    def eve_margins(
        self, positions_m: NDArray[np.float64], ma_positions_m: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """(n, G) single-user secrecy margin on each GBS link at each position [bit/s/Hz],
        from the CSI source (:func:`sagin.env.observation.eve_margins`).

        :param positions_m: (n, 2) positions [m]. :param ma_positions_m: (n, M, 2) MA
            configurations [m].
        """
        return eve_margins(self.csi, positions_m, ma_positions_m)

    def gain_ranks(self, gains: NDArray[np.float64] | None = None) -> NDArray[np.float64]:
        """(U, B) where each UAV's best candidate gain on each BS ranks among the swarm's
        (:func:`sagin.env.observation.gain_ranks`: 0 the weakest, 1 the strongest).

        :param gains: (U, B, N_sh) candidate gains (default: :attr:`candidate_gains`).
        """
        return gain_ranks(self._feats if gains is None else gains)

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
        return self.observer.snr_scale

    def proposed_positions(self, headings: NDArray[np.int64]) -> NDArray[np.float64]:
        """(U, 2) positions after the move with heading indices ``headings`` (U,), before the
        collision resolver: the goal direction where the heading is forced (fallback, NoTra),
        the goal itself in the last slot."""
        state, heads = self._state(), np.asarray(headings, np.int64)
        return self.dynamics.proposed(state, self._slot_masks, heads)[0]

    def visible_links(self, positions: NDArray[np.float64], slot: int) -> NDArray[np.bool_]:
        """(U, B) bool: which BSs UAVs at ``positions`` (U, 2) [m] can be served by at ``slot``
        (:func:`sagin.phy.link.visible_links` at this scenario's minimum elevation)."""
        return self.dynamics.visible_links(positions, slot)

    # ------------------------------------------------------------------ internals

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
        self.dynamics.set_lines(starts_m, goals_m)

    def _observe(self, feats: NDArray[np.float64] | None = None) -> None:
        """Masks and features of the current slot (CKM/CSI features at the current position)."""
        if feats is None:
            counted = None if self._active is None else np.flatnonzero(self._active)
            feats = self.csi.candidate_gains(
                self.positions, self.slot, self.dynamics.probe_configs, agents=counted
            )
        self._feats = feats
        self._slot_masks: SlotMasks = self.dynamics.masks(self._state())
        """The current slot's masks (:meth:`Dynamics.masks`)."""
        if self.options.lookahead:
            self._lookahead = self._lookahead_gains(acquire=True)
        if self.options.eve_feature:
            self._eve = self._eve_feature()

    def _obs(self) -> dict[str, NDArray[np.float32]]:
        features = SlotFeatures(self._feats, self._lookahead, self._eve)
        return self.observer.observe(self._state(), self.scenario.goals_m, features)

    def _info(
        self,
        bits: NDArray[np.float64],
        joules: NDArray[np.float64],
        power: NDArray[np.float64],
        links: NDArray[np.int64],
        overrides: Overrides,
        rate_true: NDArray[np.float64],
        acting: NDArray[np.bool_] | None,
    ) -> dict[str, Any]:
        sc = self.scenario
        flying = links if acting is None else links[acting]
        shares = np.bincount(flying + 1, minlength=sc.num_bs + 1) / max(len(flying), 1)
        see_u = np.divide(bits, joules, out=np.zeros_like(bits), where=joules > 0)
        return {
            "slot": self.slot,
            "see_per_uav_bpj": see_u,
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
            "arrival_error_m": float(  # the UAVs that fly to the end (early leavers owe none)
                np.max(
                    np.linalg.norm(self.positions - self.scenario.goals_m, axis=-1),
                    where=self.roster.leave >= self.num_slots,
                    initial=0.0,
                )
            ),
            "overrides": dict(zip(Overrides._fields, ep["overrides"].tolist(), strict=True)),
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
        return self.dynamics.constraint_violations(self._state())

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
