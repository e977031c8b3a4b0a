"""AO baselines with perfect CSI: AO-Joint / AO-FPA / AO-GN / AO-Straight (Sec. V-B, V-E).

    python -m sagin.baselines.ao ao-joint-csi --profile quick --episodes 5 --out logs/ao-joint
    python -m sagin.baselines.ao ao-straight-csi --profile quick --set ao.restarts=1

Every slot, alternating optimization over three blocks, each with the other two fixed, for
``I_ao`` outer iterations and ``R`` restarts (``config.ao``), maximizing the slot's swarm SEE
(bits over energy) on the true channel with AO's own ``N_ff`` fast-fading draw (common to every
candidate of the slot, so comparisons are exact on that sample):

=========  ==========================================================================
block      update (others fixed)
=========  ==========================================================================
heading    Jacobi sweep over the ``K_dir`` headings: the whole swarm is evaluated with
           every UAV taking heading ``k`` (link layer with the current served sets); each
           UAV keeps its best *allowed* heading (masks: boundary, reachability)
link       capacity-constrained assignment (:func:`scipy.optimize.linear_sum_assignment`
           over each BS's ``C_b`` slots) of the single-user secrecy rates with the power
           split of the current served sets; masked and invisible links excluded
MA         per-antenna coordinate search over the ``K_grid`` grid points honouring the
           minimum spacing (eq. problem_c7), maximizing the static beamforming gain towards
           the serving A2G BS (complexity ``O(M^2 K_grid)`` per UAV)
=========  ==========================================================================

A block's result is kept only if the resolved joint decision (:meth:`SwarmEnv.preview`: the
environment's own collision, capacity and spacing resolver) does not lower the slot objective,
so the decision never ends below its initialization's objective. Restart 0 starts from the
previous slot's decision with the heading nearest the goal; the others from random masked
actions. The decision is then executed by :meth:`SwarmEnv.step`, which scores it on the true
channel's own fading like every other method.

Variants differ from AO-Joint only in one restriction (:data:`AO_VARIANTS`): AO-FPA keeps the
antennas at their fixed positions (no MA block), AO-GN requests the GBS for every UAV with
capacity enforced (no link block; the overflow is unserved), AO-Straight flies straight lines
(no heading block).

Counters, per slot (:class:`AOCounters`): CSI acquisitions (one per UAV and probed candidate
position: ``n_dir`` allowed headings per restart, or one for the straight line; the paper's
``O(R U T n_dir)`` and ``O(U T)``), complex multiplications of the optimizer's own evaluations
(dominant terms of the link layer, ``C_env`` of Sec. V-E, and of the per-candidate gains), and
the wall time of the decision.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import linear_sum_assignment

from sagin.config import AOConfig, Config, ConfigError
from sagin.env.actions import random_masked_actions
from sagin.env.missions import DEV_SEED, EvalResult, run_missions
from sagin.env.swarm import EnvOptions, SlotPlan, SwarmEnv
from sagin.phy import channel
from sagin.phy.link import (
    achievable_rate,
    satellite_elevations_deg,
    secrecy_rate,
    serve_users,
)

__all__ = [
    "AO_VARIANTS",
    "AOCounters",
    "AOPolicy",
    "AOVariant",
    "evaluate_ao",
    "get_ao_variant",
    "link_layer_multiplications",
]


@dataclass(frozen=True)
class AOVariant:
    """One AO baseline: which blocks it optimizes and the environment that enforces the rest."""

    name: str
    heading: bool
    """Optimize the headings (else the straight line to the goal)."""
    link: bool
    """Optimize the link selection (else every UAV requests the GBS)."""
    ma: bool
    """Optimize the MA positions (else the fixed nominal array, FPA)."""

    @property
    def options(self) -> EnvOptions:
        """Perfect CSI, per-antenna MA actions, and the ablation switches of the restriction."""
        return EnvOptions(
            csi="perfect",
            ma_mode="antenna",
            trajectory="learned" if self.heading else "straight",
            ma="learned" if self.ma else "fixed",
            link="learned" if self.link else "gbs",
            true_metrics=True,
        )


AO_VARIANTS: dict[str, AOVariant] = {
    v.name: v
    for v in (
        AOVariant("ao-joint-csi", heading=True, link=True, ma=True),
        AOVariant("ao-fpa-csi", heading=True, link=True, ma=False),
        AOVariant("ao-gn-csi", heading=True, link=False, ma=True),
        AOVariant("ao-straight-csi", heading=False, link=True, ma=True),
    )
}


def get_ao_variant(name: str) -> AOVariant:
    """The AO variant called ``name``; a clear error lists the valid names."""
    try:
        return AO_VARIANTS[name]
    except KeyError:
        raise ConfigError(
            f"AO variant {name!r}: unknown (choose from {', '.join(AO_VARIANTS)})"
        ) from None


def link_layer_multiplications(
    served: NDArray[np.int64],
    dims: NDArray[np.int64],
    realizations: NDArray[np.int64],
) -> float:
    """Complex multiplications of one link-layer evaluation (``C_env`` of Sec. V-E).

    Per BS ``b`` with ``K_b`` served UAVs, ``M_b x N_b`` channels and ``R_b`` realizations:
    ``R_b (K_b M_b^2 N_b + K_b^2 N_b + K_b^3)`` (receive-side Gram/SVD, RZF Gram, inverse).

    :param served: (B,) served UAVs per BS.
    :param dims: (B, 2) channel dimensions ``(M_b, N_b)`` (UAV side, BS side).
    :param realizations: (B,) realizations per BS (1 for the static LoS satellite links).
    """
    k = served.astype(np.float64)
    m, n = dims[:, 0].astype(np.float64), dims[:, 1].astype(np.float64)
    return float(np.sum(realizations * (k * m**2 * n + k**2 * n + k**3)))


class AOCounters(NamedTuple):
    """Per-slot counters of one mission (lists of length N)."""

    acquisitions: list[int]
    """CSI acquisitions (agent probes) per slot."""
    multiplications: list[float]
    """Complex multiplications of the optimizer per slot."""
    seconds: list[float]
    """Wall time of the decision per slot [s]."""
    objective_init: list[float]
    """Slot SEE of restart 0's initialization [bit/J] (AO's fading sample)."""
    objective_final: list[float]
    """Slot SEE of the decision [bit/J] (AO's fading sample); never below ``objective_init``."""

    def summary(self) -> dict[str, float]:
        """Totals and means for the tables (Table online_complexity, csi_overhead2)."""
        return {
            "acquisitions_per_mission": float(np.sum(self.acquisitions)),
            "multiplications_per_slot": float(np.mean(self.multiplications)),
            "inference_s_per_slot": float(np.mean(self.seconds)),
        }


class AOPolicy:
    """Per-slot alternating optimization of one AO variant, driving a :class:`SwarmEnv`.

    Call it like any policy of :func:`sagin.env.missions.run_missions`: ``policy(obs, masks)``
    returns the (U, 2 + M) action of the current slot of ``env``; ``reset(seed)`` starts a
    mission (seeding the restarts and AO's fast-fading draws from ``(config.seed, seed)``).

    :param env: the environment of ``variant.options`` (checked).
    :param variant: which blocks to optimize.
    :param config: ``I_ao``, ``R``, tolerance and seed.
    """

    def __init__(self, env: SwarmEnv, variant: AOVariant, config: AOConfig) -> None:
        want = variant.options
        got = env.options
        for field in ("csi", "ma_mode", "trajectory", "ma", "link"):
            if getattr(got, field) != getattr(want, field):
                raise ValueError(
                    f"{variant.name} needs EnvOptions.{field}={getattr(want, field)!r}, "
                    f"the environment has {getattr(got, field)!r}"
                )
        self.env, self.variant, self.config = env, variant, config
        sc = env.scenario
        self._m = sc.config.ma.num_antennas
        self._k_dir = env.layout.num_headings
        self._g = env.layout.num_grid_points
        self._offsets = env.layout.offsets
        r = sc.config.channel.num_realizations
        k_u = len(sc.uav_ula_m)
        sats = sc.num_bs - sc.first_satellite
        self._dims = np.array(
            [[self._m, len(elements)] for elements in sc.a2g_elements_m]
            + [[k_u, int(np.prod(sc.config.leo.array_shape))]] * sats,
            np.int64,
        )
        self._reals = np.array([r] * sc.num_a2g + [1] * sats, np.int64)
        self._paths = sc.config.channel.num_paths + 1
        self.reset(0)

    # ------------------------------------------------------------------ policy protocol

    def reset(self, seed: int) -> None:
        """Start a mission: fresh counters, randomness from ``(config.seed, seed)``."""
        self._rng = np.random.default_rng([self.config.seed, int(seed)])
        self.counters = AOCounters([], [], [], [], [])
        self._mults = 0.0  # multiplications of the slot being decided

    def __call__(
        self, obs: dict[str, NDArray[np.float32]], masks: NDArray[np.bool_]
    ) -> NDArray[np.int64]:
        del obs  # AO reads the state and the true channel, not the agents' observations
        t0 = time.perf_counter()
        self._mults = 0.0
        env, cfg = self.env, self.config
        fading = channel.draw_fast_fading(self._rng, env.scenario)
        best_a: NDArray[np.int64] | None = None
        best = -np.inf
        init = np.nan
        acq = 0
        for restart in range(cfg.restarts):
            a = self._initial(masks) if restart == 0 else self._random(masks)
            plan = env.preview(a)
            self._adopt(a, plan)  # the resolved decision is the starting point
            obj = self._objective(plan, fading)
            if restart == 0:
                init = obj
            acq += self._probes(masks, restart)
            for _ in range(cfg.iterations):
                start = obj
                for block in (self._heading_block, self._link_block, self._ma_block):
                    cand = block(a, plan, masks, fading)
                    if cand is None:
                        continue
                    cplan = env.preview(cand)
                    cobj = self._objective(cplan, fading)
                    if cobj > obj:  # keep a block's result only if the slot gets better
                        a, plan, obj = cand, cplan, cobj
                        self._adopt(a, plan)
                if obj - start <= cfg.tolerance * max(abs(start), 1e-300):
                    break
            if obj > best:
                best, best_a = obj, a.copy()
        assert best_a is not None
        c = self.counters
        c.acquisitions.append(acq)
        c.multiplications.append(self._mults)
        c.seconds.append(time.perf_counter() - t0)
        c.objective_init.append(float(init))
        c.objective_final.append(float(best))
        return best_a

    # ------------------------------------------------------------------ evaluation

    def _adopt(self, a: NDArray[np.int64], plan: SlotPlan) -> None:
        """Make the request what the resolver executes (spacing, capacity), in place, so
        AO's decision needs no override and the next block starts from the executed one."""
        a[:, 2:] = plan.ma_index
        if self.variant.link:
            a[:, 1] = np.where(plan.links >= 0, plan.links, a[:, 1])

    def _objective(self, plan: SlotPlan, fading: channel.FastFading) -> float:
        """Slot swarm SEE ``sum_u B R_u / sum_u P_u`` [bit/J] on AO's fading sample; with
        ``objective: mission`` the mission's SEE with this slot added to the slots flown."""
        env = self.env
        sc = env.scenario
        rates = env.csi.slot_rates(
            plan.positions_m, plan.links, plan.ma_positions_m, env.slot + 1, fading
        ).ergodic_rate()
        served = np.bincount(plan.links[plan.links >= 0], minlength=sc.num_bs)
        self._mults += link_layer_multiplications(served, self._dims, self._reals)
        power = env.slot_power_w(plan)  # 0 for a UAV on the ground (a changing swarm)
        bits_per_s = sc.config.uav.bandwidth_hz * rates.sum()
        if self.config.objective == "slot":
            return float(bits_per_s / power.sum())
        dt = sc.config.mission.slot_s
        bits, joules = env.mission_totals()
        return float((bits + bits_per_s * dt) / (joules + power.sum() * dt))

    def _probes(self, masks: NDArray[np.bool_], restart: int) -> int:
        """CSI acquisitions of one restart: every allowed candidate position of every UAV
        (``R n_dir`` per UAV and slot); one per UAV and slot where the position is given (the
        straight line, the landing), however many restarts."""
        if not self.variant.heading or self.env.slot + 1 >= self.env.num_slots:
            return int(self.env.active.sum()) if restart == 0 else 0
        return int(masks[:, : self._k_dir].sum())

    # ------------------------------------------------------------------ initializations

    def _segment(self, masks: NDArray[np.bool_], d: int) -> NDArray[np.bool_]:
        off = self._offsets[d]
        return masks[:, off : off + self.env.layout.nvec[d]]

    def _initial(self, masks: NDArray[np.bool_]) -> NDArray[np.int64]:
        """Restart 0: heading nearest the goal, previous link (if allowed), previous MA."""
        env = self.env
        u = env.num_agents
        a = np.zeros((u, 2 + self._m), np.int64)
        to_goal = env.scenario.goals_m - env.positions
        score = to_goal @ env.directions.T  # (U, K): cosine times distance
        a[:, 0] = np.argmax(np.where(self._segment(masks, 0), score, -np.inf), axis=1)
        lmask = self._segment(masks, 1)
        prev = env.links
        keep = (prev >= 0) & lmask[np.arange(u), np.maximum(prev, 0)]
        gain = env.candidate_gains[:, :, env.nominal_shift]  # nominal array, current position
        a[:, 1] = np.where(keep, prev, np.argmax(np.where(lmask, gain, -np.inf), axis=1))
        a[:, 2:] = env.ma_index
        for m in range(self._m):
            seg = self._segment(masks, 2 + m)
            bad = ~seg[np.arange(u), a[:, 2 + m]]
            a[bad, 2 + m] = np.argmax(seg[bad], axis=1)
        return a

    def _random(self, masks: NDArray[np.bool_]) -> NDArray[np.int64]:
        return random_masked_actions(masks, self.env.layout.nvec, self._rng)

    # ------------------------------------------------------------------ blocks

    def _heading_block(
        self,
        a: NDArray[np.int64],
        plan: SlotPlan,
        masks: NDArray[np.bool_],
        fading: channel.FastFading,
    ) -> NDArray[np.int64] | None:
        """Jacobi sweep: each UAV's best allowed heading with the others moving alike."""
        env = self.env
        if not self.variant.heading or env.slot + 1 >= env.num_slots:
            return None
        allowed = self._segment(masks, 0)
        u = env.num_agents
        util = np.full((u, self._k_dir), -np.inf)
        served = np.bincount(plan.links[plan.links >= 0], minlength=env.scenario.num_bs)
        for k in range(self._k_dir):
            if not allowed[:, k].any():
                continue
            pos = env.proposed_positions(np.full(u, k, np.int64))
            rate = env.csi.slot_rates(
                pos, plan.links, plan.ma_positions_m, env.slot + 1, fading
            ).ergodic_rate()
            self._mults += link_layer_multiplications(served, self._dims, self._reals)
            util[:, k] = np.where(allowed[:, k], rate, -np.inf)
        # Constant speed: the energy is the same for every heading; ties keep the current one.
        util[np.arange(u), a[:, 0]] += 1e-12
        cand = a.copy()
        cand[:, 0] = np.argmax(util, axis=1)
        return None if np.array_equal(cand, a) else cand

    def _single_user_rates(self, plan: SlotPlan, fading: channel.FastFading) -> NDArray[np.float64]:
        """(U, B) ergodic secrecy rate of each UAV served alone by each BS, with the power
        split ``P_b / |S_b + u|`` of the current served sets (SINR is linear in the power for a
        single user, so it is computed once at full power and scaled)."""
        env = self.env
        sc = env.scenario
        u, b_all = env.num_agents, sc.num_bs
        pos, ma, links, slot = plan.positions_m, plan.ma_positions_m, plan.links, env.slot + 1
        load = np.bincount(links[links >= 0], minlength=b_all)
        out = np.zeros((u, b_all))
        elev = None
        for b in range(b_all):
            if b < sc.first_satellite:
                h = env.csi.a2g_channels(b, pos, ma, fading.uav[b])
            else:
                h = env.csi.a2s_channels(b, slot, pos)
            r = h.shape[0]
            res = serve_users(
                h.reshape(r * u, 1, *h.shape[2:]),
                float(sc.tx_power_w[b]),
                sc.uav_noise_w,
                sc.config.link,
                (  # (E, R u, K): every Eve's channel, once per UAV of the batch
                    np.repeat(env.csi.eve_channels(b, fading), u, axis=1)
                    if b in sc.eavesdropped
                    else None
                ),
                sc.eve_noises_w,
            )
            share = load[b] + (links != b)  # (U,) UAVs sharing the power if u joins
            sinr = res.sinr.reshape(r, u) / share
            if res.eve_sinr is None:
                rate = achievable_rate(sinr)
            else:
                rate = secrecy_rate(sinr, res.eve_sinr.reshape(r, u) / share)
            out[:, b] = rate.mean(axis=0)
            m_b, n_b = self._dims[b]
            self._mults += float(self._reals[b] * u * (m_b**2 * n_b + m_b * n_b))
            if b >= sc.first_satellite:
                if elev is None:
                    elev = satellite_elevations_deg(sc, slot, pos)
                out[:, b] *= elev[b - sc.first_satellite] > 0.0
        return out

    def _link_block(
        self,
        a: NDArray[np.int64],
        plan: SlotPlan,
        masks: NDArray[np.bool_],
        fading: channel.FastFading,
    ) -> NDArray[np.int64] | None:
        """Capacity-constrained assignment of the single-user secrecy rates."""
        env = self.env
        if not self.variant.link:
            return None
        sc = env.scenario
        u = env.num_agents
        allowed = self._segment(masks, 1) & env.visible_links(plan.positions_m, env.slot + 1)
        util = self._single_user_rates(plan, fading)
        util[np.arange(u), np.maximum(a[:, 1], 0)] += 1e-12  # ties keep the current request
        cols = np.repeat(np.arange(sc.num_bs), sc.capacity)  # C_b slots of every BS
        forbidden = 1e6
        cost = np.where(allowed[:, cols], -util[:, cols], forbidden)
        rows, picked = linear_sum_assignment(cost)
        cand = a.copy()
        ok = cost[rows, picked] < forbidden
        cand[rows[ok], 1] = cols[picked[ok]]
        # UAVs left without a slot keep a request the masks allow; the resolver decides.
        left = np.setdiff1d(np.arange(u), rows[ok])
        seg = self._segment(masks, 1)
        bad = left[~seg[left, cand[left, 1]]]
        cand[bad, 1] = np.argmax(seg[bad], axis=1)
        return None if np.array_equal(cand, a) else cand

    def _ma_block(
        self,
        a: NDArray[np.int64],
        plan: SlotPlan,
        masks: NDArray[np.bool_],
        fading: channel.FastFading,
    ) -> NDArray[np.int64] | None:
        """Per-antenna search over the grid with the minimum spacing, towards the serving BS."""
        del fading  # the static gain excludes fast fading
        env = self.env
        if not self.variant.ma:
            return None
        sc = env.scenario
        u, m_all, g = env.num_agents, self._m, self._g
        grid = sc.ma_grid_m  # (G, 2)
        idx = a[:, 2:].copy()
        serving = plan.links
        a2g = (serving >= 0) & (serving < sc.num_a2g)
        if not a2g.any():
            return None
        rows = np.arange(u)
        for m in range(m_all):
            cand = np.broadcast_to(grid[idx][:, None], (u, g, m_all, 2)).copy()
            cand[:, :, m] = grid[None]
            others = np.delete(grid[idx], m, axis=1)  # (U, M-1, 2)
            gap = np.linalg.norm(grid[None, :, None] - others[:, None], axis=-1)  # (U, G, M-1)
            ok = self._segment(masks, 2 + m) & np.all(gap >= sc.ma_min_spacing_m - 1e-9, axis=2)
            gains = env.csi.candidate_gains(
                plan.positions_m, env.slot + 1, cand, agents=[]
            )  # (U, B, G)
            for b in range(sc.num_a2g):
                m_b, n_b = self._dims[b]
                self._mults += float(u * g * (m_b * n_b * self._paths + m_b**2 * n_b))
            val = np.where(ok, gains[rows, np.maximum(serving, 0)], -np.inf)
            cur = val[rows, idx[:, m]]  # ties keep the current (-inf: a UAV on the ground)
            fin = np.isfinite(cur)
            cur[fin] += 1e-12 * np.abs(cur[fin])
            val[rows, idx[:, m]] = cur
            idx[:, m] = np.where(a2g, np.argmax(val, axis=1), idx[:, m])
        cand_a = a.copy()
        cand_a[:, 2:] = idx
        return None if np.array_equal(cand_a, a) else cand_a


# ---------------------------------------------------------------------- command line


def evaluate_ao(
    cfg: Config,
    variant: AOVariant,
    episodes: int,
    first_seed: int = DEV_SEED,
    progress: bool = False,
) -> tuple[Any, dict[str, float]]:
    """Fly ``episodes`` missions with ``variant``; ``(EvalResult, mean counters per mission)``."""
    env = SwarmEnv(cfg, variant.options)
    policy = AOPolicy(env, variant, cfg.ao)
    summaries: list[dict[str, float]] = []
    results = []
    for k in range(episodes):
        t0 = time.perf_counter()
        res = run_missions(env, policy, [first_seed + k])
        summaries.append(policy.counters.summary())
        results.append(res)
        if progress:
            print(
                f"  mission {k + 1}/{episodes} (seed {first_seed + k}): SEE "
                f"{res.see_bpj[0]:.1f} bit/J [{time.perf_counter() - t0:.1f} s]",
                flush=True,
            )
    merged = EvalResult(
        [s for r in results for s in r.seeds],
        np.concatenate([r.see_bpj for r in results]),
        [e for r in results for e in r.episodes],
        results[0].first_history,
    )
    mean = {key: float(np.mean([s[key] for s in summaries])) for key in summaries[0]}
    return merged, mean
