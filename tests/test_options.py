"""EnvOptions (sagin.env.options): the configuration's options are defined once, in
TrainConfig, and a variant's options resolve from a configuration as they always did."""

from __future__ import annotations

import dataclasses
import typing

import pytest

from sagin.config import ConfigError, TrainConfig, load_config
from sagin.env.options import CONFIG_OPTIONS, EnvOptions
from sagin.variants import VARIANTS


def test_the_configuration_options_are_the_six_train_keys():
    assert CONFIG_OPTIONS == (
        "reward_beta",
        "credit",
        "lookahead",
        "eve_feature",
        "rank_feature",
        "reward_position",
    )


@pytest.mark.parametrize("name", CONFIG_OPTIONS)
def test_each_configuration_option_has_train_config_type_and_default(name):
    env_fields = {f.name: f for f in dataclasses.fields(EnvOptions)}
    train_fields = {f.name: f for f in dataclasses.fields(TrainConfig)}
    assert env_fields[name].metadata["config_key"] == f"train.{name}"
    assert env_fields[name].default == train_fields[name].default
    env_hints = typing.get_type_hints(EnvOptions)
    assert env_hints[name] == typing.get_type_hints(TrainConfig)[name]


def test_configuration_options_are_checked_by_the_configuration():
    with pytest.raises(ConfigError, match=r"EnvOptions: train\.reward_beta: must be in \[0, 1\]"):
        EnvOptions(reward_beta=1.5)


@pytest.mark.parametrize("profile", ["paper", "quick"])
@pytest.mark.parametrize("name", list(VARIANTS))
def test_variant_options_resolve_from_the_configuration(profile, name):
    """The rule of Variant.env_options, spelled out per option."""
    cfg = load_config(profile)
    v = VARIANTS[name]
    got = v.env_options(cfg, true_metrics=False)
    rank = cfg.train.rank_feature
    if v.algorithm == "maddpg" and cfg.maddpg.rank_feature is not None:
        rank = cfg.maddpg.rank_feature
    want = dataclasses.replace(
        v.options,
        reward_beta=v.fixed_beta if v.fixed_beta is not None else cfg.train.reward_beta,
        credit=cfg.train.credit,
        lookahead=v.options.lookahead or cfg.train.lookahead,
        eve_feature=v.options.eve_feature or cfg.train.eve_feature,
        rank_feature=v.options.rank_feature or rank,
        reward_position=cfg.train.reward_position,
        true_metrics=False,
    )
    assert got == want


def test_a_variant_that_names_its_own_reward_keeps_it():
    from sagin.config import REWARDS
    from sagin.env.reward import hybrid_reward, register_reward
    from sagin.variants import Variant

    register_reward("mine", hybrid_reward)
    try:
        v = Variant("custom", "mappo", EnvOptions(csi="perfect", credit="mine"))
        cfg = load_config("quick", overrides=["train.credit=difference"])
        assert v.env_options(cfg).credit == "mine"
        assert VARIANTS["mappo-rbhr-csi"].env_options(cfg).credit == "difference"
    finally:
        REWARDS.unregister("mine")


def test_an_unknown_reward_is_refused_by_the_options():
    with pytest.raises(ConfigError, match=r"EnvOptions: train\.credit: unknown reward 'nope'"):
        EnvOptions(credit="nope")
