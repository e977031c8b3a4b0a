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


def test_a_validation_evaluation_below_the_best_before_it_is_a_dip():
    from sagin.experiments.stability import validation_drops

    at = np.arange(300, 3001, 300)
    rising = np.linspace(60_000.0, 72_000.0, at.size)
    v = validation_drops(at, rising)
    assert not v.dipped and v.max_drop == 0.0 and v.first_dip_mission is None
    # a 4 % fall is under the threshold; an 11.5 % one (68.4 k -> 60.5 k) is a dip
    shallow = rising.copy()
    shallow[5] = rising[4] * 0.96
    assert not validation_drops(at, shallow).dipped
    deep = rising.copy()
    deep[3] = 68_400.0
    deep[4] = 60_500.0
    v = validation_drops(at, deep)
    assert v.dipped and v.dips >= 1 and v.first_dip_mission == 1500
    assert v.max_drop == pytest.approx(1 - 60_500 / max(68_400.0, rising[:4].max()), rel=1e-9)
    with pytest.raises(ValueError, match="one mission per evaluation"):
        validation_drops(at[:3], rising)


def test_stability_rows_read_the_validation_curve_of_training_csv(tmp_path):
    from types import SimpleNamespace

    from sagin.experiments.stability import stability_rows, write_stability

    n = 3000
    train = np.full(n, 70_000.0)
    val = np.full(n, np.nan)
    val[299::300] = 70_000.0
    val[1199] = 60_000.0  # one evaluation 14 % below the peak
    spec = SimpleNamespace(kind="learned", label="mappo-rbhr-ckm", seed=0)
    rec = SimpleNamespace(
        spec=spec,
        training={"episode": np.arange(1.0, n + 1), "train_see_bpj": train, "eval_see_bpj": val},
        see_bpj=np.array([72_000.0]),
        see_final_bpj=np.array([71_280.0]),
    )
    (row,) = stability_rows([rec])
    assert not row["collapsed"]  # the training curve is flat: a CKM arm's map estimate
    assert row["val_dips"] == 1 and row["val_first_dip_mission"] == 1200
    assert row["val_max_drop_pct"] == pytest.approx(100 / 7, rel=1e-6)
    assert row["final_vs_selected_gap_pct"] == pytest.approx(1.0)
    _, md = write_stability([row], tmp_path)
    text = md.read_text()
    assert "| 1 of 1 | 14.3 | 1.00 | 1.00 |" in text
    assert "14.3 (1200)" in text


def test_each_seed_is_divided_by_the_reference_arms_mean_and_the_lines_say_so():
    from types import SimpleNamespace

    from sagin.experiments.aggregate import _seed_ratio_lines, seed_ratios

    first = np.array([[110.0, 130.0], [90.0, 100.0]])
    ref = np.array([[100.0, 100.0], [100.0, 100.0], [100.0, 100.0]])
    np.testing.assert_allclose(seed_ratios(first, ref), [1.2, 0.95])
    with pytest.raises(ValueError, match="same missions"):
        seed_ratios(first, ref[:, :1])

    def rec(label, seed, see):
        return SimpleNamespace(spec=SimpleNamespace(label=label, seed=seed), see_bpj=see)

    specs = [SimpleNamespace(label="mappo-rbhr-ckm"), SimpleNamespace(label="ao-joint-csi")]
    records = [rec("mappo-rbhr-ckm", s, first[i]) for i, s in enumerate((3, 7))]
    records += [rec("ao-joint-csi", s, ref[s]) for s in range(3)]
    exp = SimpleNamespace(reference="ao-joint-csi")
    (blank, line) = _seed_ratio_lines(exp, specs, records)
    assert blank == ""
    assert "s3: 1.200, s7: 0.950 (lowest 0.950, 1 of 2 at 1.0 or above)" in line
    assert "over its 3 seeds" in line
    assert _seed_ratio_lines(SimpleNamespace(reference=None), specs, records) == []


def test_a_curve_logged_once_per_two_missions_is_measured_in_missions():
    # SB3 logs once per rollout: with two missions per update every second mission is a point
    full = _curve(1000, 0.15)
    every = training_drops(full)
    half = training_drops(full[1::2], WINDOW, missions_per_point=2)
    assert half.collapsed
    assert abs(half.longest_missions - every.longest_missions) <= 2 * 4
    assert half.max_drawdown == pytest.approx(every.max_drawdown, abs=0.01)
    with pytest.raises(ValueError, match="missions_per_point"):
        training_drops(full, WINDOW, missions_per_point=0)


def test_stability_rows_count_missions_from_the_episode_column():
    from types import SimpleNamespace

    from sagin.experiments.stability import stability_rows

    see = _curve(600, 0.15)[1::2]  # 1500 points, one per two missions
    spec = SimpleNamespace(kind="learned", label="mappo-rbhr-ckm", seed=0)
    rec = SimpleNamespace(
        spec=spec,
        training={"episode": np.arange(2.0, 3001.0, 2.0), "train_see_bpj": see},
        see_bpj=None,
        see_final_bpj=None,
    )
    (row,) = stability_rows([rec])
    assert row["missions"] == 3000 and row["collapsed"]
    assert abs(row["longest_drop_missions"] - 600) < WINDOW
