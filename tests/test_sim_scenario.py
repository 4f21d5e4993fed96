"""Scenario files, built-in scenarios, the random generator and the radar presets."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from activevital.common.errors import ConfigError
from activevital.common.messages import SPEED_OF_LIGHT_M_S
from activevital.sim.scenario import (
    RANDOM_RANGES,
    Scenario,
    builtin_scenarios,
    load_scenario,
    radar_preset,
    random_scenarios,
)

ISSUE_EXAMPLE = {
    "name": "seated-yaw30",
    "seed": 7,
    "duration_s": 75,
    "subject": {
        "chest_position_m": [1.0, 0.0, 1.05],
        "yaw_deg": 30,
        "pitch_deg": 0,
        "breathing": {"rate_bpm": 12, "depth_mm": 5.0, "rate_variability": 0.08},
        "heart": {"rate_bpm": 72, "displacement_mm": 0.3, "hrv_sdnn_ms": 40},
        "movements": [{"start_s": 40, "duration_s": 1.5, "amplitude_mm": 8}],
    },
    "radar": {"preset": "paper", "snr_db": 20},
    "arm": {"start_position_m": [0.0, 0.25, 0.95], "start_yaw_deg": 0},
    "noise": {"keypoint_px": 2.0, "depth_mm": 5.0},
}


def write(tmp_path, data) -> str:
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(data))
    return str(path)


def test_the_issue_example_loads_with_its_meaning(tmp_path):
    scenario = load_scenario(write(tmp_path, ISSUE_EXAMPLE))
    assert scenario.name == "seated-yaw30" and scenario.seed == 7
    assert scenario.subject.yaw_deg == 30 and scenario.subject.heart.hrv_sdnn_ms == 40
    assert scenario.subject.movements[0].amplitude_mm == 8
    assert scenario.arm.start_position_m == (0.0, 0.25, 0.95)


def test_builtins_exist_and_load():
    assert {"aligned", "unconstrained"} <= set(builtin_scenarios())
    aligned = load_scenario("aligned")
    assert aligned.subject.yaw_deg == 0 and aligned.subject.chest_position_m[0] == pytest.approx(1.0)
    unconstrained = load_scenario("unconstrained")
    assert abs(unconstrained.subject.yaw_deg) >= 30


def test_unknown_key_is_named(tmp_path):
    data = json.loads(json.dumps(ISSUE_EXAMPLE))
    data["subject"]["heart"]["rate"] = 70
    with pytest.raises(ConfigError, match=r"unknown key 'subject\.heart\.rate'"):
        load_scenario(write(tmp_path, data))


def test_bad_value_names_file_key_path_and_expectation(tmp_path):
    data = json.loads(json.dumps(ISSUE_EXAMPLE))
    data["subject"]["heart"]["rate_bpm"] = -5
    path = write(tmp_path, data)
    with pytest.raises(ConfigError) as error:
        load_scenario(path)
    message = str(error.value)
    assert (
        path in message and "subject.heart.rate_bpm" in message and "greater than or equal to 30" in message
    )


def test_missing_file_and_bad_json_are_config_errors(tmp_path):
    with pytest.raises(ConfigError, match="no such scenario file"):
        load_scenario(tmp_path / "absent.json")
    path = tmp_path / "broken.json"
    path.write_text("{ not json")
    with pytest.raises(ConfigError, match="line 1"):
        load_scenario(path)


def test_every_key_is_optional():
    scenario = Scenario.model_validate({})
    assert scenario.duration_s == 75.0 and scenario.radar.preset == "paper"


def test_random_scenarios_are_seeded_and_within_the_documented_ranges():
    first = random_scenarios(20, seed=4, duration_s=30.0)
    again = random_scenarios(20, seed=4, duration_s=30.0)
    assert [s.model_dump() for s in first] == [s.model_dump() for s in again]
    assert [s.model_dump() for s in random_scenarios(20, seed=5)] != [s.model_dump() for s in first]
    for scenario in first:
        subject = scenario.subject
        assert scenario.duration_s == 30.0
        for key, (low, high) in RANDOM_RANGES.items():
            section, _, name = key.rpartition(".")
            owner = getattr(subject, section) if section in ("breathing", "heart") else subject
            if section == "chest_position_m":
                continue
            value = getattr(owner, name)
            if key == "heart.hrv_sdnn_ms":
                value *= subject.heart.rate_bpm / 70.0
            assert low <= value <= high, key
        assert 8.0 <= subject.breathing.rate_bpm <= 20.0
        assert subject.random_movements_per_min >= 0.5
        assert 50.0 <= subject.heart.rate_bpm <= 110.0
        assert abs(subject.yaw_deg) <= 45.0
        assert abs(subject.chest_position_m[1]) <= 0.3
    assert len({s.seed for s in first}) == 20


def test_breath_to_breath_variability_is_drawn_from_tobin_1988_on_a_stream_of_its_own():
    subjects = [s.subject.breathing for s in random_scenarios(200, seed=12)]
    rate_cv = np.array([b.rate_variability for b in subjects])
    depth_cv = np.array([b.depth_variability for b in subjects])
    inhale_cv = np.array([b.inhale_fraction_sd / b.inhale_fraction for b in subjects])
    # Tobin et al. 1988, means +- one SD over 65 subjects: rate 20.8 +- 11.5 %, tidal volume
    # 33 +- 14.9 %, Ti/Ttot 17.9 +- 6.5 %
    for values, (low, high) in (
        (rate_cv, (0.093, 0.323)),
        (depth_cv, (0.181, 0.479)),
        (inhale_cv, (0.114, 0.244)),
    ):
        assert values.min() >= low and values.max() <= high
        assert np.median(values) == pytest.approx(0.5 * (low + high), abs=0.1 * (high - low))
    assert np.corrcoef(rate_cv, depth_cv)[0, 1] == pytest.approx(0.0, abs=0.2)  # drawn independently
    # The variability's own stream: the main stream gives each subject exactly its other draws (13
    # uniforms, the breathing rate's normal, its scenario seed), so the second subject's first draw is
    # what the main stream alone puts there; drawn from the main stream, it would move
    main = np.random.default_rng([12, 0x5CE7])
    main.uniform(size=4)  # chest x, y, z and yaw
    main.normal()  # breathing rate
    main.uniform(size=7 + 5 + 3)  # breathing, heart, sway and movements
    main.integers(0, 2**31)  # the first subject's scenario seed
    chest_x_low, chest_x_high = RANDOM_RANGES["chest_position_m.x"]
    second = random_scenarios(2, seed=12)[1].subject.chest_position_m[0]
    assert second == pytest.approx(chest_x_low + (chest_x_high - chest_x_low) * main.uniform())


def test_breathing_rate_priors_of_the_paper_set_and_the_fast_stress_set():
    paper = np.array([s.subject.breathing.rate_bpm for s in random_scenarios(400, seed=11)])
    assert paper.min() >= 8.0 and paper.max() <= 20.0
    assert np.median(paper) == pytest.approx(13.0, abs=0.5)
    assert np.std(paper) == pytest.approx(3.0, abs=0.5)
    fast = np.array([s.subject.breathing.rate_bpm for s in random_scenarios(100, seed=11, population="fast")])
    assert fast.min() >= 20.0 and fast.max() <= 26.0
    with pytest.raises(ValueError):
        random_scenarios(2, seed=1, population="slow")  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("name", "samples", "bin_cm", "band_ghz"),
    [("paper", 143, 2.29, 6.54), ("band_consistent", 128, 2.56, 5.86)],
)
def test_radar_presets_follow_the_paper(name, samples, bin_cm, band_ghz):
    config = radar_preset(name)
    assert config.samples_per_chirp == samples and config.chirps_per_frame == 32
    assert config.slope_hz_per_s == pytest.approx(91.5e12) and config.sample_rate_hz == 2e6
    assert config.chirp_repetition_s == pytest.approx(71.8e-6) and config.frame_rate_hz == pytest.approx(20.0)
    assert (config.num_tx, config.num_rx, config.complex_iq, config.sample_dtype) == (1, 3, False, "int16")
    assert config.header.stamp_ns == 0 and config.header.frame_id == "radar"
    assert 100.0 * config.range_bin_m == pytest.approx(bin_cm, abs=0.01)
    assert config.sampled_bandwidth_hz / 1e9 == pytest.approx(band_ghz, abs=0.01)
    assert config.rx_spacing_m == pytest.approx(0.5 * SPEED_OF_LIGHT_M_S / config.center_frequency_hz)
    # Real-sampled unambiguous range fs c / (4 S) = 1.64 m (dsp-and-sim.md 1.3).
    assert config.max_range_m == pytest.approx(1.638, abs=0.001)
    assert math.isclose(config.aaf_cutoff_hz, 0.9e6) and math.isclose(config.hpf_cutoff_hz, 80e3)


def test_unknown_preset_is_a_config_error():
    with pytest.raises(ConfigError, match="unknown radar preset"):
        radar_preset("fancy")


def test_any_scenario_file_runs_through_every_simulator(tmp_path):
    from activevital.sim.arm import ArmModel
    from activevital.sim.camera import CameraSimulator
    from activevital.sim.radar import RadarSimulator
    from activevital.sim.world import World

    scenario = load_scenario(
        write(tmp_path, {**ISSUE_EXAMPLE, "radar": {"preset": "band_consistent", "snr_db": 15}})
    )
    world = World(scenario)
    radar, camera, arm = RadarSimulator(scenario, world), CameraSimulator(scenario, world), ArmModel(scenario)
    assert arm.pose.position_m == pytest.approx((0.0, 0.25, 0.95))
    arm.set_target([0.2, 0.0, 1.05], 0.0, 0.0, max_speed_m_s=0.1)
    for index in range(3):
        pose = arm.step(0.05)
        assert radar.frame(index, 40.0 + 0.05 * index, pose).shape == (3, 32, 128)
    frame = camera.render(40.0, arm.pose)
    assert frame.keypoints_px.shape == (17, 2) and frame.keypoint_scores.shape == (17,)
    truth = world.truth(40.5, arm.pose)
    assert truth.body_moving and 25.0 < truth.incidence_deg < 35.0
