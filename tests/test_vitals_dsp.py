"""Each DSP step of the vitals chain against an analytic signal with a hand-derived answer."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.services.vitals.dsp.bins import ChestBinTracker, range_gate
from activevital.services.vitals.dsp.hampel import hampel
from activevital.services.vitals.dsp.peaks import breath_peak_times, rate_from_peaks
from activevital.services.vitals.dsp.phase import (
    circle_fit_center,
    mrc_weights,
    phase_difference,
    phase_to_displacement_m,
    unwrapped_phase,
)
from activevital.services.vitals.dsp.range import range_profile
from activevital.services.vitals.dsp.spectrum import (
    band_limited_waveform,
    harmonic_sum,
    harmonic_terms,
    magnitude_spectrum,
    parabolic_peak,
    spectral_centroid,
)
from activevital.services.vitals.quality import (
    FrameDefect,
    adc_rails,
    body_motion_samples,
    frame_defects,
    peak_to_floor_db,
)


def test_range_fft_puts_a_tone_in_its_bin_with_the_predicted_amplitude_and_phase() -> None:
    n, k, amplitude, phi = 128, 37, 100.0, 0.7
    samples = amplitude * np.cos(2 * np.pi * k * np.arange(n) / n + phi) + 2048  # offset binary
    adc = np.tile(samples.astype(np.uint16), (2, 4, 1))  # (rx, chirps, samples)
    profile = range_profile(adc)
    assert profile.shape == (2, n // 2 + 1)
    assert int(np.argmax(np.abs(profile[0]))) == k
    # periodic Hann: coherent gain N/2, a real cosine puts half its amplitude in the bin, and the
    # rounding to integer codes costs well under 1 %
    assert abs(profile[0, k]) == pytest.approx(amplitude * n / 4, rel=0.01)
    assert np.angle(profile[0, k]) == pytest.approx(phi, abs=0.01)
    assert abs(profile[0, 0]) < 1e-3 * abs(profile[0, k])  # the 2048 offset is gone (2048 * 64 otherwise)


def test_complex_iq_profile_has_one_bin_per_complex_sample() -> None:
    n, k = 64, 10
    tone = np.exp(2j * np.pi * k * np.arange(n) / n)
    interleaved = np.empty(2 * n)
    interleaved[0::2], interleaved[1::2] = 1000 * tone.real, 1000 * tone.imag
    profile = range_profile(interleaved.reshape(1, 1, -1), complex_iq=True)
    assert profile.shape == (1, n)
    assert int(np.argmax(np.abs(profile[0]))) == k


def test_unwrap_recovers_a_ramp_and_difference_gives_its_slope() -> None:
    ramp = 0.9 * np.arange(50)  # rad, steps below pi
    phase = unwrapped_phase(np.exp(1j * ramp) * 3.0)
    np.testing.assert_allclose(phase, ramp, atol=1e-12)
    np.testing.assert_allclose(phase_difference(phase), 0.9, atol=1e-12)
    assert phase_to_displacement_m(np.array([4 * np.pi]), 5e-3)[0] == pytest.approx(5e-3)


def test_circle_fit_finds_the_centre_of_an_offset_arc() -> None:
    angle = np.linspace(0, 1.5 * np.pi, 200)
    centre = 3.0 - 2.0j
    assert circle_fit_center(centre + 0.5 * np.exp(1j * angle)) == pytest.approx(centre, abs=1e-9)
    # a nearly static point (no arc to speak of) gives no correction
    assert circle_fit_center(centre + 1e-6 * np.exp(1j * angle)) in (0j, pytest.approx(centre, abs=1e-3))


def test_mrc_weights_align_receivers_with_known_phases() -> None:
    rng = np.random.default_rng(1)
    source = np.exp(1j * rng.uniform(0, 2 * np.pi, 300))
    steering = np.exp(1j * np.array([0.0, 1.0, -2.0]))
    weights = mrc_weights(steering[:, None] * source[None, :])
    np.testing.assert_allclose(weights, steering / np.sqrt(3), atol=1e-9)
    assert weights[0].imag == pytest.approx(0.0) and weights[0].real > 0


def test_hampel_replaces_an_impulse_and_leaves_a_clean_sinusoid() -> None:
    t = np.arange(400) / 20.0
    clean = 0.3 * np.sin(2 * np.pi * 1.2 * t) + 0.05 * np.sin(2 * np.pi * 0.25 * t)
    filtered, replaced = hampel(clean)
    assert not replaced.any()
    np.testing.assert_array_equal(filtered, clean)
    spiky = clean.copy()
    spiky[123] += 2 * np.pi  # an unwrap slip seen through the difference
    filtered, replaced = hampel(spiky)
    assert np.flatnonzero(replaced).tolist() == [123]
    window = clean[117:130]
    assert filtered[123] == pytest.approx(np.median(np.r_[window[:6], spiky[123], window[7:]]))
    assert abs(filtered[123] - clean[123]) < 0.1


def test_centroid_of_a_two_line_spectrum() -> None:
    freqs = np.linspace(0, 3, 3001)
    spectrum = np.zeros_like(freqs)
    spectrum[1000] = 3.0  # 1.0 Hz
    spectrum[1500] = 1.0  # 1.5 Hz
    # fullband: (3 * 1.0 + 1 * 1.5) / 4
    assert spectral_centroid(freqs, spectrum, 0.8, 2.0, mode="fullband") == pytest.approx(1.125)
    # local around the maximum sees one line only
    assert spectral_centroid(freqs, spectrum, 0.8, 2.0, mode="local") == pytest.approx(1.0)
    # floor: the band's median (0) is subtracted, same answer as fullband
    assert spectral_centroid(freqs, spectrum + 0.5, 0.8, 2.0, mode="floor") == pytest.approx(1.125)
    assert spectral_centroid(freqs, np.zeros_like(freqs), 0.8, 2.0) is None


def test_parabolic_peak_finds_a_sampled_parabola_vertex() -> None:
    x = np.arange(10.0)
    values = -((x - 4.3) ** 2) + 7.0
    index, height = parabolic_peak(values, 4)
    assert index == pytest.approx(4.3)
    assert height == pytest.approx(7.0)


def test_magnitude_spectrum_peak_of_a_tone() -> None:
    fs = 20.0
    t = np.arange(400) / fs
    freqs, spectrum = magnitude_spectrum(np.cos(2 * np.pi * 1.2 * t), fs, 4096)
    assert freqs[np.argmax(spectrum)] == pytest.approx(1.2, abs=fs / 4096)
    # Hann coherent gain: sum(w) / 2 for a unit cosine
    assert spectrum.max() == pytest.approx(np.hanning(400).sum() / 2, rel=0.01)


def test_band_limited_waveform_keeps_the_band_and_removes_the_rest() -> None:
    fs = 20.0
    t = np.arange(400) / fs
    breath = np.cos(2 * np.pi * 0.25 * t)
    out = band_limited_waveform(breath + 0.3 * np.cos(2 * np.pi * 1.2 * t) + 0.01 * t, fs, 0.1, 0.6)
    np.testing.assert_allclose(out[40:-40], breath[40:-40], atol=0.03)


def test_breath_peaks_return_jittered_intervals() -> None:
    fs = 20.0
    intervals = np.array([4.0, 4.6, 3.7, 4.3, 5.1, 3.9])
    peaks_true = 1.5 + np.concatenate(([0.0], np.cumsum(intervals)))
    t = np.arange(int(30 * fs)) / fs
    # a breath phase that advances by 2 pi per interval, linearly inside each: peaks exactly at peaks_true
    cycle = np.interp(t, peaks_true, np.arange(peaks_true.size), left=np.nan, right=np.nan)
    inside = np.isfinite(cycle)
    waveform = np.where(inside, np.cos(2 * np.pi * np.nan_to_num(cycle)), 0.0)
    found = breath_peak_times(waveform, fs, 1.0 / intervals.mean())
    found = found[(found > peaks_true[0] - 0.5) & (found < peaks_true[-1] + 0.5)]
    np.testing.assert_allclose(found, peaks_true, atol=0.03)
    np.testing.assert_allclose(np.diff(found), intervals, atol=0.05)
    assert rate_from_peaks(found) == pytest.approx(60 * intervals.size / intervals.sum(), rel=0.01)
    assert rate_from_peaks(found[:1]) is None


def test_close_pass_counts_a_short_deep_breath_and_not_a_ripple_on_a_long_exhale() -> None:
    # An uneven rhythm (ActiveVital.breath_close_distance_factor): one breath of 0.5 periods, as deep as
    # the others, which the usual 0.6-period distance skips; and a long 9 s breath whose exhale carries
    # a ripple 2.5 s after its top (prominence 0.5 against the breaths' 2), which the usual distance
    # skips, a short distance alone counts as a breath and the close pass does not (too shallow).
    fs = 20.0
    intervals = np.array([4.0, 4.4, 2.1, 4.3, 9.0, 4.0, 4.2])
    peaks_true = 1.5 + np.concatenate(([0.0], np.cumsum(intervals)))
    t = np.arange(int(40 * fs)) / fs
    cycle = np.interp(t, peaks_true, np.arange(peaks_true.size), left=np.nan, right=np.nan)
    waveform = np.where(np.isfinite(cycle), np.cos(2 * np.pi * np.nan_to_num(cycle)), 0.0)
    ripple_s = peaks_true[4] + 2.5
    waveform = waveform + np.exp(-0.5 * ((t - ripple_s) / 0.3) ** 2)
    breath_hz = 1.0 / float(np.median(intervals))
    inside = (peaks_true[0] - 0.5, peaks_true[-1] + 0.5)

    def found(**kw: float | None) -> np.ndarray:
        peaks = breath_peak_times(waveform, fs, breath_hz, **kw)  # type: ignore[arg-type]
        return peaks[(peaks > inside[0]) & (peaks < inside[1])]

    usual = found()
    # one of the short breath's two peaks is missing
    assert usual.size == peaks_true.size - 1
    assert sum(np.min(np.abs(usual - p)) < 0.1 for p in peaks_true[2:4]) == 1
    assert np.min(np.abs(usual - ripple_s)) > 1.0
    short_only = found(distance_factor=0.3)
    assert np.min(np.abs(short_only - ripple_s)) < 0.3  # the ripple counted as a breath
    close = found(close_distance_factor=0.3, close_prominence_ratio=0.5)
    np.testing.assert_allclose(close, peaks_true, atol=0.03)
    with pytest.raises(ValueError, match="close_distance_factor"):
        found(close_distance_factor=0.8)


def test_range_gate_from_depth_and_default() -> None:
    assert range_gate(0.025, 65, depth_m=1.0) == (34, 50)  # [0.85, 1.25] m
    assert range_gate(0.025, 65, depth_m=None) == (6, 64)
    assert range_gate(0.025, 65, depth_m=5.0) == (64, 64)  # out of range: nearest valid bin


def test_bin_tracker_holds_unless_a_far_bin_wins_three_times_by_two() -> None:
    tracker = ChestBinTracker()
    base = np.ones(20)
    base[10] = 5.0
    assert tracker.update(base, (0, 19)) == 10
    adjacent = base.copy()
    adjacent[11] = 6.0
    assert tracker.update(adjacent, (0, 19)) == 11  # within one bin: follow at once
    far = adjacent.copy()
    far[3] = 13.0  # more than twice bin 11
    assert tracker.update(far, (0, 19)) == 11
    assert tracker.update(far, (0, 19)) == 11
    assert tracker.update(far, (0, 19)) == 3  # third consecutive check
    weak = far.copy()
    weak[15] = 14.0  # beats bin 3 but not by 2x: never switches
    for _ in range(5):
        assert tracker.update(weak, (0, 19)) == 3


def test_frame_defects() -> None:
    rails = adc_rails("int16", 12)
    assert rails == (-2048, 2047)
    assert adc_rails("uint16", 12) == (0, 4095)
    good = np.random.default_rng(0).integers(-500, 500, (3, 4, 16)).astype(np.int16)
    assert frame_defects(good, rails) == FrameDefect.NONE
    assert frame_defects(np.zeros_like(good), rails) & FrameDefect.ZEROS
    clipped = good.copy()
    clipped[0, 0, 0] = 2047
    assert frame_defects(clipped, rails) & FrameDefect.SATURATED
    stuck = good.copy()
    stuck[2] = 17
    assert frame_defects(stuck, rails) == FrameDefect.STUCK_RX
    assert frame_defects(good, rails, incomplete=True) == FrameDefect.INCOMPLETE


def test_body_motion_flags_a_burst_and_not_breathing() -> None:
    fs = 20.0
    t = np.arange(400) / fs
    breathing = np.diff(6.0 * np.cos(2 * np.pi * 0.25 * t))
    assert not body_motion_samples(breathing, fs).any()
    moved = breathing.copy()
    moved[200:220] += 2.0  # 40 rad in 1 s: a posture change of several millimetres
    assert body_motion_samples(moved, fs).any()


def test_body_motion_samples_mark_the_burst_block_only() -> None:
    fs = 20.0
    t = np.arange(400) / fs
    moved = np.diff(6.0 * np.cos(2 * np.pi * 0.25 * t))
    moved[205:215] += 4.0  # inside the 1 s block of samples 200-219
    where = body_motion_samples(moved, fs)
    assert where.shape == moved.shape
    assert np.flatnonzero(where).tolist() == list(range(200, 220))
    assert not body_motion_samples(np.diff(6.0 * np.cos(2 * np.pi * 0.25 * t)), fs).any()


def test_peak_to_floor_of_a_line_over_a_flat_floor() -> None:
    freqs = np.linspace(0, 3, 301)
    spectrum = np.ones_like(freqs)
    spectrum[120] = 10.0  # 1.2 Hz
    assert peak_to_floor_db(freqs, spectrum, 0.8, 2.0, 1.2) == pytest.approx(20.0)


def test_harmonic_sum_prefers_a_line_with_harmonics_over_a_taller_lone_line() -> None:
    freqs = np.round(np.arange(0, 1001) * 0.01, 2)
    spectrum = np.ones_like(freqs)
    for f, height in ((1.2, 2.0), (2.4, 5.0), (3.6, 3.0), (4.8, 1.0), (0.95, 6.0)):
        spectrum[np.flatnonzero(np.isclose(freqs, f))] += height
    score = harmonic_sum(freqs, spectrum, (0.8, 2.0), 4)
    # every harmonic band's median floor is 1: score(1.2) = 3 + 6 + 4 + 2, score(0.95) = 7 + 1 + 1 + 1
    assert freqs[np.argmax(score)] == pytest.approx(1.2)
    assert score[np.isclose(freqs, 1.2)][0] == pytest.approx(15.0)
    assert score[np.isclose(freqs, 0.95)][0] == pytest.approx(10.0)
    assert not score[freqs < 0.8].any() and not score[freqs > 2.0].any()
    terms = harmonic_terms(freqs, spectrum, (0.8, 2.0), 4)
    np.testing.assert_allclose(terms[:, np.isclose(freqs, 1.2)][:, 0], [3.0, 6.0, 4.0, 2.0])
    np.testing.assert_allclose(terms.sum(axis=0), score)
    fundamental_only = harmonic_sum(freqs, spectrum, (0.8, 2.0), 1)
    assert freqs[np.argmax(fundamental_only)] == pytest.approx(0.95)
    with pytest.raises(ValueError, match="harmonics"):
        harmonic_sum(freqs, spectrum, (0.8, 2.0), 0)


def test_breath_peaks_refined_on_a_wider_band_land_on_uneven_breaths_tops() -> None:
    # Breaths as uneven as Tobin et al. 1988 measured (the simulator's breathing waveform alone, whose
    # peak times are its exact maxima): the 0.1-0.6 Hz band rounds each top toward the breath's middle,
    # by an amount that changes from breath to breath with its shape, and the intervals with it; the
    # 0.08-1.0 Hz refinement (ActiveVital.breath_peak_refine_band_hz) puts the tops back nearer.
    from activevital.services.vitals.algorithms.base import ChainParams, breath_branch
    from activevital.services.vitals.dsp.peaks import refine_peak_times
    from activevital.sim.scenario import Scenario
    from activevital.sim.world import World

    breathing = {"rate_bpm": 12.0, "rate_variability": 0.25, "depth_variability": 0.35}
    world = World(
        Scenario.model_validate({"seed": 3, "duration_s": 400.0, "subject": {"breathing": breathing}})
    )
    fs = 20.0
    offsets: dict[bool, list[float]] = {False: [], True: []}
    for start in np.arange(0.0, 380.0, 20.0):
        t = start + np.arange(0.0, 20.0, 1.0 / fs)
        x = world.breathing.displacement_mm(t) * 1e-3
        true = world.breath_peak_times_s
        true = true[(true > start + 2) & (true < start + 18)]
        for refine in (False, True):
            _, _, peaks, _, _ = breath_branch(
                x, fs, ChainParams(), refine_band_hz=(0.08, 1.0) if refine else None
            )
            for p in true:
                offsets[refine].append(float((start + peaks)[np.argmin(np.abs(start + peaks - p))] - p))
    before, after = np.array(offsets[False]), np.array(offsets[True])
    assert after.size > 50
    # what the intervals feel is the offset's spread (0.12 s -> 0.05 s here); its mean moves toward zero
    assert np.std(after) < 0.5 * np.std(before), (np.std(before), np.std(after))
    assert abs(np.mean(after)) < abs(np.mean(before))
    # the refinement itself: a top within reach moves to it, one out of reach and the edges stay put
    y = -((np.arange(100) - 40.0) ** 2)
    assert refine_peak_times(y, 10.0, np.array([3.7]), 0.5) == pytest.approx([4.0])
    # out of reach: as far as allowed (and the parabola's half sample)
    assert 2.5 <= refine_peak_times(y, 10.0, np.array([2.0]), 0.5)[0] <= 2.55
    assert refine_peak_times(y, 10.0, np.array([0.0]), 0.0) == pytest.approx([0.0])
    with pytest.raises(ValueError, match="radius_s"):
        refine_peak_times(y, 10.0, np.array([1.0]), -1.0)
