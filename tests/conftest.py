"""Shared, seeded fixtures of the physics tests.

The paper scenario is built once per session (it propagates the satellites); tests that need
a modified world use :func:`dataclasses.replace` on it or build their own from overrides.
Hypothesis settings are set per test (``derandomize=True``), not as a global profile, so that
other test modules keep their own.
"""

from __future__ import annotations

import numpy as np
import pytest

from sagin.config import Config, load_config
from sagin.phy.scenario import Scenario, build_scenario


@pytest.fixture(scope="session")
def paper_cfg() -> Config:
    """The paper's profile (Tables I-III)."""
    return load_config("paper")


@pytest.fixture(scope="session")
def scenario(paper_cfg: Config) -> Scenario:
    """The paper scenario's static world, built once."""
    return build_scenario(paper_cfg.scenario)


@pytest.fixture(scope="session")
def scenario_l1() -> Scenario:
    """The paper scenario with a single (direct) A2G path, L = 1."""
    return build_scenario(load_config("paper", overrides=["scenario.channel.num_paths=1"]).scenario)


@pytest.fixture
def rng() -> np.random.Generator:
    """A freshly seeded generator per test (tests are independent of their order)."""
    return np.random.default_rng(20260320)
