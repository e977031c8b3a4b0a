"""sagin.stats: Student-t intervals and the robust summaries, against closed forms and scipy."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from sagin.stats import (
    hierarchical_bootstrap_ci,
    iqm,
    iqm_ratio,
    mean_ci95,
    probability_of_improvement,
    stratified_bootstrap_ci,
)


def test_mean_ci95_is_the_student_t_interval():
    x = np.array([1.0, 2.0, 4.0, 7.0])
    m, h = mean_ci95(x)
    assert m == pytest.approx(3.5)
    assert h == pytest.approx(stats.t.ppf(0.975, 3) * x.std(ddof=1) / 2.0)
    assert mean_ci95([5.0]) == (5.0, 0.0)


def test_iqm_drops_a_quarter_from_each_end():
    assert iqm(np.arange(1.0, 9.0)) == pytest.approx(4.5)  # mean of 3, 4, 5, 6
    # an outlier moves the mean, not the IQM
    x = np.array([10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 10.0, 1e6])
    assert iqm(x) == pytest.approx(10.0)
    np.testing.assert_allclose(iqm(np.arange(8.0).reshape(1, 8), axis=1), [3.5])


def test_bootstrap_interval_brackets_the_estimate_and_narrows_with_seeds():
    rng = np.random.default_rng(1)
    few = rng.normal(100.0, 5.0, (3, 10))
    many = rng.normal(100.0, 5.0, (30, 10))
    for stat, point in (("mean", np.mean), ("iqm", iqm)):
        ci = stratified_bootstrap_ci(few, stat)
        assert ci.low <= ci.estimate <= ci.high
        assert ci.estimate == pytest.approx(float(point(few)))
        wide = ci.high - ci.low
        narrow = stratified_bootstrap_ci(many, stat)
        assert narrow.high - narrow.low < wide


def test_bootstrap_with_nothing_to_resample_has_zero_width():
    one_seed = np.array([[1.0, 2.0, 3.0]])
    assert stratified_bootstrap_ci(one_seed, "mean") == (2.0, 2.0, 2.0)
    same = np.tile([[4.0, 5.0]], (4, 1))  # every seed scores alike on each mission
    ci = stratified_bootstrap_ci(same, "mean")
    assert ci.low == pytest.approx(4.5) and ci.high == pytest.approx(4.5)


def test_bootstrap_refuses_bad_input():
    with pytest.raises(ValueError, match="matrix"):
        stratified_bootstrap_ci(np.ones(4))
    with pytest.raises(ValueError, match="non-finite"):
        stratified_bootstrap_ci(np.array([[1.0, math.nan]]))
    with pytest.raises(ValueError, match="statistic"):
        stratified_bootstrap_ci(np.ones((2, 2)), "median")


def test_probability_of_improvement_is_mann_whitney_per_mission():
    rng = np.random.default_rng(2)
    x = rng.normal(1.0, 1.0, (4, 6))
    y = rng.normal(0.0, 1.0, (5, 6))
    per_mission = [
        stats.mannwhitneyu(x[:, k], y[:, k]).statistic / (4 * 5) for k in range(x.shape[1])
    ]
    poi = probability_of_improvement(x, y)
    assert poi.estimate == pytest.approx(np.mean(per_mission))
    assert poi.low <= poi.estimate <= poi.high


def test_probability_of_improvement_limits():
    lo, hi = np.zeros((3, 2)), np.ones((3, 2))
    assert probability_of_improvement(hi, lo) == (1.0, 1.0, 1.0)
    assert probability_of_improvement(lo, hi) == (0.0, 0.0, 0.0)
    assert probability_of_improvement(hi, hi).estimate == 0.5  # ties count half
    with pytest.raises(ValueError, match="same missions"):
        probability_of_improvement(np.ones((2, 3)), np.ones((2, 4)))


def test_hierarchical_bootstrap_keeps_the_seed_to_seed_spread():
    """Missions of one seed share its policy: a per-seed offset must widen the interval (the
    per-column stratified bootstrap averages it away)."""
    rng = np.random.default_rng(3)
    offsets = np.array([-5.0, 0.0, 5.0])[:, None]
    scores = 100.0 + offsets + rng.normal(0.0, 0.5, (3, 20))
    h = hierarchical_bootstrap_ci(scores, "mean")
    st = stratified_bootstrap_ci(scores, "mean")
    assert h.low <= h.estimate <= h.high and h.estimate == pytest.approx(scores.mean())
    assert (h.high - h.low) > 3 * (st.high - st.low)
    # one seed: only the missions are resampled
    one = hierarchical_bootstrap_ci(scores[:1], "iqm")
    assert one.low < one.high
    flat = hierarchical_bootstrap_ci(np.full((2, 5), 7.0), "iqm")
    assert flat == (7.0, 7.0, 7.0)


def test_iqm_ratio_is_the_ratio_of_the_iqms_with_a_bracketing_interval():
    rng = np.random.default_rng(3)
    y = 100.0 + rng.normal(0, 2, (5, 10))
    x = 1.1 * y[::-1] + rng.normal(0, 1, (5, 10))
    r = iqm_ratio(x, y)
    assert r.estimate == pytest.approx(float(iqm(x)) / float(iqm(y)))
    assert r.low < r.estimate < r.high and r.low < 1.1 < r.high
    same = iqm_ratio(np.full((3, 4), 2.0), np.full((2, 4), 1.0))
    assert same == (2.0, 2.0, 2.0)  # nothing varies: a zero-width interval
    with pytest.raises(ValueError, match="same missions"):
        iqm_ratio(x, y[:, :3])
