"""A replay buffer of whole swarm time rows, for MADDPG's centralized critics.

SB3's :class:`~stable_baselines3.common.buffers.DictReplayBuffer` already stores its data as
``(rows, n_envs, ...)``; it samples one random ``(row, env)`` pair per sample. A centralized
critic needs every agent's observation and action of the *same* slot, so
:class:`SwarmReplayBuffer` samples rows and returns all ``U`` agents of each. Departures from
the parent, each marked ``# Swarm:`` in the code:

1. :meth:`SwarmReplayBuffer.sample` returns whole rows (``(B, U, ...)`` per-agent arrays);
2. observation keys the agents share (``"global"``: every agent's copy is the same) are stored
   once per row, not ``U`` times (with 3., the paper profile's buffer takes 2.2 GB, not 20 GB);
3. the action masks of the observation and of the next observation are stored with each row,
   bit-packed, so the target actor respects the masks of the next slot;
4. pickling (``save_replay_buffer``) writes only the filled rows.

Units: ``buffer_size`` counts agent transitions as in SB3 (``buffer_size // n_envs`` rows,
each one slot of the whole swarm); ``sample(batch_size)`` draws ``batch_size`` rows.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch as th
from gymnasium import spaces
from numpy.typing import NDArray
from stable_baselines3.common.buffers import DictReplayBuffer
from stable_baselines3.common.type_aliases import TensorDict
from stable_baselines3.common.vec_env import VecNormalize

__all__ = ["SwarmReplayBuffer", "SwarmReplayBufferSamples"]


class SwarmReplayBufferSamples(NamedTuple):
    """A batch of ``B`` swarm time rows of ``U`` agents (``A = sum(nvec)``).

    Per-agent observation keys are ``(B, U, D)``, shared keys ``(B, D)``.
    """

    observations: TensorDict
    actions: th.Tensor
    """(B, U, len(nvec)) int64, the executed sub-actions."""
    next_observations: TensorDict
    dones: th.Tensor
    """(B, U) float32, 1 where the episode terminated (time limits excluded)."""
    rewards: th.Tensor
    """(B, U) float32."""
    action_masks: th.Tensor
    """(B, U, A) bool, masks of ``observations``."""
    next_action_masks: th.Tensor
    """(B, U, A) bool, masks of ``next_observations`` (at a mission's end, those of the last
    slot, as the environment reports them)."""


class SwarmReplayBuffer(DictReplayBuffer):
    """Replay buffer of swarm time rows: all agents of one slot, with their action masks.

    :param buffer_size: capacity in agent transitions (``buffer_size // n_envs`` rows).
    :param observation_space: the per-agent Dict observation space.
    :param action_space: the per-agent MultiDiscrete action space.
    :param device: torch device of the sampled tensors.
    :param n_envs: ``U``, the agents (sub-environments of the VecEnv).
    :param optimize_memory_usage: not supported (as ``DictReplayBuffer``).
    :param handle_timeout_termination: bootstrap through time limits (SB3 GH #284).
    :param shared_keys: observation keys identical for every agent, stored once per row.
    """

    def __init__(
        self,
        buffer_size: int,
        observation_space: spaces.Dict,
        action_space: spaces.MultiDiscrete,
        device: th.device | str = "auto",
        n_envs: int = 1,
        optimize_memory_usage: bool = False,
        handle_timeout_termination: bool = True,
        shared_keys: tuple[str, ...] = ("global",),
    ) -> None:
        if not isinstance(action_space, spaces.MultiDiscrete):
            raise TypeError(
                f"SwarmReplayBuffer needs a MultiDiscrete action space, got {action_space}"
            )
        missing = [k for k in shared_keys if k not in observation_space.spaces]
        if missing:
            raise KeyError(f"shared observation keys {missing} not in {list(observation_space)}")
        self.shared_keys = tuple(shared_keys)
        per_agent = spaces.Dict(
            {k: s for k, s in observation_space.spaces.items() if k not in self.shared_keys}
        )
        super().__init__(
            buffer_size,
            per_agent,
            action_space,
            device,
            n_envs,
            optimize_memory_usage,
            handle_timeout_termination,
        )
        self.observation_space = observation_space
        rows = self.buffer_size
        # Swarm (2): one copy of each shared key per row.
        self.shared_observations: dict[str, NDArray[Any]] = {}
        for k in self.shared_keys:
            shape = observation_space[k].shape
            assert shape is not None  # a Box always has one
            self.shared_observations[k] = np.zeros((rows, *shape), observation_space[k].dtype)
        self.shared_next_observations = {
            k: np.zeros_like(v) for k, v in self.shared_observations.items()
        }
        # Swarm (3): masks, (rows, U, ceil(A / 8)) uint8 bit-packed.
        self.nvec = np.asarray(action_space.nvec, np.int64)
        self.mask_dim = int(self.nvec.sum())
        packed = (self.mask_dim + 7) // 8
        self.action_masks = np.zeros((rows, n_envs, packed), np.uint8)
        self.next_action_masks = np.zeros_like(self.action_masks)
        self._staged: tuple[NDArray[np.bool_], NDArray[np.bool_]] | None = None

    def stage_action_masks(
        self, action_masks: NDArray[np.bool_], next_action_masks: NDArray[np.bool_]
    ) -> None:
        """Give the masks of the transition the next :meth:`add` stores, each (U, A) bool."""
        expected = (self.n_envs, self.mask_dim)
        for name, m in (("action_masks", action_masks), ("next_action_masks", next_action_masks)):
            if np.shape(m) != expected:
                raise ValueError(f"{name}: expected shape {expected}, got {np.shape(m)}")
        self._staged = (np.asarray(action_masks, bool), np.asarray(next_action_masks, bool))

    def add(  # type: ignore[override]
        self,
        obs: dict[str, NDArray[Any]],
        next_obs: dict[str, NDArray[Any]],
        action: NDArray[Any],
        reward: NDArray[Any],
        done: NDArray[Any],
        infos: list[dict[str, Any]],
    ) -> None:
        """Store one slot of the swarm; the masks come from :meth:`stage_action_masks`."""
        if self._staged is None:
            raise RuntimeError("call stage_action_masks() before add(): masks travel with a row")
        masks, next_masks = self._staged
        self._staged = None
        for key in self.shared_keys:
            for src, dst in (
                (obs, self.shared_observations),
                (next_obs, self.shared_next_observations),
            ):
                rows = np.asarray(src[key])
                # A key shared in name only would be silently truncated to agent 0's copy.
                if not np.array_equal(rows, np.broadcast_to(rows[0], rows.shape)):
                    raise ValueError(f"observation key {key!r} differs between agents")
                dst[key][self.pos] = rows[0]
        self.action_masks[self.pos] = np.packbits(masks, axis=-1)
        self.next_action_masks[self.pos] = np.packbits(next_masks, axis=-1)
        super().add(obs, next_obs, action, reward, done, infos)  # advances self.pos

    def sample(  # type: ignore[override]
        self, batch_size: int, env: VecNormalize | None = None
    ) -> SwarmReplayBufferSamples:
        """``batch_size`` swarm rows drawn uniformly with replacement."""
        return super().sample(batch_size, env)  # type: ignore[return-value]

    def _get_samples(  # type: ignore[override]
        self, batch_inds: NDArray[np.int64], env: VecNormalize | None = None
    ) -> SwarmReplayBufferSamples:
        # Swarm (1): every agent of each sampled row, where the parent draws one env per row.
        def observations(
            per_agent: dict[str, NDArray[Any]], shared: dict[str, NDArray[Any]]
        ) -> TensorDict:
            out = {k: v[batch_inds] for k, v in per_agent.items()}
            out.update({k: v[batch_inds] for k, v in shared.items()})
            normalized = self._normalize_obs(out, env)
            assert isinstance(normalized, dict)
            return {k: self.to_torch(normalized[k]) for k in self.observation_space.spaces}

        def unpack(packed: NDArray[np.uint8]) -> th.Tensor:
            bits = np.unpackbits(packed[batch_inds], axis=-1, count=self.mask_dim)
            return self.to_torch(bits.astype(bool))

        dones = self.dones[batch_inds] * (1 - self.timeouts[batch_inds])
        rewards = self._normalize_reward(self.rewards[batch_inds], env)
        return SwarmReplayBufferSamples(
            observations=observations(self.observations, self.shared_observations),
            actions=self.to_torch(self.actions[batch_inds]).long(),
            next_observations=observations(self.next_observations, self.shared_next_observations),
            dones=self.to_torch(dones),
            rewards=self.to_torch(rewards),
            action_masks=unpack(self.action_masks),
            next_action_masks=unpack(self.next_action_masks),
        )

    # Swarm (4): a buffer that is not full is pickled without its empty rows.
    _ROW_DICTS = (
        "observations",
        "next_observations",
        "shared_observations",
        "shared_next_observations",
    )
    _ROW_ARRAYS = ("actions", "rewards", "dones", "timeouts", "action_masks", "next_action_masks")

    _FORMAT = 1
    """Version of the ``.npz`` layout of :meth:`save_npz`."""

    def save_npz(self, path: str | Path) -> None:
        """Write the filled rows as ``.npz`` (no pickle): every row array, the position, and
        the shape facts :meth:`load_npz` checks."""
        rows = self.buffer_size if self.full else self.pos
        # Any, not NDArray | np.generic: np.savez checks **arrays against its allow_pickle: bool.
        arrays: dict[str, Any] = {
            "format": np.int64(self._FORMAT),
            "pos": np.int64(self.pos),
            "full": np.bool_(self.full),
            "buffer_size": np.int64(self.buffer_size),
            "n_envs": np.int64(self.n_envs),
            "mask_dim": np.int64(self.mask_dim),
        }
        for name in self._ROW_DICTS:
            for k, v in getattr(self, name).items():
                arrays[f"{name}/{k}"] = v[:rows]
        for name in self._ROW_ARRAYS:
            arrays[name] = getattr(self, name)[:rows]
        with open(path, "wb") as fh:
            np.savez(fh, **arrays)

    def load_npz(self, path: str | Path) -> None:
        """Fill this buffer from :meth:`save_npz`'s file (``allow_pickle=False``).

        :raises ValueError: a file of another format, capacity, swarm size or action space.
        """
        with np.load(path, allow_pickle=False) as z:
            for key, mine in (
                ("format", self._FORMAT),
                ("buffer_size", self.buffer_size),
                ("n_envs", self.n_envs),
                ("mask_dim", self.mask_dim),
            ):
                if key not in z or int(z[key]) != mine:
                    got = int(z[key]) if key in z else None
                    raise ValueError(f"{path}: replay buffer {key} {got}, expected {mine}")
            rows = self.buffer_size if bool(z["full"]) else int(z["pos"])
            for name in self._ROW_DICTS:
                for k, v in getattr(self, name).items():
                    v[:rows] = z[f"{name}/{k}"]
            for name in self._ROW_ARRAYS:
                getattr(self, name)[:rows] = z[name]
            self.pos = int(z["pos"])
            self.full = bool(z["full"])

    def __getstate__(self) -> dict[str, Any]:
        state = self.__dict__.copy()
        if not self.full:
            for name in self._ROW_DICTS:
                state[name] = {k: v[: self.pos].copy() for k, v in state[name].items()}
            for name in self._ROW_ARRAYS:
                state[name] = state[name][: self.pos].copy()
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)

        def pad(arr: NDArray[Any]) -> NDArray[Any]:
            if arr.shape[0] == self.buffer_size:
                return arr
            full = np.zeros((self.buffer_size, *arr.shape[1:]), arr.dtype)
            full[: arr.shape[0]] = arr
            return full

        for name in self._ROW_DICTS:
            setattr(self, name, {k: pad(v) for k, v in getattr(self, name).items()})
        for name in self._ROW_ARRAYS:
            setattr(self, name, pad(getattr(self, name)))
