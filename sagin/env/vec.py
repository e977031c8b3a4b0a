"""SwarmVecEnv: the swarm as an SB3 ``VecEnv`` whose sub-environments are the UAVs.

One :class:`~sagin.env.swarm.SwarmEnv` is stepped for all UAVs at once; SB3 sees ``U``
sub-environments that share one policy (parameter sharing, Sec. IV-B). Shapes, batch first:

==================== ===================================================================
``num_envs``         ``U`` (``scenario.uav.count``)
observation_space    the per-agent Dict ``{"local": (D_local,), "global": (D_global,)}``
                     float32, so a centralized critic reads ``"global"``
``reset()``          ``{"local": (U, D_local), "global": (U, D_global)}``
``step(actions)``    ``actions`` (U, len(nvec)) int -> ``(obs, rewards (U,) float32, dones (U,)
                     bool, infos: list of U dicts)``
``action_masks()``   (U, sum(nvec)) bool, also ``env_method("action_masks")`` -> U rows
==================== ===================================================================

Episodes. A mission ends after ``N`` slots with a time limit (``SwarmEnv`` reports
``truncated=True``); SB3 spells this ``dones[i] = True`` and
``infos[i]["TimeLimit.truncated"] = True`` (False on every other step, as in
``DummyVecEnv``), so on-policy algorithms bootstrap from ``infos[i]["terminal_observation"]``
(the agent's final obs, a dict of arrays). The swarm then resets at once and the returned obs
is the first of the next mission; the finished mission's trajectory is ``last_mission``.
``infos[i]`` holds the slot's metrics split per agent (:func:`~sagin.env.parallel.split_info`)
and, at the end, ``infos[i]["episode"] = {"r": agent's return, "l": N, ...swarm totals}``
(SB3's logger reads ``r`` and ``l``; SB3's ``VecMonitor`` replaces the entry with its own
``{"r", "l", "t"}``).

A changing swarm (``scenario.mission.late_joiners``, ``early_leavers``; :mod:`sagin.env.roster`).
The VecEnv keeps its ``U`` sub-environments. One whose UAV is on the ground (not yet taken
off, or landed) observes zeros, gets reward 0, has a mask that allows nothing and its action
is not executed; MAPPO leaves such samples out of the update
(:func:`policies.mappo.active_samples`). A UAV that lands early ends its own episode there:
``dones[i] = True``, not truncated, with ``infos[i]["terminal_observation"]``; its
``episode`` entry comes with the others' at the mission's end (``"l"`` its slots in the
air).

Seeding. Missions are seeded from a sequence ``s, s + 1, s + 2, ...``: ``seed(s)`` sets ``s``
for the next ``reset()`` (SB3's convention: seeds take effect at the next reset); each
auto-reset and each unseeded ``reset()`` continue with the next integer; an unseeded first
``reset()`` draws ``s`` from NumPy's global generator (which SB3's ``set_random_seed`` seeds).
The seed of the current mission is ``mission_seed`` and in ``reset_infos[i]["seed"]``.

Sub-environment access. ``get_attr``/``env_method`` act on the one shared ``SwarmEnv``:
results of ``env_method`` whose first axis is the agent (:data:`PER_AGENT_METHODS`) are split
into rows, every other result or attribute is the same object repeated ``len(indices)`` times.
A method called for some indices still runs once, on the whole swarm; ``set_attr`` refuses a
proper subset of indices, because the value would reach every agent.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from sagin.ckm.map import ChannelKnowledgeMap
from sagin.config import Config
from sagin.env.options import EnvOptions
from sagin.env.parallel import split_info
from sagin.env.swarm import SwarmEnv
from sagin.phy.scenario import Scenario

__all__ = ["PER_AGENT_METHODS", "SwarmVecEnv"]

PER_AGENT_METHODS = frozenset({"action_masks"})
"""``SwarmEnv`` methods whose result is batched by agent, ``(U, ...)``: ``env_method`` returns
row ``i`` for sub-environment ``i`` (sb3-contrib's ``get_action_masks`` stacks them)."""


class SwarmVecEnv(VecEnv):
    """Each UAV of one :class:`~sagin.env.swarm.SwarmEnv` as a sub-environment of a VecEnv.

    :param config: the run's configuration (scenario, CKM settings).
    :param options: the variant (CSI source, ablations); :class:`EnvOptions` defaults if None.
    :param scenario: a prebuilt scenario of ``config.scenario`` (built if None).
    :param ckm: a prebuilt map (loaded from the cache or built if None and ``csi == "ckm"``).
    """

    def __init__(
        self,
        config: Config,
        options: EnvOptions | None = None,
        scenario: Scenario | None = None,
        ckm: ChannelKnowledgeMap | None = None,
    ) -> None:
        # Before VecEnv.__init__, which reads get_attr("render_mode").
        self.swarm = SwarmEnv(config, options, scenario, ckm)
        super().__init__(
            self.swarm.num_agents, self.swarm.observation_space, self.swarm.action_space
        )
        self.mission_seed: int | None = None
        """Seed of the current mission (None before the first reset)."""
        self.last_mission: dict[str, NDArray[Any]] = {}
        """``SwarmEnv.history()`` of the last finished mission (the auto-reset clears the
        simulator's own; empty before the first mission ends)."""
        self._actions: NDArray[np.int64] | None = None
        self._returns = np.zeros(self.num_envs)

    # ------------------------------------------------------------------ stepping

    def reset(self) -> dict[str, NDArray[np.float32]]:
        """Start a mission seeded by ``seed()``'s value, else the next seed of the sequence."""
        seed = self._seeds[0]
        if seed is None:
            seed = self._next_seed()
        options = self._options[0] or None
        self._reset_seeds()
        self._reset_options()
        return self._reset_mission(seed, options)

    def step_async(self, actions: NDArray[np.int64]) -> None:
        """Store the (U, len(nvec)) actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """Execute one slot; at the mission's end, record the terminal obs and auto-reset."""
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        actions, self._actions = self._actions, None
        roster = self.swarm.roster
        landing = roster.landing(self.swarm.slot)  # early leavers whose last slot this is
        obs, rewards, terminated, truncated, info = self.swarm.step(actions)
        self._returns += rewards
        infos = split_info(info, self.num_envs)
        done = bool(terminated or truncated)
        for agent_info in infos:
            # As DummyVecEnv: a time limit is a truncation, and SB3 bootstraps its value.
            agent_info["TimeLimit.truncated"] = bool(truncated and not terminated)
        for i in np.flatnonzero(landing).tolist():
            # A UAV that lands early ends its own episode (terminated: nothing follows, no
            # bootstrap); its sub-environment stays, inactive, until the mission ends.
            infos[i]["terminal_observation"] = {k: v[i].copy() for k, v in obs.items()}
        if done:
            self.last_mission = self.swarm.history()
            flown = np.minimum(roster.leave, self.swarm.slot) - roster.join
            for i, agent_info in enumerate(infos):
                agent_info["terminal_observation"] = {k: v[i].copy() for k, v in obs.items()}
                agent_info["episode"] = {
                    "r": float(self._returns[i]),
                    "l": int(flown[i]),
                    "seed": self.mission_seed,
                    **agent_info.get("episode", {}),
                }
            obs = self._reset_mission(self._next_seed(), None)
        dones = np.full(self.num_envs, done) | landing
        return obs, rewards.astype(np.float32), dones, infos

    def action_masks(self) -> NDArray[np.bool_]:
        """(U, sum(nvec)) bool masks of the current slot, sb3-contrib's flattened form."""
        return self.swarm.action_masks().copy()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()`` with ``seed`` (drawn if None); later missions follow on.

        All sub-environments share the mission, hence one seed, repeated ``U`` times.
        """
        if seed is None:
            seed = self._draw_seed()
        self._seeds = [seed] * self.num_envs
        return self._seeds

    def close(self) -> None:
        """Release the simulator."""
        self.swarm.close()

    def get_images(self) -> Sequence[NDArray[Any] | None]:
        """The swarm does not render."""
        return [None] * self.num_envs

    # ------------------------------------------------------------------ sub-env access

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The shared ``SwarmEnv``'s attribute, once per index."""
        idx = self._indices(indices)
        if attr_name == "render_mode" and not hasattr(self.swarm, "render_mode"):
            value = None  # SwarmEnv renders nothing (metadata["render_modes"] == [])
        else:
            value = getattr(self.swarm, attr_name)
        return [value] * len(idx)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the shared ``SwarmEnv`` (all indices, or refused)."""
        if sorted(self._indices(indices)) != list(range(self.num_envs)):
            raise ValueError(
                f"set_attr({attr_name!r}) for some agents only: the agents share one SwarmEnv"
            )
        setattr(self.swarm, attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """Call the shared ``SwarmEnv``'s method once; split by agent or repeat per index."""
        idx = self._indices(indices)
        result = getattr(self.swarm, method_name)(*method_args, **method_kwargs)
        if method_name in PER_AGENT_METHODS:
            return [result[i] for i in idx]
        return [result] * len(idx)

    def env_is_wrapped(
        self, wrapper_class: type[object], indices: VecEnvIndices = None
    ) -> list[bool]:
        """The simulator is no ``gymnasium.Env``, so never wrapped."""
        del wrapper_class
        return [False] * len(self._indices(indices))

    # ------------------------------------------------------------------ internals

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        idx = [int(i) for i in self._get_indices(indices)]
        bad = [i for i in idx if not 0 <= i < self.num_envs]
        if bad:
            raise IndexError(f"sub-environment indices {bad} outside 0..{self.num_envs - 1}")
        return idx

    def _reset_mission(
        self, seed: int, options: dict[str, Any] | None
    ) -> dict[str, NDArray[np.float32]]:
        obs, info = self.swarm.reset(seed=seed, options=options)
        self.mission_seed = seed
        self._returns[:] = 0.0
        self.reset_infos = [{**d, "seed": seed} for d in split_info(info, self.num_envs)]
        return obs

    def _next_seed(self) -> int:
        return self._draw_seed() if self.mission_seed is None else self.mission_seed + 1

    @staticmethod
    def _draw_seed() -> int:
        # As VecEnv.seed(None): from NumPy's global generator, which set_random_seed seeds.
        return int(np.random.randint(0, np.iinfo(np.uint32).max, dtype=np.uint32))
