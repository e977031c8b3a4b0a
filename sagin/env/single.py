"""SwarmGymEnv: the whole swarm as one Gymnasium agent, for single-agent tools.

==================== ===================================================================
make                 ``gymnasium.make("sagin/Swarm-v0", profile="quick")`` after
                     ``import sagin`` (which registers it), or in one call
                     ``gymnasium.make("sagin:sagin/Swarm-v0")``
agent                one: the swarm's joint decision (a centralized controller)
action               MultiDiscrete ``tile(nvec, U)``, int64, shape ``(U * len(nvec),)``:
                     UAV ``u``'s heading, BS and MA indices at ``u * len(nvec) + (0, 1, 2)``
                     (:mod:`sagin.env.actions`)
observation          Dict ``{"local": (U * D_local,), "global": (D_global,)}`` float32: every
                     UAV's local observation of :class:`~sagin.env.swarm.SwarmEnv`, UAV-major,
                     and the global state once (it is the same for every UAV)
reward               the team reward: mean over UAVs of the hybrid reward (dimensionless)
termination          never; ``truncated`` after the mission's N-th slot
info                 SwarmEnv's ``info`` (per-UAV arrays kept whole)
action masks         :meth:`action_masks`: ``(U * sum(nvec),)`` bool in sb3-contrib's flat
                     layout, so ``sb3_contrib.MaskablePPO("MultiInputPolicy", env)`` trains it
==================== ===================================================================

Masked-out sub-actions: a single-agent tool samples without masks (SB3's ``check_env``, plain
PPO), so this view resolves them by default (``invalid_action="resolve"``: the allowed value
nearest to the one asked, counted in ``info["overrides"]["invalid"]``); pass
``invalid_action="raise"`` to refuse them as :class:`SwarmEnv` does by default.

Keyword arguments of ``gymnasium.make``: ``profile`` (default ``quick``), ``overrides``
(``--set`` style ``KEY=VALUE`` strings), or ``config`` (a :class:`~sagin.config.Config`), and
any :class:`~sagin.env.options.EnvOptions` field (``csi`` defaults to ``perfect`` here, so that
nothing needs a channel knowledge map to be built first).

Version history: v0 (this), first release.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces
from numpy.typing import NDArray

from sagin import ENV_ID
from sagin.config import Config, load_config
from sagin.env.actions import InvalidActionError
from sagin.env.options import EnvOptions
from sagin.env.swarm import SwarmEnv

__all__ = ["ENV_ID", "SwarmGymEnv"]


class SwarmGymEnv(gymnasium.Env[dict[str, NDArray[np.float32]], NDArray[np.int64]]):
    """The swarm as one agent (see the module docstring for spaces, reward and arguments)."""

    # The ignore: gymnasium annotates Env.metadata, a class attribute, as an instance one.
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}  # type: ignore[misc]

    def __init__(
        self,
        profile: str = "quick",
        overrides: Sequence[str] = (),
        config: Config | None = None,
        render_mode: str | None = None,
        **options: Any,
    ) -> None:
        if render_mode is not None:
            raise ValueError(f"render_mode: only None is supported, got {render_mode!r}")
        cfg = config if config is not None else load_config(profile, overrides=list(overrides))
        options = {"csi": "perfect", "invalid_action": "resolve", **options}
        self.swarm = SwarmEnv(cfg, EnvOptions(**options))
        u, nvec = self.swarm.num_agents, self.swarm.layout.nvec
        self._shape = (u, len(nvec))
        # Spaces, built once and returned as the same objects.
        # Through Any: gymnasium's stubs type a MultiDiscrete's elements and a Dict space's
        # differently from version to version (1.2: integer / dict of Spaces, 1.4 ...); both
        # are right at run time (int64 arrays; dicts of arrays).
        action_space: Any = spaces.MultiDiscrete(np.tile(nvec, u))
        self.action_space = action_space
        local_shape = self.swarm.observation_space["local"].shape
        global_shape = self.swarm.observation_space["global"].shape
        assert local_shape is not None and global_shape is not None  # Boxes always have one
        d_local, d_global = local_shape[0], global_shape[0]
        observation_space: Any = spaces.Dict(
            {
                "local": spaces.Box(-np.inf, np.inf, (u * d_local,), np.float32),
                "global": spaces.Box(-np.inf, np.inf, (d_global,), np.float32),
            }
        )
        self.observation_space = observation_space

    @staticmethod
    def _flat(obs: dict[str, NDArray[np.float32]]) -> dict[str, NDArray[np.float32]]:
        return {"local": obs["local"].reshape(-1), "global": obs["global"][0]}

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[np.float32]], dict[str, Any]]:
        super().reset(seed=seed)
        obs, info = self.swarm.reset(seed=seed, options=options)
        return self._flat(obs), info

    def step(
        self, action: NDArray[np.int64]
    ) -> tuple[dict[str, NDArray[np.float32]], float, bool, bool, dict[str, Any]]:
        # No cast here: SwarmEnv's check refuses fractions, bools and strings before casting
        # (an int64 cast would truncate 2.5 to 2 and take True as 1).
        try:
            a = np.asarray(action)
        except (TypeError, ValueError) as exc:
            raise InvalidActionError(f"actions are not an array: {exc}") from None
        size = self._shape[0] * self._shape[1]
        if a.shape != (size,):
            raise InvalidActionError(f"actions must have shape ({size},), got {a.shape}")
        acting = self.swarm.active  # a changing swarm's team: the UAVs in the air
        obs, rewards, terminated, truncated, info = self.swarm.step(a.reshape(self._shape))
        return self._flat(obs), float(np.mean(rewards[acting])), terminated, truncated, info

    def action_masks(self) -> NDArray[np.bool_]:
        """``(U * sum(nvec),)`` bool: every UAV's masks, UAV-major (sb3-contrib's layout)."""
        return self.swarm.action_masks().reshape(-1)

    def close(self) -> None:
        self.swarm.close()
