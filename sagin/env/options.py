"""EnvOptions: what varies between the paper's method, its ablations and baselines.

Two kinds of option:

* the **variant's** (``csi``, ``ma_mode``, ``trajectory``, ``ma``, ``link``) and the caller's
  (``num_neighbors``, ``true_metrics``, ``invalid_action``), defined here;
* the **configuration's** reward and observation options (``reward_beta``, ``credit``,
  ``lookahead``, ``eve_feature``, ``rank_feature``, ``reward_position``), defined once, in
  :class:`sagin.config.TrainConfig` under the keys ``train.<name>``.

Why the configuration holds the authoritative definition: it is the lowest layer (the env
imports it, never the reverse), its YAML keys are what every committed run's ``config.yaml``
records, and it validates each value when a configuration is loaded, naming the key. An
:class:`EnvOptions` field of the second kind is declared by :func:`config_option`, which takes
its default from ``TrainConfig`` and records the key in the field's metadata; its range is
checked by ``TrainConfig``'s own checks; :data:`CONFIG_OPTIONS` lists those fields, and
:meth:`sagin.variants.Variant.env_options` fills them from a configuration by that list, so a
new option is a ``TrainConfig`` field and one ``config_option`` line here (``tests/test_options.py``
checks that the two agree in type and default).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from sagin.config import ConfigError, TrainConfig

__all__ = ["CONFIG_OPTIONS", "EnvOptions", "config_option"]

_TRAIN_DEFAULTS = TrainConfig()


def config_option(name: str) -> Any:
    """A dataclass field that is the configuration's ``train.<name>``: its default is
    ``TrainConfig``'s, and its metadata's ``config_key`` names the key it is filled from."""
    return dataclasses.field(
        default=getattr(_TRAIN_DEFAULTS, name), metadata={"config_key": f"train.{name}"}
    )


@dataclass(frozen=True)
class EnvOptions:
    """What varies between the paper's method, its ablations and baselines."""

    csi: Literal["ckm", "perfect"] = "ckm"
    """Source of observations and rewards: the CKM (+ ephemerides) or the true channel."""
    ma_mode: Literal["shift", "antenna"] = "shift"
    """Rigid-body shifts (RB) or per-antenna grid positions (HR ablation, "full" actors)."""
    trajectory: Literal["learned", "straight"] = "learned"
    """``straight`` (NoTra): every UAV flies towards its goal at the constant speed."""
    ma: Literal["learned", "fixed"] = "learned"
    """``fixed`` (NoMA): the MA array stays at its nominal position."""
    link: Literal["learned", "gbs"] = "learned"
    """``gbs`` (NoLink): every UAV requests the GBS; capacity holds, the overflow is unserved."""
    reward_beta: float = config_option("reward_beta")
    """Hybrid-reward weight beta: :attr:`sagin.config.TrainConfig.reward_beta`."""
    num_neighbors: int = 4
    """Neighbours in the local observation (nearest first, zero-padded)."""
    true_metrics: bool = True
    """Compute ``info`` metrics on the true channel every step (costs a second link-layer
    evaluation under the CKM; training may switch it off, evaluation must not)."""
    invalid_action: Literal["raise", "resolve"] = "raise"
    """A masked-out sub-action raises :class:`~sagin.env.actions.InvalidActionError`, or is
    replaced by the allowed one nearest to it (counted in ``info``)."""
    credit: str = config_option("credit")
    """The reward function by name (:data:`sagin.config.REWARDS`):
    :attr:`sagin.config.TrainConfig.credit`."""
    lookahead: bool = config_option("lookahead")
    """The look-ahead observation features: :attr:`sagin.config.TrainConfig.lookahead`."""
    eve_feature: bool = config_option("eve_feature")
    """The eavesdropper-aware observation feature: :attr:`sagin.config.TrainConfig.eve_feature`."""
    rank_feature: bool = config_option("rank_feature")
    """The swarm-rank observation feature: :attr:`sagin.config.TrainConfig.rank_feature`."""
    reward_position: Literal["next", "current"] = config_option("reward_position")
    """Where the reward scores a slot: :attr:`sagin.config.TrainConfig.reward_position`."""

    def __post_init__(self) -> None:
        if self.num_neighbors < 0:
            raise ConfigError(f"env.num_neighbors: must be >= 0, got {self.num_neighbors}")
        try:  # the configuration's options: the configuration's own checks
            dataclasses.replace(_TRAIN_DEFAULTS, **{k: getattr(self, k) for k in CONFIG_OPTIONS})
        except ConfigError as exc:
            raise ConfigError(f"EnvOptions: {exc}") from None


CONFIG_OPTIONS: tuple[str, ...] = tuple(
    f.name for f in dataclasses.fields(EnvOptions) if "config_key" in f.metadata
)
"""The :class:`EnvOptions` fields that are ``train.<name>`` of the configuration."""
