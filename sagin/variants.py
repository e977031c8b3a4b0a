"""The learned variants of the paper (Sec. V-B, V-D) as (algorithm, environment options).

=====================  =========  =====================================================
name                   algorithm  environment
=====================  =========  =====================================================
mappo-rbhr-ckm         MAPPO      CKM source, rigid-body shifts, hybrid reward (proposed)
mappo-rbhr-ckm-bc      MAPPO      as proposed, with look-ahead features, warm-started by
                                  behaviour cloning of Greedy-CKM (a separate arm); beta = 0.5
mappo-rbhr-csi         MAPPO      perfect CSI, otherwise as proposed
ippo-csi               IPPO       perfect CSI, per-antenna ("full") MA actor, hybrid reward
mappo-hr-csi           MAPPO      per-antenna MA actions (no rigid-body shifts)
mappo-rb-csi           MAPPO      individual reward only (beta = 1)
mappo-rbhr-csi-notra   MAPPO      straight-line trajectories
mappo-rbhr-csi-noma    MAPPO      fixed MA positions
mappo-rbhr-csi-nolink  MAPPO      every UAV requests the GBS (capacity enforced)
maddpg-csi             MADDPG     perfect CSI, per-antenna ("full") MA actor, hybrid reward
=====================  =========  =====================================================

``beta`` is taken from ``train.reward_beta`` except where the variant fixes it (RB); the
other configuration options (:data:`sagin.env.options.CONFIG_OPTIONS`) from ``train.*`` except
where the variant turns a feature on itself (the look-ahead of ``mappo-rbhr-ckm-bc``).
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

from sagin.config import Config, ConfigError
from sagin.env.options import CONFIG_OPTIONS, EnvOptions

__all__ = ["VARIANTS", "Variant", "get_variant", "register_variant"]


class Variant(NamedTuple):
    """One learned method of the paper."""

    name: str
    algorithm: str
    """``mappo``, ``ippo``, ``maddpg`` (classes in :mod:`policies`) or an algorithm registered
    with :func:`policies.factory.register_algorithm`."""
    options: EnvOptions
    fixed_beta: float | None = None
    """A reward weight the variant imposes (RB: individual only)."""
    warm_start: str | None = None
    """``greedy``: behaviour-clone :class:`sagin.baselines.greedy.GreedyPolicy` before PPO
    (:mod:`policies.imitation`); None trains from scratch."""

    def env_options(self, config: Config, **overrides: object) -> EnvOptions:
        """The environment options for ``config``: the variant's own, and each of the
        configuration's options (:data:`~sagin.env.options.CONFIG_OPTIONS`) from ``config``
        unless the variant fixes it, then ``overrides``."""
        chosen = {name: self._config_option(config, name) for name in CONFIG_OPTIONS}
        return dataclasses.replace(self.options, **chosen, **overrides)  # type: ignore[arg-type]

    def _config_option(self, config: Config, name: str) -> object:
        """The value of option ``name`` for ``config``: ``fixed_beta`` for ``reward_beta``
        where set; else the variant's own value where it differs from the default (a
        boolean feature the variant turns on); else ``train.<name>`` (for MADDPG's
        ``rank_feature``, ``maddpg.rank_feature`` where it is set)."""
        if name == "reward_beta":
            return self.fixed_beta if self.fixed_beta is not None else config.train.reward_beta
        own = getattr(self.options, name)
        if own != getattr(_DEFAULTS, name):
            return own
        if name == "rank_feature" and self.algorithm == "maddpg":
            if config.maddpg.rank_feature is not None:
                return config.maddpg.rank_feature
        return getattr(config.train, name)


_DEFAULTS = EnvOptions()
_CSI = EnvOptions(csi="perfect")
VARIANTS: dict[str, Variant] = {
    v.name: v
    for v in (
        Variant("mappo-rbhr-ckm", "mappo", EnvOptions(csi="ckm")),
        Variant(
            "mappo-rbhr-ckm-bc",
            "mappo",
            EnvOptions(csi="ckm", lookahead=True),
            # PPO fine-tuning at the paper's hybrid reward: at beta = 0 it drifted from the
            # teacher (MODEL.md).
            fixed_beta=0.5,
            warm_start="greedy",
        ),
        Variant("mappo-rbhr-csi", "mappo", _CSI),
        Variant("ippo-csi", "ippo", EnvOptions(csi="perfect", ma_mode="antenna")),
        Variant("mappo-hr-csi", "mappo", EnvOptions(csi="perfect", ma_mode="antenna")),
        Variant("mappo-rb-csi", "mappo", _CSI, fixed_beta=1.0),
        Variant("mappo-rbhr-csi-notra", "mappo", EnvOptions(csi="perfect", trajectory="straight")),
        Variant("mappo-rbhr-csi-noma", "mappo", EnvOptions(csi="perfect", ma="fixed")),
        Variant("mappo-rbhr-csi-nolink", "mappo", EnvOptions(csi="perfect", link="gbs")),
        Variant("maddpg-csi", "maddpg", EnvOptions(csi="perfect", ma_mode="antenna")),
    )
}


def register_variant(variant: Variant) -> None:
    """Add a variant (``train.py --algo NAME``, ``sagin.evaluate``, experiment arms).

    :raises ValueError: the name is taken.
    """
    if variant.name in VARIANTS:
        raise ValueError(f"variant {variant.name!r} is already registered")
    VARIANTS[variant.name] = variant


def get_variant(name: str) -> Variant:
    """The variant called ``name``; a clear error lists the valid names."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ConfigError(f"--algo {name!r}: unknown (choose from {', '.join(VARIANTS)})") from None
