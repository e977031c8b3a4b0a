"""ParallelEnvVec: any homogeneous PettingZoo ``ParallelEnv`` as an SB3 ``VecEnv``.

Each agent of each wrapped env is a sub-environment, so one policy acts for all of them
(parameter sharing), and the project's MAPPO and IPPO train it unchanged:
``MAPPO("MultiInputPolicy", ParallelEnvVec(env))``. Shapes, with ``C`` copies of the env,
``U = len(possible_agents)`` and sub-environment ``c * U + u`` agent ``u`` of copy ``c``:

==================== ===================================================================
``num_envs``         ``C * U``
observation_space    Dict ``{"local": (D_local,), "global": (D_global,)}`` float32: the
                     actor reads ``local`` (the agent's observation, flattened with
                     :func:`gymnasium.spaces.flatten`, its ``action_mask`` entry removed),
                     the centralized critic reads ``global``
``global``           ``"state"``: the env's ``state()`` (``D_global = `` its flat size);
                     ``"pooled"``: every agent's ``[local, 1]`` in ``possible_agents``
                     order, zeros for an agent not acting (``D_global = U (D_local + 1)``),
                     which :class:`~policies.extractors.CentralCriticExtractor` mean-pools
                     (permutation-invariant). ``"auto"``: ``"state"`` where the env has a
                     ``state_space``, else ``"pooled"``
action_space         the agents' ``Discrete(n)`` or ``MultiDiscrete(nvec)``, starting at 0
``action_masks()``   (C * U, n or sum(nvec)) bool, sb3-contrib's flattened form, also
                     ``env_method("action_masks")`` row by row
``critic_dims``      the :class:`~policies.extractors.SwarmDims` MAPPO's critic reads
                     ``global`` with: ``(U, 0)`` pooled, ``(1, 0)`` from ``state()``
==================== ===================================================================

Masks. An agent's mask is ``observation[agent]["action_mask"]``, else
``infos[agent]["action_mask"]`` (PettingZoo's order), else everything allowed; either flat (``n`` or
``sum(nvec)`` entries, 1 = allowed) or, for MultiDiscrete, Gymnasium's tuple of one array
per dimension. An acting agent must have at least one allowed value per dimension.

Agents that leave or join. A sub-environment whose agent is not acting (it terminated or
was truncated before the others, or it has not joined yet) keeps its place: its ``local``
is zeros, its reward 0, its mask allows nothing, and its sampled action is not sent to the
env. MAPPO reads an all-False mask as an inactive sample and leaves it out of the update
(:func:`policies.mappo.active_samples`). An agent's own end is ``dones[i] = True`` with
``infos[i]["terminal_observation"]``, ``infos[i]["TimeLimit.truncated"]`` (truncated and
not terminated: SB3 bootstraps its value) and ``infos[i]["episode"] = {"r", "l"}`` (its
return and number of actions); a copy resets once no agent of it is left
(``env.agents == []``).

Seeding: ``seed(s)`` seeds the next ``reset()``, copy ``c`` with ``s + c``; the automatic
resets after that pass no seed (each env continues its own generator), so a run is a
function of ``s``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray
from pettingzoo import ParallelEnv
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from policies.extractors import SwarmDims

__all__ = ["MASK_KEY", "PER_AGENT_METHODS", "GlobalState", "ParallelEnvVec"]

MASK_KEY = "action_mask"
"""The key of an agent's mask in its info or in its Dict observation (PettingZoo's)."""

PER_AGENT_METHODS = frozenset({"action_masks"})
"""The wrapper's own methods that ``env_method`` answers row by row, one per agent."""

GlobalState = Literal["auto", "state", "pooled"]
"""Where the critic's ``global`` comes from (see the module docstring)."""


class ParallelEnvVec(VecEnv):
    """The agents of one or more copies of a PettingZoo ``ParallelEnv`` as sub-environments.

    :param env: a homogeneous ``ParallelEnv`` (every agent with the same observation and
        action space), or a sequence of copies of one (more sub-environments per step).
    :param global_state: the critic's ``global``: ``"state"`` (``env.state()``),
        ``"pooled"`` (the agents' observations) or ``"auto"`` (``"state"`` where the env has
        a ``state_space``).
    :raises ValueError: the agents' spaces differ, the action space is neither Discrete
        nor MultiDiscrete, or ``global_state="state"`` on an env without ``state_space``.
    """

    def __init__(
        self, env: ParallelEnv | Sequence[ParallelEnv], global_state: GlobalState = "auto"
    ) -> None:
        self.envs: list[ParallelEnv] = list(env) if isinstance(env, Sequence) else [env]
        """The wrapped copies, in sub-environment order."""
        if not self.envs:
            raise ValueError("env: an empty sequence of ParallelEnvs")
        self.agents: tuple[str, ...] = tuple(self.envs[0].possible_agents)
        """``possible_agents``, the order of a copy's sub-environments."""
        if not self.agents:
            raise ValueError("env.possible_agents is empty: no agent to train")
        obs_space, act_space = self._shared_spaces()
        self._inner_space, self._inner_key = _without_mask(obs_space)
        self._nvec = _action_dims(act_space)
        self._start = np.asarray(getattr(act_space, "start", 0), dtype=np.int64)
        self._discrete = isinstance(act_space, spaces.Discrete)
        self.global_state: Literal["state", "pooled"] = self._global_mode(global_state)
        """The resolved source of the critic's ``global``."""

        self.num_agents = len(self.agents)
        d_local = int(spaces.flatdim(self._inner_space))
        if self.global_state == "state":
            d_global = int(spaces.flatdim(self.envs[0].state_space))
            self.critic_dims = SwarmDims(1, 0)
        else:
            d_global = self.num_agents * (d_local + 1)
            self.critic_dims = SwarmDims(self.num_agents, 0)
        observation_space = spaces.Dict(
            {
                "local": spaces.Box(-np.inf, np.inf, (d_local,), np.float32),
                "global": spaces.Box(-np.inf, np.inf, (d_global,), np.float32),
            }
        )
        sb3_action_space: spaces.Space[Any] = (
            spaces.Discrete(int(self._nvec[0]))
            if self._discrete
            else spaces.MultiDiscrete(self._nvec)
        )
        n = len(self.envs) * self.num_agents
        shape = (len(self.envs), self.num_agents)
        self._active = np.zeros(shape, dtype=bool)
        self._masks = np.zeros((*shape, int(self._nvec.sum())), dtype=bool)
        self._local = np.zeros((*shape, d_local), dtype=np.float32)
        self._global = np.zeros((len(self.envs), d_global), dtype=np.float32)
        self._returns = np.zeros(shape)
        self._lengths = np.zeros(shape, dtype=np.int64)
        self._actions: NDArray[np.int64] | None = None
        super().__init__(n, observation_space, sb3_action_space)

    # ------------------------------------------------------------------ stepping

    def reset(self) -> dict[str, NDArray[np.float32]]:
        """Reset every copy, seeded by ``seed()``'s value (copy ``c`` with ``seed + c``)."""
        seed, options = self._seeds[0], self._options[0] or None
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        for c in range(len(self.envs)):
            self._reset_copy(c, None if seed is None else seed + c, options)
        return self._observation()

    def step_async(self, actions: NDArray[np.int64]) -> None:
        """Store the (num_envs,) or (num_envs, len(nvec)) actions for :meth:`step_wait`."""
        actions = np.asarray(actions)
        if actions.shape[:1] != (self.num_envs,):
            raise ValueError(f"actions of shape {actions.shape}: expected ({self.num_envs}, ...)")
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step every copy with its acting agents' actions; reset a copy none is left of."""
        if self._actions is None:
            raise RuntimeError("step_async() must be called before step_wait()")
        actions = self._actions.reshape(len(self.envs), self.num_agents, -1)
        self._actions = None
        rewards = np.zeros((len(self.envs), self.num_agents), dtype=np.float32)
        dones = np.zeros((len(self.envs), self.num_agents), dtype=bool)
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for c, env in enumerate(self.envs):
            joint = {
                a: self._env_action(actions[c, u])
                for u, a in enumerate(self.agents)
                if self._active[c, u]
            }
            obs, rew, terminated, truncated, info = env.step(joint)
            for u, a in enumerate(self.agents):
                if a in info:
                    infos[c * self.num_agents + u] = dict(info[a])
                if self._active[c, u]:
                    rewards[c, u] = float(rew.get(a, 0.0))
            self._returns[c] += rewards[c]
            self._lengths[c] += self._active[c]
            # The critic's view of this step, for the terminal observations of agents ending.
            global_now = self._global_of(c, obs, list(obs))
            remaining = set(env.agents)
            for u, a in enumerate(self.agents):
                ended = bool(terminated.get(a, False) or truncated.get(a, False))
                if ended:
                    remaining.discard(a)
                if not self._active[c, u] or (not ended and a in remaining):
                    continue
                agent_info = infos[c * self.num_agents + u]
                dones[c, u] = True
                agent_info["TimeLimit.truncated"] = bool(
                    truncated.get(a, False) and not terminated.get(a, False)
                )
                if a in obs:
                    agent_info["terminal_observation"] = {
                        "local": self._local_of(a, obs[a]),
                        "global": global_now.copy(),
                    }
                agent_info["episode"] = {
                    "r": float(self._returns[c, u]),
                    "l": int(self._lengths[c, u]),
                }
                self._returns[c, u], self._lengths[c, u] = 0.0, 0
            if not remaining:
                self._reset_copy(c, None, None)
            else:
                acting = [a for a in self.agents if a in remaining]
                # The state of this step serves the next one too; a pool has lost agents.
                self._take(
                    c, obs, info, acting, global_now if self.global_state == "state" else None
                )
        return self._observation(), rewards.reshape(-1), dones.reshape(-1), infos

    def action_masks(self) -> NDArray[np.bool_]:
        """(num_envs, n or sum(nvec)) bool: each acting agent's mask, all False for an
        inactive sub-environment."""
        return self._masks.reshape(self.num_envs, -1).copy()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Seed the next ``reset()``: copy ``c`` with ``seed + c`` (drawn if None)."""
        if seed is None:
            seed = int(np.random.randint(0, np.iinfo(np.uint32).max - len(self.envs)))
        self._seeds = [seed + c for c in range(len(self.envs)) for _ in self.agents]
        return self._seeds

    def close(self) -> None:
        """Close every copy."""
        for env in self.envs:
            env.close()

    def get_images(self) -> Sequence[NDArray[Any] | None]:
        """No images: a ``ParallelEnv`` renders the whole env, not one agent."""
        return [None] * self.num_envs

    # ------------------------------------------------------------------ sub-env access

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The wrapper's per-agent methods, else the attribute of each index's copy."""
        idx = self._indices(indices)
        if attr_name in PER_AGENT_METHODS:
            return [getattr(self, attr_name)] * len(idx)
        copies = [self.envs[i // self.num_agents] for i in idx]
        if attr_name == "render_mode":
            return [getattr(env, "render_mode", None) for env in copies]
        return [getattr(env, attr_name) for env in copies]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the copies, all agents of each at once (else refused)."""
        idx = self._indices(indices)
        copies = sorted({i // self.num_agents for i in idx})
        wanted = {c * self.num_agents + u for c in copies for u in range(self.num_agents)}
        if wanted != set(idx):
            raise ValueError(
                f"set_attr({attr_name!r}) for some agents of a copy: its agents share one env"
            )
        for c in copies:
            setattr(self.envs[c], attr_name, value)

    def env_method(
        self,
        method_name: str,
        *method_args: Any,
        indices: VecEnvIndices = None,
        **method_kwargs: Any,
    ) -> list[Any]:
        """The wrapper's per-agent methods row by row (``action_masks``); any other method
        called once per copy and its result repeated for each index of that copy."""
        idx = self._indices(indices)
        if method_name in PER_AGENT_METHODS:
            rows = getattr(self, method_name)(*method_args, **method_kwargs)
            return [rows[i] for i in idx]
        results: dict[int, Any] = {}
        for c in sorted({i // self.num_agents for i in idx}):
            method = getattr(self.envs[c], method_name)
            results[c] = method(*method_args, **method_kwargs)
        return [results[i // self.num_agents] for i in idx]

    def env_is_wrapped(
        self, wrapper_class: type[object], indices: VecEnvIndices = None
    ) -> list[bool]:
        """A ``ParallelEnv`` is no ``gymnasium.Env``, so never wrapped by a Gymnasium wrapper."""
        del wrapper_class
        return [False] * len(self._indices(indices))

    # ------------------------------------------------------------------ internals

    def _shared_spaces(self) -> tuple[spaces.Space[Any], spaces.Space[Any]]:
        """The one observation and action space of every agent of every copy."""
        first = self.envs[0]
        obs_space = first.observation_space(self.agents[0])
        act_space = first.action_space(self.agents[0])
        for c, env in enumerate(self.envs):
            if tuple(env.possible_agents) != self.agents:
                raise ValueError(
                    f"env copy {c} has possible_agents {list(env.possible_agents)}, "
                    f"copy 0 {list(self.agents)}"
                )
            for a in self.agents:
                if env.observation_space(a) != obs_space:
                    raise ValueError(
                        f"observation_space({a!r}) = {env.observation_space(a)} differs from "
                        f"{self.agents[0]!r}'s {obs_space}: ParallelEnvVec shares one policy, "
                        "so the agents must be homogeneous"
                    )
                if env.action_space(a) != act_space:
                    raise ValueError(
                        f"action_space({a!r}) = {env.action_space(a)} differs from "
                        f"{self.agents[0]!r}'s {act_space}: the agents must be homogeneous"
                    )
        return obs_space, act_space

    def _global_mode(self, global_state: str) -> Literal["state", "pooled"]:
        has_state = all(
            isinstance(getattr(env, "state_space", None), spaces.Space) for env in self.envs
        )
        if global_state == "auto":
            return "state" if has_state else "pooled"
        if global_state == "state":
            if not has_state:
                raise ValueError(
                    "global_state='state' but the env has no state_space (and so no state()): "
                    "use global_state='pooled' or 'auto'"
                )
            return "state"
        if global_state == "pooled":
            return "pooled"
        raise ValueError(f"global_state={global_state!r}: expected 'auto', 'state' or 'pooled'")

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        idx = [int(i) for i in self._get_indices(indices)]
        bad = [i for i in idx if not 0 <= i < self.num_envs]
        if bad:
            raise IndexError(f"sub-environment indices {bad} outside 0..{self.num_envs - 1}")
        return idx

    def _reset_copy(self, c: int, seed: int | None, options: dict[str, Any] | None) -> None:
        """Reset copy ``c`` and take its first observations, masks and infos."""
        obs, info = self.envs[c].reset(seed=seed, options=options)
        acting = [a for a in self.agents if a in set(self.envs[c].agents)]
        self._take(c, obs, info, acting)
        self._returns[c], self._lengths[c] = 0.0, 0
        for u, a in enumerate(self.agents):
            self.reset_infos[c * self.num_agents + u] = dict(info.get(a, {}))

    def _take(
        self,
        c: int,
        obs: Mapping[str, Any],
        info: Mapping[str, Any],
        acting: list[str],
        global_: NDArray[Any] | None = None,
    ) -> None:
        """Copy ``c``'s next observations and masks, for its ``acting`` agents (``global_``:
        the copy's ``global`` where already known)."""
        self._active[c] = False
        self._masks[c] = False
        self._local[c] = 0.0
        for u, a in enumerate(self.agents):
            if a not in acting:
                continue
            if a not in obs:
                raise ValueError(f"agent {a!r} is in env.agents but has no observation")
            self._active[c, u] = True
            self._local[c, u] = self._local_of(a, obs[a])
            self._masks[c, u] = self._mask_of(a, obs[a], info.get(a, {}))
        self._global[c] = self._global_of(c, obs, acting) if global_ is None else global_

    def _observation(self) -> dict[str, NDArray[np.float32]]:
        n = self.num_agents
        return {
            "local": self._local.reshape(self.num_envs, -1).copy(),
            "global": np.repeat(self._global, n, axis=0),
        }

    def _local_of(self, agent: str, obs: Any) -> NDArray[np.float32]:
        """An agent's observation without its mask, flattened to (D_local,) float32."""
        if self._inner_key is not None:  # a Dict {"observation": ..., "action_mask": ...}
            if not isinstance(obs, Mapping) or self._inner_key not in obs:
                raise ValueError(f"agent {agent!r}'s observation has no key {self._inner_key!r}")
            obs = obs[self._inner_key]
        elif isinstance(obs, Mapping) and MASK_KEY in obs:
            obs = {k: v for k, v in obs.items() if k != MASK_KEY}
        flat = spaces.flatten(self._inner_space, obs)
        return np.asarray(flat, dtype=np.float32).reshape(-1)

    def _global_of(self, c: int, obs: Mapping[str, Any], present: list[str]) -> NDArray[Any]:
        """Copy ``c``'s ``global``: its state, or every present agent's ``[local, 1]``."""
        if self.global_state == "state":
            state = np.asarray(self.envs[c].state(), dtype=np.float32).reshape(-1)
            if state.shape != self._global.shape[1:]:
                raise ValueError(
                    f"env.state() has {state.size} entries, its state_space {self._global.shape[1]}"
                )
            return state
        rows = np.zeros((self.num_agents, self._local.shape[-1] + 1), dtype=np.float32)
        for u, a in enumerate(self.agents):
            if a in present and a in obs:
                rows[u, :-1] = self._local_of(a, obs[a])
                rows[u, -1] = 1.0
        return rows.reshape(-1)

    def _mask_of(self, agent: str, obs: Any, info: Mapping[str, Any]) -> NDArray[np.bool_]:
        """An acting agent's mask in sb3-contrib's flat form, (n or sum(nvec),) bool."""
        # PettingZoo's order (pettingzoo.test.parallel_test.sample_action): observation first.
        if isinstance(obs, Mapping) and MASK_KEY in obs:
            raw, where = obs[MASK_KEY], f"observation[{agent!r}][{MASK_KEY!r}]"
        elif MASK_KEY in info:
            raw, where = info[MASK_KEY], f"infos[{agent!r}][{MASK_KEY!r}]"
        else:
            return np.ones(int(self._nvec.sum()), dtype=bool)
        if isinstance(raw, tuple | list):
            sizes = [np.asarray(m).size for m in raw]
            if sizes != self._nvec.tolist():
                raise ValueError(f"{where}: per-dimension masks of sizes {sizes}, "
                                 f"expected {self._nvec.tolist()}")  # fmt: skip
            mask = np.concatenate([np.asarray(m).reshape(-1) for m in raw]).astype(bool)
        else:
            mask = np.asarray(raw).reshape(-1).astype(bool)
            if mask.size != int(self._nvec.sum()):
                raise ValueError(f"{where} has {mask.size} entries, expected "
                                 f"{int(self._nvec.sum())} (n or sum(nvec))")  # fmt: skip
        for d, head in enumerate(np.split(mask, np.cumsum(self._nvec)[:-1])):
            if not head.any():
                raise ValueError(
                    f"{where} allows no value of action dimension {d}: an acting agent needs "
                    "an allowed action (an all-False mask marks an inactive sub-environment)"
                )
        return mask

    def _env_action(self, action: NDArray[np.int64]) -> Any:
        """The env's action of a sub-environment's (len(nvec),) action (with the space's
        ``start`` added back)."""
        if self._discrete:
            return int(action[0] + self._start)
        return np.asarray(action, dtype=np.int64) + self._start


def _without_mask(space: spaces.Space[Any]) -> tuple[spaces.Space[Any], str | None]:
    """The part of an agent's observation space the actor reads, and the key it is under:
    a Dict's ``observation`` entry where it has only that one beside ``action_mask``
    (PettingZoo's convention), its other entries otherwise (key None), or the space itself
    if it has no mask entry (key None)."""
    if not isinstance(space, spaces.Dict) or MASK_KEY not in space.spaces:
        return space, None
    rest = {k: v for k, v in space.spaces.items() if k != MASK_KEY}
    if set(rest) == {"observation"}:
        return rest["observation"], "observation"
    if not rest:
        raise ValueError("the observation space has an 'action_mask' entry and nothing else")
    return spaces.Dict(rest), None


def _action_dims(space: spaces.Space[Any]) -> NDArray[np.int64]:
    """``[n]`` of a Discrete, ``nvec`` of a 1-D MultiDiscrete action space."""
    if isinstance(space, spaces.Discrete):
        return np.array([int(space.n)], dtype=np.int64)
    if isinstance(space, spaces.MultiDiscrete) and len(space.nvec.shape) == 1:
        return np.asarray(space.nvec, dtype=np.int64)
    raise ValueError(
        f"action space {space}: ParallelEnvVec takes Discrete or 1-D MultiDiscrete actions "
        "(what MaskablePPO masks)"
    )
