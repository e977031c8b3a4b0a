"""Configuration: profiles load, overrides apply, and every invalid input names its key."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from sagin.config import (
    Config,
    ConfigError,
    ScenarioConfig,
    apply_overrides,
    from_dict,
    load_config,
    to_dict,
)
from sagin.config.loading import profile_dict

ROOT = Path(__file__).resolve().parents[1]


def test_paper_profile_has_the_papers_values():
    s = load_config("paper").scenario
    assert (s.uav.count, s.uav.altitude_m, s.uav.speed_mps) == (20, 100.0, 20.0)
    assert s.uav.bandwidth_hz == 1e6 and s.uav.min_separation_m == 3.0
    assert s.area.x_max_m - s.area.x_min_m == 500.0 and s.area.y_max_m - s.area.y_min_m == 500.0
    assert s.ma.num_antennas == 4 and s.ma.num_shifts == 9 and s.ma.grid_points_per_axis**2 == 49
    assert s.ma.min_spacing_wavelengths == 0.5 and s.ma.region_half_width_wavelengths == 4.0
    assert (s.channel.los_a, s.channel.los_b) == (9.61, 0.16)
    assert (s.channel.eta_los_db, s.channel.eta_nlos_db, s.channel.num_paths) == (1.0, 20.0, 3)
    assert s.mission.num_slots == 40 and s.channel.num_realizations == 100
    assert (s.gbs.carrier_hz, s.abs.carrier_hz, s.leo.carrier_hz) == (6.7e9, 4.7e9, 2.185e9)
    assert (s.gbs.tx_power_dbm, s.abs.tx_power_dbm, s.leo.tx_power_dbm) == (46.0, 46.0, 64.0)
    assert s.gbs.array_shape == (4, 4) and s.leo.array_shape == (8, 8)
    assert s.gbs.position_m[2] == 25.0 and s.abs.position_m[2] == 25.0
    assert s.leo.altitude_m == 550e3 and s.leo.count == 2
    assert s.gbs.capacity == s.abs.capacity == s.leo.capacity == 8
    assert s.gbs.tilt_deg < 0 < s.abs.tilt_deg  # downtilted GBS, uptilted ABS (Table I)
    t = load_config("paper").train
    assert t.actor_hidden == (128, 128) and t.critic_hidden == (256, 256, 256)
    assert (t.learning_rate, t.gamma, t.gae_lambda, t.clip_range) == (1e-4, 0.99, 0.95, 0.2)
    assert (t.n_epochs, t.batch_size, t.reward_beta) == (10, 256, 0.5)
    assert (t.vf_coef, t.ent_coef, t.clip_range_vf, t.target_kl) == (0.5, 0.01, 0.2, 0.015)
    assert (t.episodes, t.num_seeds) == (10000, 10)


def test_paper_yaml_equals_dataclass_defaults():
    """The embedded YAML and the dataclass defaults describe the same paper profile."""
    assert to_dict(load_config("paper")) == to_dict(Config())


def test_quick_profile_is_smaller():
    q, p = load_config("quick"), load_config("paper")
    assert q.scenario.uav.count < p.scenario.uav.count
    assert q.scenario.channel.num_realizations < p.scenario.channel.num_realizations
    assert q.train.episodes < p.train.episodes


def test_derived_profile_is_its_base_with_its_overrides():
    # swarm20-L10: swarm20 at the channel study's rich-multipath point, L = 10 paths
    rich = load_config("swarm20-L10")
    assert rich == load_config("swarm20", overrides=["scenario.channel.num_paths=10"])
    assert rich.scenario.channel.num_paths == 10
    assert load_config("swarm20").scenario.channel.num_paths == 3  # the paper's L stays
    assert profile_dict("swarm20-L10")["train"] == profile_dict("swarm20")["train"]
    # a --set comes after the derived profile's own overrides
    six = load_config("swarm20-L10", overrides=["scenario.channel.num_paths=6"])
    assert six.scenario.channel.num_paths == 6


def test_configs_are_frozen():
    cfg = load_config("paper")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.scenario.uav.count = 3  # type: ignore[misc]


def test_round_trip_through_yaml(tmp_path):
    cfg = load_config("quick", overrides=["scenario.uav.count=7"])
    path = tmp_path / "resolved.yaml"
    path.write_text(yaml.safe_dump(to_dict(cfg)))
    assert load_config("paper", config_file=path) == cfg


def test_file_then_overrides(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("scenario:\n  uav:\n    count: 6\n  gbs:\n    carrier_hz: 3.5e9\n")
    cfg = load_config("paper", config_file=path, overrides=["scenario.uav.count=4"])
    assert cfg.scenario.uav.count == 4  # the command line wins over the file
    assert cfg.scenario.gbs.carrier_hz == 3.5e9  # "3.5e9" is a float, not a string
    assert cfg.scenario.abs.carrier_hz == 4.7e9  # untouched keys keep the profile's value


@pytest.mark.parametrize(
    "override, key, reason",
    [
        ("scenario.uav.cont=5", "scenario.uav.cont", "unknown key"),
        ("scenario.bogus.x=1", "scenario.bogus", "unknown key"),
        ("train.lr=0.1", "train.lr", "unknown key"),
        ("scenario.uav.count=five", "scenario.uav.count", "expected an int"),
        ("scenario.uav.count=2.5", "scenario.uav.count", "expected an int"),
        ("scenario.uav.count=true", "scenario.uav.count", "expected an int"),
        ("scenario.gbs.carrier_hz=abc", "scenario.gbs.carrier_hz", "expected a number"),
        ("scenario.gbs.array_shape=[4]", "scenario.gbs.array_shape", "expected 2 values"),
        ("scenario.link.combining=zf", "scenario.link.combining", "must be one of"),
        (
            "scenario.uav.propulsion.induced_power_w=-5",
            "scenario.uav.propulsion.induced_power_w",
            "must be > 0",
        ),
        ("scenario.uav.propulsion.blade_profile_power_w=0", "blade_profile_power_w", "> 0"),
        ("scenario.uav.min_separation_m=-3", "scenario.uav.min_separation_m", "must be > 0"),
        ("scenario.uav.altitude_m=-100", "scenario.uav.altitude_m", "must be > 0"),
        ("scenario.uav.speed_mps=0", "scenario.uav.speed_mps", "must be > 0"),
        ("scenario.gbs.position_m=[0, 0, -5]", "scenario.gbs.position_m[2]", "height"),
        ("scenario.eve.position_m=[9000, 0, 1]", "scenario.eve.position_m", "inside"),
        ("scenario.gbs.capacity=0", "scenario.gbs.capacity", "must be >= 1"),
        ("scenario.leo.capacity=0", "scenario.leo.capacity", "must be >= 1"),
        ("scenario.abs.capacity=-2", "scenario.abs.capacity", "must be >= 1"),
        (
            "scenario.ma.region_half_width_wavelengths=0.2",
            "scenario.ma.region_half_width_wavelengths",
            "too small for 4 antennas",
        ),
        (
            "scenario.ma.nominal_spacing_wavelengths=0.3",
            "scenario.ma.nominal_spacing_wavelengths",
            "below the minimum",
        ),
        ("scenario.ma.grid_points_per_axis=1", "scenario.ma.grid_points_per_axis", ">= 2"),
        ("scenario.ma.num_shifts=8", "scenario.ma.num_shifts", "perfect square"),
        ("scenario.uav.count=200", "scenario.uav.count", "do not fit"),
        ("scenario.uav.count=0", "scenario.uav.count", "must be >= 1"),
        ("scenario.mission.num_slots=10", "scenario.mission.num_slots", "exceeds"),
        ("scenario.mission.epoch_utc=yesterday", "scenario.mission.epoch_utc", None),
        ("scenario.leo.pass_offsets_deg=[0]", "scenario.leo.pass_offsets_deg", "one entry"),
        ("scenario.channel.num_realizations=0", "scenario.channel.num_realizations", ">= 1"),
        ("train.gamma=1.5", "train.gamma", "must be in [0, 1]"),
        ("train.learning_rate=-1e-4", "train.learning_rate", "must be > 0"),
        ("train.batch_size=1", "train.batch_size", ">= 2"),
    ],
)
def test_invalid_input_names_key_and_reason(override, key, reason):
    with pytest.raises(ConfigError) as info:
        load_config("paper", overrides=[override])
    msg = str(info.value)
    assert key in msg, msg
    if reason is not None:
        assert reason in msg, msg


def test_grid_too_coarse_for_m_antennas():
    # 2x2 grid with pitch 8 lambda holds 4 points: fine for M = 4, not for M = 9.
    load_config("paper", overrides=["scenario.ma.grid_points_per_axis=2"])
    with pytest.raises(ConfigError, match="fewer than M = 9"):
        load_config(
            "paper",
            overrides=["scenario.ma.grid_points_per_axis=2", "scenario.ma.nominal_shape=[3, 3]"],
        )


def test_more_uavs_than_area_and_dmin_allow_boundary():
    # The 450 m start line holds floor(450 / d_min) + 1 UAVs.
    load_config("paper", overrides=["scenario.uav.count=151"])
    with pytest.raises(ConfigError, match="at most 151"):
        load_config("paper", overrides=["scenario.uav.count=152"])
    with pytest.raises(ConfigError, match="at most 46"):
        load_config(
            "paper", overrides=["scenario.uav.count=47", "scenario.uav.min_separation_m=10"]
        )


def test_non_finite_values_are_refused():
    with pytest.raises(ConfigError, match="finite"):
        load_config("paper", overrides=["scenario.gbs.tx_power_dbm=.inf"])
    with pytest.raises(ConfigError, match="finite"):
        load_config("paper", overrides=["scenario.area.x_max_m=.nan"])


def test_negative_dbm_is_a_legitimate_power():
    # dBm below zero is a power below 1 mW, not a negative power.
    assert load_config("paper", overrides=["scenario.gbs.tx_power_dbm=-10"]).scenario


def test_bad_files_and_overrides(tmp_path):
    with pytest.raises(ConfigError, match="no such file"):
        load_config("paper", config_file=tmp_path / "missing.yaml")
    bad = tmp_path / "bad.yaml"
    bad.write_text("scenario: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config("paper", config_file=bad)
    top = tmp_path / "list.yaml"
    top.write_text("- 1\n- 2\n")
    with pytest.raises(ConfigError, match="top level must be a mapping"):
        load_config("paper", config_file=top)
    with pytest.raises(ConfigError, match="expected key=value"):
        apply_overrides({}, ["scenario.uav.count"])
    with pytest.raises(ConfigError, match="unknown profile"):
        profile_dict("huge")
    with pytest.raises(ConfigError, match="expected a mapping"):
        from_dict(Config, {"scenario": 3})


def test_scenario_config_validates_on_construction():
    with pytest.raises(ConfigError, match=r"scenario\.uav\.count"):
        ScenarioConfig(uav=dataclasses.replace(ScenarioConfig().uav, count=0))


def test_train_py_reports_config_errors_cleanly():
    proc = subprocess.run(
        [sys.executable, str(ROOT / "train.py"), "--set", "scenario.gbs.capacity=0"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert "scenario.gbs.capacity" in proc.stderr and "Traceback" not in proc.stderr


def test_yaml_timestamps_stay_strings_and_duplicate_keys_are_refused(tmp_path):
    cfg = load_config("quick", overrides=["scenario.mission.epoch_utc=2026-03-20T04:00:00"])
    assert cfg.scenario.mission.epoch_utc == "2026-03-20T04:00:00"  # the documented form
    dup = tmp_path / "dup.yaml"
    dup.write_text("train:\n  episodes: 4\n  episodes: 8\n")
    with pytest.raises(ConfigError, match=r"duplicate key 'episodes' \(line 3"):
        load_config("quick", dup)
    bad = tmp_path / "bad.yaml"
    bad.write_bytes(b"\xff\xfe train: {}")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_config("quick", bad)


@pytest.mark.parametrize(
    "override, key",
    [
        ("scenario.seed=-1", "scenario.seed"),
        ("ckm.seed=-3", "ckm.seed"),
        ("ao.seed=-2", "ao.seed"),
        ("scenario.leo.tle_file=/no/such.tle", "scenario.leo.tle_file"),
    ],
)
def test_seeds_and_files_are_checked_when_the_configuration_loads(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config("quick", overrides=[override])


@pytest.mark.parametrize(
    "override, key",
    [
        ("scenario.gbs.tx_power_dbm=1e6", "scenario.gbs.tx_power_dbm"),
        ("scenario.leo.tx_power_dbm=-1e6", "scenario.leo.tx_power_dbm"),
        ("scenario.channel.eta_nlos_db=1e6", "scenario.channel.eta_nlos_db"),
        ("scenario.channel.noise_psd_dbm_hz=1e6", "scenario.channel.noise_psd_dbm_hz"),
        ("scenario.channel.rician_k_db=1e6", "scenario.channel.rician_k_db"),
        (
            "scenario.channel.scatterer_height_m=[5,.inf]",
            r"scenario.channel.scatterer_height_m\[1\]",
        ),
        ("scenario.uav.noise_figure_db=100", "scenario.uav.noise_figure_db"),
    ],
)
def test_physical_values_outside_the_model_range_are_refused(override, key):
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config("quick", overrides=[override])


@pytest.mark.parametrize(
    "override, key",
    [
        ("scenario.channel.num_realizations=100000000", "scenario.channel.num_realizations"),
        ("scenario.mission.num_slots=10000000", "scenario.mission.num_slots"),
    ],
)
def test_a_configuration_that_cannot_fit_in_memory_is_refused(override, key):
    from sagin.config.memory import check_memory

    with pytest.raises(ConfigError, match=rf"{key}: this configuration needs about .* GiB"):
        load_config("quick", overrides=[override])
    for profile in ("paper", "quick", "swarm20"):  # the shipped profiles fit 4 GiB
        check_memory(load_config(profile), available=4 * 2**30)
