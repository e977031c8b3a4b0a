"""Training stability: a drop that lasts is a collapse, noise and short dips are not."""

from __future__ import annotations

import numpy as np
import pytest

from sagin.experiments.stability import DROP, MIN_MISSIONS, WINDOW, training_drops


def _curve(drop_missions: int, depth: float, n: int = 3000) -> np.ndarray:
    rng = np.random.default_rng(0)
    see = 70_000.0 + rng.normal(0.0, 1_000.0, n)  # one fading draw's noise per mission
    see[1000 : 1000 + drop_missions] *= 1.0 - depth
    return see


def test_a_long_deep_drop_is_a_collapse_and_its_length_is_measured():
    d = training_drops(_curve(1000, 0.15))
    assert d.collapsed
    assert d.max_drawdown == pytest.approx(0.15, abs=0.01)
    # below 5 % from about a third of the window after the drop starts until as long after
    # it ends: the 1000 missions within a window's width
    assert abs(d.longest_missions - 1000) < WINDOW
    assert d.final_over_peak == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize(("missions", "depth"), [(100, 0.15), (1000, 0.03), (0, 0.0)])
def test_short_or_shallow_drops_and_noise_are_not_collapses(missions, depth):
    d = training_drops(_curve(missions, depth))
    assert not d.collapsed
    assert d.longest_missions <= MIN_MISSIONS


def test_a_curve_shorter_than_the_window_is_refused():
    with pytest.raises(ValueError, match="shorter than 150"):
        training_drops(np.ones(WINDOW - 1))
    assert DROP == 0.05
