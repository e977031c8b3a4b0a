"""SwarmParallelEnv: the swarm POMDP (Sec. IV-B) as a PettingZoo ``ParallelEnv``.

==================== ===================================================================
import               ``from sagin.env.parallel import parallel_env``
agents               ``possible_agents = ["uav_0", ..., "uav_{U-1}"]``, ``U =
                     scenario.uav.count`` (5 in ``quick``), homogeneous; all act in every slot
action (per agent)   MultiDiscrete ``nvec = [K_dir, B, N_sh]`` (``shift`` MA mode: heading
                     index, requested BS index, rigid-body shift index) or ``[K_dir, B, G,
                     ..., G]`` (``antenna`` mode: one grid point per antenna); int64, shape
                     ``(len(nvec),)``; see :mod:`sagin.env.actions`
observation          Dict ``{"observation": {"local", "global"}, "action_mask": (...)}``:
(per agent)          ``observation["local"]``: (D_local,) float32, eq. uav_observation_feature
                     (normalized, dimensionless: area-normalized positions, slack and
                     remaining-time fractions, one-hot link and MA shift, candidate SNRs as
                     ``(SNR_dB - 50) / 30``, neighbours' offsets / communication range, BS
                     loads / capacity); ``observation["global"]``: (D_global,) float32, eq.
                     uav_state_feature (every UAV's state, the same for all agents);
                     ``action_mask``: Tuple of ``len(nvec)`` MultiBinary(``nvec[d]``) int8
                     arrays, 1 = allowed (eqs. mask_dir, mask_link, mask_ma)
state                ``state()``: (D_global,) float32, the global state (``state_space``)
reward (per agent)   ``beta SEE_u / SEE_ref + (1 - beta) mean_v SEE_v / SEE_ref``
                     (dimensionless; eq. reward_sec and the hybrid reward, see
                     :class:`~sagin.env.swarm.SwarmEnv`)
termination          never in the paper's swarm; ``truncations`` are all True after the
                     N-th slot, and then every agent leaves (``agents == []``). In a
                     changing swarm (``scenario.mission.late_joiners``, ``early_leavers``;
                     :mod:`sagin.env.roster`) ``agents`` holds the UAVs in the air: one
                     that lands early is ``terminated`` at its last slot, one that takes off
                     late appears in ``agents`` (and in the step's dicts, reward 0) at the
                     slot before its first action
infos (per agent)    the slot's metrics of :class:`~sagin.env.swarm.SwarmEnv`, per-UAV arrays
                     replaced by the agent's entry (:func:`split_info`): ``see_per_uav_bpj``
                     [bit/J], ``secrecy_rate_bps_hz`` [bit/s/Hz], ``secrecy_bits`` [bit],
                     ``energy_j`` [J], ``power_w`` [W]; swarm-wide: ``see_swarm_bpj``,
                     ``link_shares``, ``overrides``, ``violations``, ``csi_acquisitions``; at
                     the end also ``episode`` (the mission's totals, split the same way)
==================== ===================================================================

Where the mask lives. PettingZoo's convention is ``obs[agent]["action_mask"]``, and its own
checker :func:`pettingzoo.test.parallel_api_test` draws actions with
``action_space(agent).sample(mask=obs[agent]["action_mask"])``. Gymnasium's
``MultiDiscrete.sample`` takes a mask only as a tuple of per-dimension ``int8`` arrays, so that
is the form used here: the checker then samples only allowed actions, and the simulator can
keep refusing masked-out ones (``EnvOptions.invalid_action="raise"``). A tool that samples
without any mask (``parallel_seed_test``, a random baseline) still only draws allowed actions:
each agent's space is a :class:`MaskedMultiDiscrete`, whose ``sample()`` reads the agent's
current mask. sb3-contrib's flattened form, ``(sum(nvec),)`` bool, is
:meth:`SwarmParallelEnv.action_masks`.

Arguments: ``config`` (:class:`~sagin.config.Config`), ``options``
(:class:`~sagin.env.options.EnvOptions`: CSI source, ablations, reward weight), ``scenario`` and
``ckm`` (prebuilt, to share between environments), ``render_mode`` (only ``None``: the
environment does not render), ``mask_format`` (``"tuple"``: the per-dimension masks above;
``"flat"``: one ``MultiBinary(sum(nvec))`` int8 mask per agent, sb3-contrib's and TorchRL's
form) and ``flat_infos`` (True: each agent's info as ``{"a/b": float}``, numbers only, for
loggers and TorchRL's info readers).

Seeding: ``reset(seed=s)`` makes the mission a function of ``s`` and the actions; ``reset()``
without a seed continues the previous generator.

Version history: v0 (this), first release.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, ClassVar, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv

from sagin.ckm.map import ChannelKnowledgeMap
from sagin.config import Config
from sagin.env.actions import InvalidActionError, random_masked_actions
from sagin.env.options import EnvOptions
from sagin.env.swarm import SwarmEnv
from sagin.phy.scenario import Scenario

__all__ = ["PER_UAV_INFO_KEYS", "SwarmParallelEnv", "parallel_env", "split_info"]

PER_UAV_INFO_KEYS = frozenset(
    {"see_per_uav_bpj", "secrecy_rate_bps_hz", "secrecy_bits", "energy_j", "power_w"}
)
"""Entries of :class:`~sagin.env.swarm.SwarmEnv`'s ``info`` (and ``info["episode"]``) that are
(U,) arrays, one value per UAV; every other entry is swarm-wide. An explicit list, not "any
array of length U", because an array over the B base stations would match when B == U."""


def split_info(info: dict[str, Any], num_agents: int) -> list[dict[str, Any]]:
    """One info dict per UAV from :class:`~sagin.env.swarm.SwarmEnv`'s swarm info.

    (U,) arrays under :data:`PER_UAV_INFO_KEYS` become the UAV's float; ``episode`` is split
    the same way; swarm-wide entries are shared (the same objects in every agent's dict: read
    them, do not modify them).

    :param info: the dict returned by ``SwarmEnv.reset`` or ``SwarmEnv.step``.
    :param num_agents: U.
    :return: U dicts.
    """
    episode = split_info(info["episode"], num_agents) if "episode" in info else None
    out: list[dict[str, Any]] = []
    for u in range(num_agents):
        agent = {
            k: (float(v[u]) if k in PER_UAV_INFO_KEYS and isinstance(v, np.ndarray) else v)
            for k, v in info.items()
            if k != "episode"
        }
        if episode is not None:
            agent["episode"] = episode[u]
        out.append(agent)
    return out


class SwarmParallelEnv(ParallelEnv):
    """The swarm POMDP as a PettingZoo ParallelEnv (see the module docstring).

    :param config: the run's configuration (scenario, CKM settings).
    :param options: the variant (CSI source, ablations); :class:`EnvOptions` defaults if None.
    :param scenario: a prebuilt scenario of ``config.scenario`` (built if None).
    :param ckm: a prebuilt map (loaded from the cache or built if None and ``csi == "ckm"``).
    :param render_mode: must be None; the environment does not render.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": [], "name": "sagin_swarm_v0"}

    def __init__(
        self,
        config: Config,
        options: EnvOptions | None = None,
        scenario: Scenario | None = None,
        ckm: ChannelKnowledgeMap | None = None,
        render_mode: str | None = None,
        mask_format: Literal["tuple", "flat"] = "tuple",
        flat_infos: bool = False,
    ) -> None:
        if mask_format not in ("tuple", "flat"):
            raise ValueError(f"mask_format must be 'tuple' or 'flat', got {mask_format!r}")
        self.mask_format = mask_format
        self.flat_infos = flat_infos
        self._info_schema: tuple[str, ...] | None = None
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported: "
                f"{self.metadata['render_modes']} or None"
            )
        self.render_mode = render_mode
        self.swarm = SwarmEnv(config, options, scenario, ckm)
        sw = self.swarm
        self.possible_agents = [f"uav_{u}" for u in range(sw.num_agents)]
        self.agents: list[str] = []
        self._index = {agent: u for u, agent in enumerate(self.possible_agents)}
        nvec = sw.action_space.nvec
        self._mask_split = np.cumsum(nvec)[:-1]
        # Spaces, built once per agent and returned as the same objects (PettingZoo's checker
        # tests identity; one object per agent so that seeding one agent's space leaves the
        # others alone).
        self.action_spaces = {
            agent: MaskedMultiDiscrete(nvec.copy(), self._mask_of(u))
            for u, agent in enumerate(self.possible_agents)
        }
        self.observation_spaces = {
            agent: spaces.Dict(
                {
                    "observation": spaces.Dict(
                        {k: _copy_box(s) for k, s in sw.observation_space.spaces.items()}
                    ),
                    "action_mask": (
                        spaces.Tuple([spaces.MultiBinary(int(n)) for n in nvec])
                        if mask_format == "tuple"
                        else spaces.MultiBinary(int(nvec.sum()))
                    ),
                }
            )
            for agent in self.possible_agents
        }
        self.state_space = _copy_box(sw.observation_space["global"])
        self._obs: dict[str, NDArray[np.float32]] | None = None

    def _mask_of(self, u: int) -> Callable[[], tuple[NDArray[np.int8], ...] | None]:
        """UAV ``u``'s current mask in Gymnasium's per-dimension form (None before reset)."""

        def mask() -> tuple[NDArray[np.int8], ...] | None:
            if not self.agents:
                return None
            row = self.swarm.action_masks()[u].astype(np.int8)
            return tuple(np.split(row, self._mask_split))

        return mask

    # ------------------------------------------------------------------ PettingZoo API

    def observation_space(self, agent: str) -> spaces.Dict:
        """The agent's observation space (the same object on every call)."""
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.MultiDiscrete:
        """The agent's action space (the same object on every call)."""
        return self.action_spaces[agent]

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
        """Start a mission; ``seed`` seeds the fast fading (None: continue the generator)."""
        obs, info = self.swarm.reset(seed=seed, options=options)
        self.agents = self._in_the_air()
        self._obs = obs
        return self._agent_obs(obs, self.agents), self._agent_infos(info, self.agents)

    def step(
        self, actions: dict[str, Any]
    ) -> tuple[
        dict[str, dict[str, Any]],
        dict[str, float],
        dict[str, bool],
        dict[str, bool],
        dict[str, dict[str, Any]],
    ]:
        """Execute one slot; ``actions`` must hold an action for every live agent."""
        if not self.agents:
            raise RuntimeError("no live agents: the mission is over, call reset()")
        joint = self._joint_action(actions)
        landing = self.swarm.roster.landing(self.swarm.slot)
        obs, rewards, terminated, truncated, info = self.swarm.step(joint)
        self._obs = obs
        over = bool(terminated or truncated)
        # The agents that acted, then those that take off for the next slot (a changing
        # swarm, sagin.env.roster): one that lands early is terminated, one that joins gets
        # its first observation, reward 0 and no end.
        nxt = [] if over else self._in_the_air()
        keys = [a for a in self.possible_agents if a in set(self.agents) | set(nxt)]
        out = (
            self._agent_obs(obs, keys),
            {a: float(rewards[self._index[a]]) for a in keys},
            {a: bool(terminated) or bool(landing[self._index[a]]) for a in keys},
            dict.fromkeys(keys, bool(truncated)),
            self._agent_infos(info, keys),
        )
        self.agents = nxt  # at the end the mission is over for the whole swarm
        return out

    def state(self) -> NDArray[np.float32]:
        """(D_global,) float32 global state (eq. uav_state_feature) of the current slot."""
        if self._obs is None:
            raise RuntimeError("call reset() before state()")
        return self._obs["global"][0].copy()

    def action_masks(self) -> dict[str, NDArray[np.bool_]]:
        """Each live agent's (sum(nvec),) bool mask, sb3-contrib's flattened form."""
        masks = self.swarm.action_masks()
        return {a: masks[self._index[a]].copy() for a in self.agents}

    def render(self) -> None:
        """The environment does not render (``metadata["render_modes"] == []``)."""
        gymnasium.logger.warn(
            "You are calling render method without specifying any render mode."
            if self.render_mode is None
            else f"render_mode {self.render_mode!r} is not supported"
        )

    def close(self) -> None:
        """Release the simulator."""
        self.swarm.close()

    # ------------------------------------------------------------------ internals

    def _in_the_air(self) -> list[str]:
        """The agents that act in the current slot (all of them unless the swarm changes)."""
        active = self.swarm.active
        return [a for u, a in enumerate(self.possible_agents) if active[u]]

    def _joint_action(self, actions: dict[str, Any]) -> NDArray[np.int64]:
        """``{agent: (len(nvec),)}`` -> the (U, len(nvec)) array of ``SwarmEnv.step``; zeros
        (not executed) for an agent on the ground."""
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"no action for agent(s) {', '.join(missing)}")
        unknown = sorted(set(actions) - set(self.agents), key=str)
        if unknown:
            raise KeyError(f"actions for unknown or finished agent(s) {unknown}")
        k = len(self._mask_split) + 1
        rows = []
        for agent in self.possible_agents:
            a = np.asarray(actions[agent]) if agent in actions else np.zeros(k, np.int64)
            if a.shape != (k,):
                raise InvalidActionError(f"{agent}: action must have shape ({k},), got {a.shape}")
            rows.append(a)
        return np.stack(rows)

    def _agent_obs(
        self, obs: dict[str, NDArray[np.float32]], agents: list[str]
    ) -> dict[str, dict[str, Any]]:
        masks = self.swarm.action_masks().astype(np.int8)
        out = {}
        for agent in agents:
            u = self._index[agent]
            out[agent] = {
                "observation": {k: v[u] for k, v in obs.items()},
                "action_mask": (
                    tuple(np.split(masks[u], self._mask_split))
                    if self.mask_format == "tuple"
                    else masks[u].copy()
                ),
            }
        return out

    def _agent_infos(self, info: dict[str, Any], agents: list[str]) -> dict[str, dict[str, Any]]:
        per_agent = split_info(info, len(self.possible_agents))
        if self.flat_infos:
            # One schema for every step (libraries build their info specs from the reset's):
            # the keys a mission produces, NaN where a step has none (``episode/*`` until the
            # mission's end).
            if self._info_schema is None:
                self._info_schema = self._flat_info_schema()
            flat = [flatten_info(a) for a in per_agent]
            per_agent = [{k: f.get(k, math.nan) for k in self._info_schema} for f in flat]
        return {a: per_agent[self._index[a]] for a in agents}

    def _flat_info_schema(self) -> tuple[str, ...]:
        """Every flat info key of a mission, from one mission of random masked actions on a
        separate environment of the same configuration (this one's state is not touched)."""
        sw = self.swarm
        probe = SwarmEnv(sw.config, sw.options, sw.scenario, sw.ckm)
        _, info = probe.reset(seed=0)
        keys = dict.fromkeys(flatten_info(split_info(info, 1)[0]))
        rng = np.random.default_rng(0)
        truncated = False
        while not truncated:
            a = random_masked_actions(probe.action_masks(), probe.layout.nvec, rng)
            _, _, _, truncated, info = probe.step(a)
            keys.update(dict.fromkeys(flatten_info(split_info(info, probe.num_agents)[0])))
        return tuple(keys)


def parallel_env(
    config: Config,
    options: EnvOptions | None = None,
    scenario: Scenario | None = None,
    ckm: ChannelKnowledgeMap | None = None,
    render_mode: str | None = None,
    mask_format: Literal["tuple", "flat"] = "tuple",
    flat_infos: bool = False,
) -> SwarmParallelEnv:
    """PettingZoo-style factory: ``parallel_env(config, ...)`` is ``SwarmParallelEnv(...)``."""
    return SwarmParallelEnv(config, options, scenario, ckm, render_mode, mask_format, flat_infos)


def flatten_info(info: dict[str, Any], prefix: str = "") -> dict[str, float]:
    """The numbers of a (nested) info dict under ``a/b`` keys: what loggers and TorchRL's
    info readers take. Non-numeric entries and arrays are left out."""
    out: dict[str, float] = {}
    for k, v in info.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten_info(v, key + "/"))
        elif isinstance(v, bool | int | float | np.integer | np.floating):
            out[key] = float(v)
        elif isinstance(v, np.ndarray) and v.ndim == 0:
            out[key] = float(v)
    return out


class MaskedMultiDiscrete(spaces.MultiDiscrete):
    """A MultiDiscrete whose ``sample()`` without a mask draws among the values the agent's
    current mask allows, so that a tool sampling without masks (PettingZoo's
    ``parallel_seed_test``, a random baseline) only asks for executable actions. ``sample(mask)``
    with an explicit mask (per dimension, or flat as ``mask_format="flat"`` gives it) and
    ``contains`` behave as Gymnasium's; before the first reset and after the mission it samples
    unmasked."""

    def __init__(
        self,
        nvec: NDArray[np.int64],
        current_mask: Callable[[], tuple[NDArray[np.int8], ...] | None],
    ) -> None:
        super().__init__(nvec)
        self._current_mask = current_mask

    def sample(
        self,
        mask: tuple[NDArray[np.int8], ...] | None = None,
        # Gymnasium types the probabilities as int8 arrays too (its stubs; they are floats).
        probability: tuple[NDArray[np.int8], ...] | None = None,
    ) -> NDArray[np.int64]:
        if mask is None and probability is None:
            mask = self._current_mask()
        elif isinstance(mask, np.ndarray):  # the flat form (mask_format="flat")
            mask = tuple(np.split(mask.astype(np.int8), np.cumsum(self.nvec)[:-1]))
        # (asarray: gymnasium 1.2's stubs type the sample as any integer array; it is int64)
        return np.asarray(super().sample(mask=mask, probability=probability), dtype=np.int64)


def _copy_box(box: spaces.Space[Any]) -> spaces.Box:
    """A new Box equal to ``box`` (per-agent spaces must not share an RNG)."""
    assert isinstance(box, spaces.Box)
    dtype: Any = box.dtype  # (gymnasium's stubs differ between versions on this argument)
    return spaces.Box(box.low, box.high, box.shape, dtype)
