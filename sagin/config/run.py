"""The configuration of a whole run, :class:`Config`: the scenario and the settings of the
channel knowledge map, of training and of the baselines, one section each."""

from __future__ import annotations

from dataclasses import dataclass, field

from sagin.config.learning import AOConfig, CKMConfig, MADDPGConfig, TrainConfig
from sagin.config.scenario import ScenarioConfig
from sagin.config.validation import _require


@dataclass(frozen=True)
class Config:
    """A whole run: the scenario, its channel knowledge map, training and baseline settings."""

    scenario: ScenarioConfig = field(default_factory=ScenarioConfig)
    ckm: CKMConfig = field(default_factory=CKMConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    ao: AOConfig = field(default_factory=AOConfig)
    maddpg: MADDPGConfig = field(default_factory=MADDPGConfig)

    def __post_init__(self) -> None:
        # The checks that need two sections (each section checks its own keys).
        _require(
            not (self.ckm.perfect and self.scenario.world_change.remap),
            "ckm.perfect",
            "a map without error reads the true channel and builds no map, so "
            "scenario.world_change.remap has nothing to measure again: drop one of them",
        )
