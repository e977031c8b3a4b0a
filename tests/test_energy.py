"""Propulsion power (Zeng, Xu and Zhang 2019) and secrecy energy efficiency (problem P1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sagin.config import PropulsionConfig
from sagin.phy import energy

HYP = settings(derandomize=True, deadline=None, max_examples=60)

# Table II of the paper (= Zeng et al. 2019, Table I).
P0, P1, U_TIP, V0, D0, RHO, S, A = 79.86, 88.63, 120.0, 4.03, 0.6, 1.225, 0.05, 0.503


def _zeng_power_w(v: float) -> float:
    """Zeng (2019) eq. (12), written out here with Table II's numbers."""
    blade = P0 * (1 + 3 * v**2 / U_TIP**2)
    induced = P1 * math.sqrt(math.sqrt(1 + v**4 / (4 * V0**4)) - v**2 / (2 * V0**2))
    parasite = 0.5 * D0 * RHO * S * A * v**3
    return blade + induced + parasite


@pytest.fixture(scope="module")
def prop(paper_cfg) -> PropulsionConfig:
    return paper_cfg.scenario.uav.propulsion


def test_table_ii_parameters(prop):
    assert (prop.blade_profile_power_w, prop.induced_power_w) == (P0, P1)
    assert (prop.tip_speed_mps, prop.induced_velocity_mps) == (U_TIP, V0)
    assert (prop.fuselage_drag_ratio, prop.air_density_kgpm3) == (D0, RHO)
    assert (prop.rotor_solidity, prop.rotor_disk_area_m2) == (S, A)


def test_hover_power(prop):
    """P(0) = P0 + P1 = 168.49 W."""
    np.testing.assert_allclose(energy.propulsion_power_w(0.0, prop), 168.49, rtol=1e-12)


def test_power_at_20_mps(prop):
    """P(20 m/s): blade 86.515 W + induced 17.86 W + parasite 73.94 W = 178.30 W."""
    got = float(energy.propulsion_power_w(20.0, prop))
    np.testing.assert_allclose(got, _zeng_power_w(20.0), rtol=1e-12)
    np.testing.assert_allclose(got, 178.30, atol=0.01)


@pytest.mark.parametrize("v", [1.0, 5.0, 10.0, 15.0, 30.0])
def test_power_matches_closed_form(prop, v):
    np.testing.assert_allclose(energy.propulsion_power_w(v, prop), _zeng_power_w(v), rtol=1e-12)


def test_power_is_u_shaped(prop):
    """Induced power falls with speed, parasite rises: a minimum strictly between 0 and 20 m/s
    (about 126 W near 10.2 m/s for these parameters, cf. Zeng 2019 Fig. 3)."""
    v = np.linspace(0.0, 40.0, 4001)
    p = energy.propulsion_power_w(v, prop)
    assert p.shape == v.shape
    i = int(np.argmin(p))
    assert 0.0 < v[i] < 20.0
    assert energy.propulsion_power_w(10.0, prop) < energy.propulsion_power_w(0.0, prop)
    np.testing.assert_allclose(v[i], 10.2, atol=0.3)
    np.testing.assert_allclose(p[i], 126.0, atol=0.5)
    assert np.all(np.diff(p[: i + 1]) < 0) and np.all(np.diff(p[i + 1 :]) > 0)


@given(v=st.floats(0.0, 60.0))
@HYP
def test_power_positive_and_bounded_below_by_blade_and_parasite(prop, v):
    p = float(energy.propulsion_power_w(v, prop))
    blade_plus_parasite = P0 * (1 + 3 * v**2 / U_TIP**2) + 0.5 * D0 * RHO * S * A * v**3
    assert blade_plus_parasite <= p <= blade_plus_parasite + P1 + 1e-9


@pytest.mark.parametrize("bad", [-1e-9, -20.0, math.nan, math.inf])
def test_invalid_speed_raises(prop, bad):
    with pytest.raises(ValueError, match="speed"):
        energy.propulsion_power_w(bad, prop)
    with pytest.raises(ValueError):
        energy.propulsion_power_w(np.array([10.0, bad]), prop)


def test_secrecy_energy_efficiency_units():
    """eta = B R / P: 2 bit/s/Hz x 1 MHz / 200 W = 1e4 bit/J."""
    np.testing.assert_allclose(energy.secrecy_energy_efficiency(2.0, 1e6, 200.0), 1e4, rtol=1e-15)
    rates, powers = np.array([0.0, 1.0, 3.5]), np.array([100.0, 50.0, 175.0])
    got = energy.secrecy_energy_efficiency(rates, 1e6, powers)
    np.testing.assert_allclose(got, [0.0, 2e4, 2e4], rtol=1e-15)


def test_swarm_see_is_ratio_of_sums_not_mean_of_ratios():
    """P1's objective: sum of bits / sum of joules. Two UAVs, two slots of 0.5 s:
    bits = 1e6 * 0.5 * (2 + 0 + 4 + 1) = 3.5e6, joules = 0.5 * (100 + 200 + 100 + 300) = 350,
    so SEE = 1e4 bit/J; the mean of per-UAV-slot ratios would be (2e4 + 0 + 4e4 + 1e6/300) / 4."""
    rate = np.array([[2.0, 0.0], [4.0, 1.0]])
    power = np.array([[100.0, 200.0], [100.0, 300.0]])
    see = energy.swarm_secrecy_energy_efficiency(rate, power, 1e6, 0.5)
    assert isinstance(see, float)
    np.testing.assert_allclose(see, 1e4, rtol=1e-14)
    mean_of_ratios = float(np.mean(energy.secrecy_energy_efficiency(rate, 1e6, power)))
    assert abs(mean_of_ratios - see) > 1e3
    # The slot length cancels; a constant power broadcasts over (N, U).
    np.testing.assert_allclose(energy.swarm_secrecy_energy_efficiency(rate, power, 1e6, 3.0), see)
    np.testing.assert_allclose(
        energy.swarm_secrecy_energy_efficiency(rate, 178.3, 1e6, 1.0), 1e6 * 7.0 / (4 * 178.3)
    )
