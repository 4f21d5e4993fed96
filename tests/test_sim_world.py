"""The World: exact events, waveforms, body pose, chest anchor and ground truth."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from activevital.sim.body import ANCHOR_ALPHA, ANCHOR_BETA
from activevital.sim.geometry import Pose
from activevital.sim.scenario import Scenario, load_scenario
from activevital.sim.world import World


def world(subject=None, seed=9, duration_s=75.0) -> World:
    return World(Scenario.model_validate({"seed": seed, "duration_s": duration_s, "subject": subject or {}}))


def test_breath_peaks_are_the_exact_maxima_of_the_breathing_waveform():
    w = world()
    t = np.arange(0.0, 75.0, 0.001)
    x = w.breathing.displacement_mm(t)
    local_max = t[1:-1][(x[1:-1] > x[:-2]) & (x[1:-1] >= x[2:])]
    peaks = w.breath_peak_times_s
    assert len(peaks) == len(local_max) and np.allclose(peaks, local_max, atol=0.0011)
    assert peaks.min() >= 0.0 and peaks.max() <= 75.0
    # Depth is the sternal peak-to-peak: each peak's height above the end-expiratory level (0).
    assert x.min() == pytest.approx(0.0, abs=1e-3)  # the inhalation starts with a slope: sampled at 1 ms
    assert 3.5 < np.median(w.breathing.displacement_mm(peaks)) < 6.5


def test_breathing_is_not_a_sinusoid_and_varies_from_breath_to_breath():
    w = world({"breathing": {"rate_bpm": 12.0, "rate_variability": 0.1}}, duration_s=1200.0)
    intervals = np.diff(w.breath_peak_times_s)
    assert np.mean(intervals) == pytest.approx(5.0, rel=0.05)
    assert np.std(intervals) / np.mean(intervals) == pytest.approx(0.1, rel=0.3)
    # Asymmetric inhale/exhale: a strong second harmonic, which a sinusoid lacks.
    t = np.arange(0.0, 600.0, 0.05)
    spectrum = np.abs(np.fft.rfft(w.breathing.displacement_mm(t) - w.breathing.displacement_mm(t).mean()))
    freqs = np.fft.rfftfreq(len(t), 0.05)
    fundamental = spectrum[(freqs > 0.15) & (freqs < 0.25)].max()
    second = spectrum[(freqs > 0.35) & (freqs < 0.45)].max()
    assert second / fundamental > 0.05


def test_breaths_vary_as_drawn_with_a_short_memory():
    # Tobin 1988's mean variability at rest, neighbours correlated as Tobin 1995 measured (0.26 for the
    # intervals, 0.30 for the depths)
    w = world(
        {
            "breathing": {
                "rate_bpm": 12.0,
                "rate_variability": 0.21,
                "depth_variability": 0.33,
                "inhale_fraction_sd": 0.075,
            }
        },
        duration_s=3600.0,
    )
    intervals = np.diff(w.breath_peak_times_s)
    assert np.std(intervals) / np.mean(intervals) == pytest.approx(0.21, rel=0.15)
    assert np.corrcoef(intervals[:-1], intervals[1:])[0, 1] == pytest.approx(0.26, abs=0.1)
    depths = w.breathing.depths_mm[: len(intervals)]
    assert np.std(depths) / np.mean(depths) == pytest.approx(0.33, rel=0.15)
    assert np.corrcoef(depths[:-1], depths[1:])[0, 1] == pytest.approx(0.30, abs=0.1)
    assert np.std(w.breathing.inhale_fraction[: len(intervals)]) == pytest.approx(0.075, rel=0.15)


def test_heartbeats_have_the_set_rate_and_variability_and_the_pulse_follows_each_beat():
    w = world({"heart": {"rate_bpm": 72.0, "hrv_sdnn_ms": 40.0}}, duration_s=600.0)
    ibi = np.diff(w.beat_times_s)
    assert 60.0 / np.mean(ibi) == pytest.approx(72.0, rel=0.03)
    assert 1e3 * np.std(ibi) == pytest.approx(40.0, rel=0.3)
    # Systolic outward motion early in every beat (the harmonics peak together 0.15 s after it).
    for beat in w.beat_times_s[5:15]:
        t = beat + np.arange(0.0, 0.8 * (60.0 / 72.0), 0.001)
        assert 0.05 < t[np.argmax(w.heart.displacement(t))] - beat < 0.3


def test_instantaneous_rates_are_sixty_over_the_current_interval():
    w = world()
    peaks, beats = w.breathing.peaks_s, w.heart.beats_s
    t = 0.5 * (beats[20] + beats[21])
    br, hr = w.instantaneous_rates(t)
    assert hr == pytest.approx(60.0 / (beats[21] - beats[20]))
    k = np.searchsorted(peaks, t) - 1
    assert br == pytest.approx(60.0 / (peaks[k + 1] - peaks[k]))


def test_events_between_partition_the_session():
    w = world()
    edges = np.arange(0.0, 75.01, 0.1)
    peaks = np.concatenate([w.events_between(a, b)[0] for a, b in itertools.pairwise(edges)])
    beats = np.concatenate([w.events_between(a, b)[1] for a, b in itertools.pairwise(edges)])
    assert np.array_equal(peaks, w.breath_peak_times_s[w.breath_peak_times_s > 0.0])
    assert np.array_equal(beats, w.beat_times_s[w.beat_times_s > 0.0])


def test_same_scenario_gives_the_same_world():
    a, b = World(load_scenario("unconstrained")), World(load_scenario("unconstrained"))
    assert np.array_equal(a.beat_times_s, b.beat_times_s)
    assert np.array_equal(a.chest_point_m(12.34), b.chest_point_m(12.34))


def test_chest_point_is_the_paper_anchor_of_the_keypoints_in_a_frontal_view():
    w = world(
        {
            "sway_mm": 0.0,
            "sway_yaw_deg": 0.0,
            "breathing": {"depth_mm": 0.0},
            "heart": {"displacement_mm": 0.0, "bcg_mm": 0.0},
        }
    )
    k = w.keypoints_3d(0.0)
    shoulder_centre, hip_centre = 0.5 * (k[5] + k[6]), 0.5 * (k[11] + k[12])
    # Frontal view from the robot: image right is -y (the subject's left), image up is +z.
    width = abs(k[5, 1] - k[6, 1])
    anchor_y = shoulder_centre[1] - ANCHOR_BETA * width
    anchor_z = ANCHOR_ALPHA * shoulder_centre[2] + (1.0 - ANCHOR_ALPHA) * hip_centre[2]
    point = w.chest_point_m(0.0)
    assert point[1] == pytest.approx(anchor_y, abs=1e-9) and point[2] == pytest.approx(anchor_z, abs=1e-9)
    assert point == pytest.approx(np.array([1.0, 0.0, 1.05]), abs=1e-9)
    # Shoulders and hips lie in the plane through the chest point (perspective keeps the combination).
    assert np.allclose(k[[5, 6, 11, 12], 0], point[0])


def test_chest_normal_is_the_surface_normal_and_turns_with_yaw():
    w = world({"yaw_deg": 30.0, "sway_yaw_deg": 0.0})
    normal = w.chest_normal(0.0)
    assert np.linalg.norm(normal) == pytest.approx(1.0)
    samples = w.torso.sample(0.004)
    nearest = np.argmin(np.linalg.norm(samples.points_m - w.torso.anchor_m, axis=1))
    assert math.degrees(math.acos(samples.normals[nearest] @ w.torso.anchor_normal)) < 2.0
    azimuth = math.degrees(math.atan2(normal[1], normal[0])) % 360.0
    tilt = math.degrees(math.atan2(w.torso.anchor_normal[1], w.torso.anchor_normal[0]))
    assert azimuth == pytest.approx(180.0 + 30.0 + tilt, abs=1e-6)


def test_truth_angles_follow_their_definitions():
    w = world({"yaw_deg": 40.0, "chest_position_m": [1.0, 0.2, 1.05]})
    pose = Pose((0.0, 0.0, 1.05), yaw_rad=0.0)
    truth = w.truth(3.0, pose)
    normal = w.anatomical_chest_normal(3.0)  # truth reports the anatomical chest point
    assert truth.incidence_deg == pytest.approx(math.degrees(math.acos(-normal[0])), abs=1e-9)
    line = truth.chest_point_m - np.array([0.0, 0.0, 1.05])
    assert truth.range_m == pytest.approx(np.linalg.norm(line))
    assert truth.off_axis_deg == pytest.approx(
        math.degrees(math.acos(line[0] / np.linalg.norm(line))), abs=1e-6
    )


def test_movement_is_a_raised_cosine_step_of_the_set_amplitude():
    move = {"start_s": 10.0, "duration_s": 2.0, "amplitude_mm": 8.0, "direction": [0.0, 1.0, 0.0]}
    w = world(
        {
            "movements": [move],
            "sway_mm": 0.0,
            "sway_yaw_deg": 0.0,
            "breathing": {"depth_mm": 0.0},
            "heart": {"displacement_mm": 0.0, "bcg_mm": 0.0},
        }
    )
    before, middle, after = (w.chest_point_m(t) for t in (9.0, 11.0, 13.0))
    assert after - before == pytest.approx(np.array([0.0, 0.008, 0.0]), abs=1e-12)
    assert middle[1] - before[1] == pytest.approx(0.004, abs=1e-12)
    assert not w.body_moving(9.0) and w.body_moving(11.0) and not w.body_moving(12.5)


def test_chest_moves_ventrally_and_cranially_with_breathing_and_ventrally_with_the_heart():
    still = {"yaw_deg": 25.0, "sway_mm": 0.0, "sway_yaw_deg": 0.0}
    w = world({**still, "heart": {"present": False, "bcg_mm": 0.0}, "breathing": {"cranial_fraction": 0.3}})
    a, b = w.chest_point_m(1.0), w.chest_point_m(2.3)
    step = b - a
    up = w.body_rotation[:, 2]
    ventral, cranial = step @ w.anterior_axis, step @ up
    assert cranial / ventral == pytest.approx(0.3, rel=1e-6)  # the upper ribs' pump handle
    h = world({**still, "breathing": {"depth_mm": 0.0}, "heart": {"bcg_mm": 0.0}})
    step = h.chest_point_m(1.1) - h.chest_point_m(1.4)
    assert abs(step @ h.anterior_axis) == pytest.approx(np.linalg.norm(step), rel=1e-9)
    # The ballistocardiographic recoil moves the whole body head to foot.
    b = world({**still, "breathing": {"depth_mm": 0.0}, "heart": {"displacement_mm": 0.0, "bcg_mm": 0.5}})
    step = b.chest_point_m(1.1) - b.chest_point_m(1.4)
    assert abs(step @ b.body_rotation[:, 2]) == pytest.approx(np.linalg.norm(step), rel=1e-9)


# --------------------------------------------------------------------------------------------------
# The models of the second simulator (docs/simulator.md): each against the parameter that sets it.

STEADY = {"hrv_sdnn_ms": 0.0, "rsa_bpm": 0.0}


def _harmonic_amplitudes(x: np.ndarray, fs: float, f0: float, harmonics: int = 2) -> np.ndarray:
    n = len(x)
    window = np.hanning(n)
    spectrum = np.abs(np.fft.rfft((x - x.mean()) * window, 8 * n))
    freqs = np.fft.rfftfreq(8 * n, 1.0 / fs)
    return np.array([spectrum[np.abs(freqs - k * f0) < 0.02].max() for k in range(1, harmonics + 1)])


@pytest.mark.parametrize("second_db", [-12.0, -6.0, 0.0])
def test_cardiac_template_has_the_set_second_harmonic_and_a_dominant_fundamental(second_db):
    w = world({"heart": {"rate_bpm": 60.0, "second_harmonic_db": second_db, **STEADY}}, duration_s=120.0)
    t = np.arange(0.0, 100.0, 0.01)
    h1, h2 = _harmonic_amplitudes(w.heart.displacement(t), 100.0, 1.0)
    assert 20.0 * math.log10(h2 / h1) == pytest.approx(second_db, abs=0.5)
    x = w.heart.displacement(t)
    assert x.min() == pytest.approx(0.0, abs=1e-3) and x.max() == pytest.approx(1.0, abs=1e-3)


def test_respiratory_sinus_arrhythmia_swings_the_heart_rate_with_each_breath():
    w = world(
        {
            "heart": {"rate_bpm": 70.0, "rsa_bpm": 6.0, "hrv_sdnn_ms": 1.0},
            "breathing": {"rate_variability": 0.0},
        },
        duration_s=300.0,
    )
    beats = w.beat_times_s
    hr = 60.0 / np.diff(beats)
    mid = 0.5 * (beats[1:] + beats[:-1])
    phase = np.array([w.breathing.cycle_fraction(float(t))[0] for t in mid])
    inhale = w.breathing.cycle_fraction(10.0)[1]
    # Highest at mid-inhalation (cycle fraction 1 - inhale / 2), lowest half a cycle away.
    near_peak = np.abs(phase - (1.0 - 0.5 * inhale)) < 0.08
    near_trough = np.abs(phase - (0.5 - 0.5 * inhale)) < 0.08
    assert np.mean(hr[near_peak]) - np.mean(hr[near_trough]) == pytest.approx(6.0, abs=1.5)


def test_abdomen_leads_the_rib_cage_by_the_set_lag():
    w = world({"breathing": {"rib_cage_lag_s": 0.25}, **{"sway_mm": 0.0}})
    t = np.arange(5.0, 65.0, 0.01)
    rib = np.array([w._motion_scalars(float(x))[0] for x in t])
    belly = np.array([w._motion_scalars(float(x))[1] for x in t])
    lags = np.arange(-60, 61)
    corr = [np.dot(rib[60:-60] - rib.mean(), np.roll(belly, k)[60:-60] - belly.mean()) for k in lags]
    assert lags[int(np.argmax(corr))] * 0.01 == pytest.approx(0.25, abs=0.011)


def test_lower_ribs_expand_sideways_and_the_heart_free_switch_removes_cardiac_motion():
    w = world({"breathing": {"lateral_mm": 2.0, "depth_mm": 5.0}, "heart": {"present": False}})
    samples = w.torso.sample(0.016)
    surface = w.surface(samples)
    side = np.argmin(np.abs(samples.lateral_m - w.torso.a * 0.98) + np.abs(samples.height_m + 0.15))
    peak = float(w.breath_peak_times_s[3])
    trough = peak + 0.97 * float(np.diff(w.breath_peak_times_s)[3]) * (1 - w.breathing.inhale_fraction[4])
    step = surface.displacement_vectors_m(peak) - surface.displacement_vectors_m(trough)
    left = w.body_rotation[:, 1]
    assert 1e3 * float(step[side] @ left) == pytest.approx(
        2.0 * 0.98 * w.breathing.depths_mm[4] / 5.0, rel=0.35
    )
    assert np.all(surface.heart_gain >= 0) and w._motion_scalars(12.3)[2] == 0.0


def test_breath_hold_stops_breathing_and_delays_later_breaths_exactly():
    hold = {"start_s": 20.0, "duration_s": 15.0}
    plain, held = world(), world({"apneas": [hold]})
    t = np.arange(20.0, 35.0, 0.05)
    x = held.breathing.displacement_mm(t)
    assert np.ptp(x) < 1e-9  # the chest stands still
    assert not ((held.breath_peak_times_s > 20.0) & (held.breath_peak_times_s < 35.0)).any()
    late = plain.breathing.peaks_s[plain.breathing.peaks_s > 20.0]
    assert np.allclose(held.breathing.peaks_s[held.breathing.peaks_s > 35.0][:5], late[:5] + 15.0)
    assert held.breathing.clock.holding(25.0) and not held.breathing.clock.holding(36.0)


def test_sigh_deepens_the_nearest_breath():
    plain = world()
    peak = float(plain.breath_peak_times_s[4])
    sigh = world({"sighs": [{"start_s": peak + 0.3, "depth_factor": 2.5}]})
    assert sigh.breathing.displacement_mm(peak) == pytest.approx(2.5 * plain.breathing.displacement_mm(peak))


def test_breath_shape_tends_to_a_sinusoid_at_fast_rates():
    def second_to_first(rate: float) -> float:
        w = world(
            {"breathing": {"rate_bpm": rate, "rate_variability": 0.0, "depth_variability": 0.0}},
            duration_s=320.0,
        )
        t = np.arange(0.0, 300.0, 0.05)
        h1, h2 = _harmonic_amplitudes(w.breathing.displacement_mm(t), 20.0, rate / 60.0)
        return h2 / h1

    assert second_to_first(24.0) < 0.5 * second_to_first(10.0)


def test_postural_yaw_sway_has_the_set_rms_and_turns_the_chest_normal():
    w = world({"sway_yaw_deg": 1.5}, duration_s=2000.0)
    t = np.arange(0.0, 2000.0, 0.5)
    yaw = np.degrees([w.sway_yaw_rad(float(x)) for x in t])
    assert np.sqrt(np.mean(yaw**2)) == pytest.approx(1.5, rel=0.35)
    k = int(np.argmax(np.abs(yaw)))
    turned = math.degrees(math.acos(float(w.chest_normal(float(t[k])) @ w.chest_normal(-1e9 * 0.0 + 0.0))))
    assert turned > 0.5


def test_arms_are_scatterers_beside_the_torso_and_the_torso_hides_the_far_arm():
    from activevital.sim.radar import RadarSimulator

    scenario = Scenario.model_validate({"seed": 3, "subject": {"yaw_deg": 90.0, "sway_yaw_deg": 0.0}})
    sim = RadarSimulator(scenario)
    samples = sim._facets.samples
    assert set(np.unique(samples.part)) == {0, 1, 2}
    pose = Pose.looking_at(np.array([0.0, 0.0, 1.05]), np.asarray(scenario.subject.chest_position_m))
    positions = sim._facets.rest_positions_m
    hidden = sim._arm_shadowed(positions, pose)
    index = sim._arm_facets
    facing = np.einsum("ij,ij->i", sim._facets.normals[index], positions[index] - pose.position()) < 0
    part = samples.part[index]
    # Turned 90 degrees, the subject shows the robot its right side: its left arm is behind the torso.
    assert hidden[facing & (part == 1)].mean() > 0.9 and not hidden[facing & (part == 2)].any()
