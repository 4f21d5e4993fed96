"""The vitals algorithms on analytic chest phases, the registry and the per-algorithm HR gates."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import sosfilt

from activevital.common.errors import ConfigError
from activevital.services.vitals import algorithms
from activevital.services.vitals.algorithms.activevital import (
    ActiveVital,
    choose_heart_peak,
    on_breath_harmonic,
    on_lowest_breath_harmonics,
    subharmonic_lag,
)
from activevital.services.vitals.algorithms.activevital_paper import ActiveVitalPaper, paper_heart_spectrum
from activevital.services.vitals.algorithms.bandpass import butter_bandpass
from activevital.services.vitals.algorithms.base import continuation_start
from activevital.services.vitals.algorithms.scattering import (
    ScatteringModel,
    breath_orders_below,
    co_phased_sum,
    subtract_harmonics,
)
from activevital.services.vitals.algorithms.second_order_de import (
    SecondOrderDE,
    autocorrelation_rate,
    burst_mask,
    first_periodic_lag,
    second_derivative,
)
from activevital.services.vitals.algorithms.ti import TI, remove_impulses
from activevital.services.vitals.dsp.hampel import hampel
from activevital.services.vitals.dsp.spectrum import band_limited_waveform, harmonic_level_db
from activevital.services.vitals.quality import (
    HR_GATE_RATE_EDGES_BPM,
    HR_QUALITY_THRESHOLDS,
    HR_QUALITY_THRESHOLDS_ON_ARM,
    hr_quality_threshold,
    hr_rate_band,
)

FS = 20.0
WAVELENGTH = 4.96e-3


def chest_phase(seconds: float = 20.0, seed: int = 0, noise_rad: float = 0.05) -> np.ndarray:
    """Phase of a chest moving toward the radar: 15 / min, 5 mm p-p; 72 bpm, 0.3 mm p-p; white noise."""
    t = np.arange(int(seconds * FS)) / FS
    toward = 2.5e-3 * np.cos(2 * np.pi * 0.25 * t) + 0.15e-3 * np.cos(2 * np.pi * 1.2 * t)
    rng = np.random.default_rng(seed)
    return -toward * 4 * np.pi / WAVELENGTH + noise_rad * rng.standard_normal(t.size)


NAMES = ["activevital", "activevital-paper", "second-order-de", "bandpass", "scattering-model", "ti"]


def test_registry_lists_every_algorithm_and_refuses_unknown_names() -> None:
    assert algorithms.names() == NAMES
    with pytest.raises(ConfigError, match="activevital, activevital-paper, second-order-de"):
        algorithms.get("music")


def test_every_algorithm_has_its_own_hr_gate_on_each_mount_and_rate_band() -> None:
    assert set(HR_QUALITY_THRESHOLDS) == set(HR_QUALITY_THRESHOLDS_ON_ARM) == set(NAMES)
    bands = len(HR_GATE_RATE_EDGES_BPM) + 1
    assert list(HR_GATE_RATE_EDGES_BPM) == sorted(HR_GATE_RATE_EDGES_BPM)
    for table in (HR_QUALITY_THRESHOLDS, HR_QUALITY_THRESHOLDS_ON_ARM):
        assert all(len(gates) == bands for gates in table.values())
    # a rate below the first edge takes the first band's gate, an edge starts the band above it
    first, second = HR_GATE_RATE_EDGES_BPM[0], HR_GATE_RATE_EDGES_BPM[1]
    for hr, band in ((first - 0.1, 0), (first, 1), (second - 0.1, 1), (second, 2), (200.0, bands - 1)):
        assert hr_rate_band(hr) == band
        assert hr_quality_threshold("ti", hr_bpm=hr) == HR_QUALITY_THRESHOLDS["ti"][band]
        assert hr_quality_threshold("ti", "arm", hr_bpm=hr) == HR_QUALITY_THRESHOLDS_ON_ARM["ti"][band]
    with pytest.raises(KeyError, match="music"):
        hr_quality_threshold("music", hr_bpm=70.0)
    with pytest.raises(ValueError, match="finite"):
        hr_quality_threshold("ti", hr_bpm=float("nan"))


@pytest.mark.parametrize("name", NAMES)
def test_each_algorithm_finds_hr_and_br(name: str) -> None:
    phase = chest_phase()
    algorithm = algorithms.get(name)
    assert isinstance(algorithm, algorithms.Algorithm) and algorithm.name == name
    result = algorithm.estimate(phase, FS, WAVELENGTH, bin_signal=5.0 * np.exp(1j * phase))
    if name == "activevital-paper":
        # the full-band centroid sits between the heart line and the band's centre (84 bpm)
        assert 72.0 < result.hr_bpm < 84.0
    else:
        assert abs(result.hr_bpm - 72.0) < 1.5
    assert abs(result.br_bpm - 15.0) < 1.0
    assert result.hr_quality_db > 8 and result.br_quality_db > 6
    assert result.breath_mm.shape == result.heart_mm.shape == phase.shape
    peaks = result.breath_peak_times_s
    assert peaks.size >= 3
    np.testing.assert_allclose(peaks, 4.0 * np.round(peaks / 4.0), atol=0.25)  # causal TI lags a little


def test_activevital_is_precise_and_repairs_an_unwrap_slip() -> None:
    phase = chest_phase(noise_rad=0.02)
    phase[150:] += 2 * np.pi  # a cycle slip: one impulse in the difference
    result = algorithms.get("activevital").estimate(phase, FS, WAVELENGTH)
    assert result.hr_bpm == pytest.approx(72.0, abs=0.3)
    assert result.br_bpm == pytest.approx(15.0, abs=0.2)
    np.testing.assert_allclose(np.diff(result.breath_peak_times_s), 4.0, atol=0.05)


def test_heart_pick_moves_from_a_subharmonic_to_its_double() -> None:
    freqs = np.round(np.arange(0, 1001) * 0.01, 2)
    terms = np.ones((4, freqs.size))
    terms[:, (freqs < 0.8) | (freqs > 2.0)] = 0.0
    # heart at 1.7 Hz: a1 = 4, a2 = 3 there; the 0.85 Hz candidate reads them as its 2nd and 4th terms
    # plus a respiration line (3.0) as its fundamental: score(0.85) = 3 + 4 + 1 + 3 = 11 > score(1.7) = 9
    at = {f: int(np.flatnonzero(np.isclose(freqs, f))[0]) for f in (0.85, 1.7)}
    terms[:, at[0.85]] = (3.0, 4.0, 1.0, 3.0)
    terms[:, at[1.7]] = (4.0, 3.0, 1.0, 1.0)
    for row in terms:  # give both candidates a peak shape
        row[at[0.85] - 1] = row[at[0.85] + 1] = row[at[1.7] - 1] = row[at[1.7] + 1] = 0.5
    assert freqs[choose_heart_peak(freqs, terms, (0.8, 2.0), subharmonic_ratio=10.0)] == pytest.approx(0.85)
    # even 4 + 3 = 7 > 1.5 x odd (3 + 1 = 4): the double wins
    assert freqs[choose_heart_peak(freqs, terms, (0.8, 2.0), subharmonic_ratio=1.5)] == pytest.approx(1.7)
    # a band ending below 1.7 Hz leaves the subharmonic alone
    assert freqs[choose_heart_peak(freqs, terms, (0.8, 1.6), subharmonic_ratio=1.5)] == pytest.approx(0.85)


def test_on_breath_harmonic_counts_low_orders_only() -> None:
    assert on_breath_harmonic(0.55, 0.25)  # 2 x 0.25 = 0.5, 0.05 Hz away
    assert on_breath_harmonic(0.80, 0.25)  # 3 x 0.25
    assert not on_breath_harmonic(0.62, 0.25)  # 0.12 Hz from 0.5 and 0.13 Hz from 0.75
    assert not on_breath_harmonic(1.0, 0.25)  # order 4
    assert not on_breath_harmonic(0.25, 0.25)  # the respiration line itself
    assert not on_breath_harmonic(0.5, None)


def test_the_lowest_breath_harmonic_inside_the_heart_band_is_the_one_that_counts() -> None:
    # 15 / min: the 3rd harmonic (0.75 Hz) lies below the band's 0.8 Hz, the 4th (1.0 Hz) is the lowest in
    assert on_lowest_breath_harmonics(1.0, 0.25, 0.8)
    assert on_lowest_breath_harmonics(1.04, 0.25, 0.8)  # within 0.05 Hz
    assert not on_lowest_breath_harmonics(1.06, 0.25, 0.8)
    assert not on_lowest_breath_harmonics(0.75, 0.25, 0.8)  # below the band
    assert not on_lowest_breath_harmonics(1.25, 0.25, 0.8)  # the 5th: only with two orders
    assert on_lowest_breath_harmonics(1.25, 0.25, 0.8, orders=2)
    # 25 / min: the 2nd harmonic (0.83 Hz) is already inside
    assert on_lowest_breath_harmonics(50.0 / 60.0, 25.0 / 60.0, 0.8)
    assert not on_lowest_breath_harmonics(1.25, 25.0 / 60.0, 0.8)
    # an exact edge: 16 / min puts its 3rd harmonic on 0.8 Hz
    assert on_lowest_breath_harmonics(0.8, 16.0 / 60.0, 0.8)
    assert not on_lowest_breath_harmonics(1.0, None, 0.8)
    assert not on_lowest_breath_harmonics(1.0, 0.0, 0.8)
    assert not on_lowest_breath_harmonics(1.0, 0.25, 0.8, orders=0)


def test_a_period_of_two_beats_is_halved_when_the_spectrum_has_only_even_lines() -> None:
    """A 105 bpm heart whose autocorrelation is higher at two beats than at one: the spectrum's lines at
    1.75 and 3.5 Hz are the even multiples of the 52.5 bpm pick, nothing lies at its odd ones, so the
    lag is halved; a 52 bpm heart, whose fundamental and 3rd harmonic are there too, keeps its lag."""
    lags = np.arange(40)
    acf = np.cos(2 * np.pi * lags / 11.43) * np.exp(-lags / 200.0)
    acf[22:25] += np.array([0.0, 0.3, 0.0])  # 2T made higher than T
    t = np.arange(int(20 * FS)) / FS

    def lines(*hz: float) -> np.ndarray:
        return sum(np.cos(2 * np.pi * f * t + f) for f in hz)

    assert subharmonic_lag(acf, 23, 10, 25, lines(1.75, 3.5), FS, 1.6) == 11
    assert subharmonic_lag(acf, 23, 10, 25, lines(0.87, 1.75, 2.6, 3.5), FS, 1.6) == 23
    # no autocorrelation peak near half the lag: nothing to move to
    assert subharmonic_lag(np.cos(2 * np.pi * lags / 23.0), 23, 10, 25, lines(1.75), FS, 1.6) == 23


def test_a_heart_free_chest_read_on_its_lowest_breath_harmonic_gets_no_quality() -> None:
    """15 / min breathing whose harmonics fall as 1/k^3, no heart: the periodicity in the heart band is
    the 4th harmonic's (60 bpm), which the rule takes out of the gate; a heart at 84 bpm is kept."""
    t = np.arange(int(20 * FS)) / FS
    psi = 2 * np.pi * 0.25 * t
    breathing = sum(2.5 / k**3 * np.cos(k * psi + 0.7 * k) for k in range(1, 12))
    heart_free = ActiveVital().estimate(phase_of(breathing, noise_rad=0.002), FS, WAVELENGTH)
    assert heart_free.hr_bpm == pytest.approx(60.0, abs=3.0)  # the comb's neighbours pull it off 60
    assert heart_free.hr_quality_db is None and "breath_harmonic" in heart_free.flags
    without = ActiveVital(breath_harmonic_orders=0).estimate(
        phase_of(breathing, noise_rad=0.002), FS, WAVELENGTH
    )
    assert without.hr_quality_db is not None and not without.flags
    heart = 0.1 * np.cos(2 * np.pi * 1.4 * t) + 0.05 * np.cos(2 * np.pi * 2.8 * t + 1.0)
    ours = ActiveVital().estimate(phase_of(breathing + heart, noise_rad=0.002), FS, WAVELENGTH)
    assert ours.hr_bpm == pytest.approx(84.0, abs=1.0)
    assert ours.hr_quality_db is not None and "breath_harmonic" not in ours.flags


def test_a_heart_on_the_lowest_breath_harmonic_keeps_its_quality_by_its_own_third_harmonic() -> None:
    """A 60 bpm heart on the 4th harmonic of 15 / min breathing: its own lines at 2 and 3 times its rate
    keep it in the gate (flag ``breath_harmonic_heart``); the same breathing with no heart is refused,
    and so is the heart when the rule refuses every rate on that harmonic (the field None)."""
    t = np.arange(int(20 * FS)) / FS
    psi = 2 * np.pi * 0.25 * t
    breathing = sum(2.5 / k**3 * np.cos(k * psi + 0.7 * k) for k in range(1, 12))
    beat = 2 * np.pi * 1.0 * t + 0.4
    heart = 0.15 * np.cos(beat) + 0.05 * np.cos(2 * beat + 0.5) + 0.025 * np.cos(3 * beat + 1.0)
    ours = ActiveVital().estimate(phase_of(breathing + heart, noise_rad=0.002), FS, WAVELENGTH)
    assert ours.hr_bpm == pytest.approx(60.0, abs=1.5)
    assert ours.hr_quality_db is not None and ours.flags == ["breath_harmonic_heart"]
    refusing = ActiveVital(breath_harmonic_heart_third_db=None)
    kept = refusing.estimate(phase_of(breathing + heart, noise_rad=0.002), FS, WAVELENGTH)
    assert kept.hr_quality_db is None and kept.flags == ["breath_harmonic"]
    heart_free = ActiveVital().estimate(phase_of(breathing, noise_rad=0.002), FS, WAVELENGTH)
    assert heart_free.hr_quality_db is None and heart_free.flags == ["breath_harmonic"]


def test_harmonic_level_db_reads_the_line_at_a_multiple_against_the_fundamental() -> None:
    t = np.arange(int(20 * FS)) / FS
    x = np.cos(2 * np.pi * 1.1 * t) + 0.1 * np.cos(2 * np.pi * 3.3 * t)
    assert harmonic_level_db(x, FS, 1.1, 3) == pytest.approx(-20.0, abs=0.5)
    assert harmonic_level_db(x, FS, 1.1, 2) < -40.0  # no line at 2.2 Hz
    assert harmonic_level_db(x, FS, 3.5, 3) is None  # 10.5 Hz is past Nyquist
    assert harmonic_level_db(x, FS, 1.1, 1) is None
    assert harmonic_level_db(np.zeros(t.size), FS, 1.1, 3) is None


def test_second_derivative_of_a_parabola_and_a_sinusoid() -> None:
    t = np.arange(100) / FS
    np.testing.assert_allclose(second_derivative(3.0 * t**2, FS), 6.0, rtol=1e-9)
    # the stencil's gain at f: (2 cos 3w + 4 cos 2w - 2 cos w - 4) / (16 T^2), w = 2 pi f T, ~ -(2 pi f)^2
    w = 2 * np.pi * 1.2 / FS
    gain = (2 * np.cos(3 * w) + 4 * np.cos(2 * w) - 2 * np.cos(w) - 4) / 16 * FS**2
    assert gain == pytest.approx(-((2 * np.pi * 1.2) ** 2), rel=0.1)
    np.testing.assert_allclose(
        second_derivative(np.cos(2 * np.pi * 1.2 * t), FS),
        gain * np.cos(2 * np.pi * 1.2 * t[3:-3]),
        atol=1e-9,
    )


def test_ti_impulse_removal_takes_out_an_isolated_spike_only() -> None:
    x = np.array([0.0, 0.1, 2.0, 0.1, 0.0, -0.2, -2.5, -0.1, 0.3, 0.4, 2.0, 2.2])
    out = remove_impulses(x)
    assert out[2] == pytest.approx(0.1) and out[6] == pytest.approx(-0.15)
    np.testing.assert_array_equal(out[[0, 1, 3, 4, 5, 7, 8, 9, 10, 11]], x[[0, 1, 3, 4, 5, 7, 8, 9, 10, 11]])


def test_harmonic_subtraction_leaves_the_heart_line() -> None:
    t = np.arange(400) / FS
    breathing = sum(np.cos(2 * np.pi * k * 0.25 * t + k) / k for k in range(1, 6))
    heart = 0.1 * np.cos(2 * np.pi * 1.1 * t)
    residual = subtract_harmonics(breathing + heart + 0.3 * t, FS, 0.25)
    # breathing (amplitude 1) and the trend go; the heart line (0.1) stays, less what the harmonics'
    # 10 s least-squares fit absorbs of a line 0.1 Hz from the 4th harmonic
    assert np.max(np.abs(residual - heart)) < 0.04
    assert np.dot(residual, heart) / np.dot(heart, heart) > 0.8


def test_activevital_finds_a_harmonic_rich_heartbeat_under_a_stronger_lone_line() -> None:
    """A pulse-like heartbeat (72 bpm, harmonics 2 and 3 as strong as the fundamental in the difference)
    and a lone line at 0.95 Hz that beats the heart fundamental: the harmonic sum picks 72 bpm where
    the fundamental-only spectrum (the paper's) picks 57 bpm."""
    t = np.arange(int(20 * FS)) / FS
    heart_mm = sum(a * np.cos(2 * np.pi * 1.2 * h * t) for h, a in ((1, 0.05), (2, 0.05), (3, 0.03)))
    toward_mm = 2.5 * np.cos(2 * np.pi * 0.25 * t) + heart_mm + 0.15 * np.cos(2 * np.pi * 0.95 * t)
    phase = -toward_mm * 1e-3 * 4 * np.pi / WAVELENGTH
    phase += 0.01 * np.random.default_rng(2).standard_normal(t.size)
    params = algorithms.ChainParams()
    ours = ActiveVital(params=params, heart_method="harmonic-sum").estimate(phase, FS, WAVELENGTH)
    paper = ActiveVital(params=params, heart_method="harmonic-sum", heart_harmonics=1).estimate(
        phase, FS, WAVELENGTH
    )
    assert ours.hr_bpm == pytest.approx(72.0, abs=0.5)
    assert paper.hr_bpm == pytest.approx(57.0, abs=1.0)


def phase_of(toward_mm: np.ndarray, noise_rad: float = 0.01, seed: int = 1) -> np.ndarray:
    """Phase of a chest displacement toward the radar [mm], with white phase noise [rad]."""
    rng = np.random.default_rng(seed)
    return -toward_mm * 1e-3 * 4 * np.pi / WAVELENGTH + noise_rad * rng.standard_normal(toward_mm.size)


def test_activevital_paper_hr_is_the_full_band_centroid_of_its_heart_spectrum() -> None:
    phase = chest_phase(noise_rad=0.05)
    result = ActiveVitalPaper().estimate(phase, FS, WAVELENGTH)
    refined, _ = hampel(np.diff(phase), 6, 3.0)
    freqs, heart, band = paper_heart_spectrum(refined, FS, algorithms.ChainParams())
    assert band == (0.8, 2.0)
    inside = (freqs >= 0.8) & (freqs <= 2.0)
    by_hand = 60.0 * np.sum(freqs[inside] * heart[inside]) / np.sum(heart[inside])
    assert result.hr_bpm == pytest.approx(by_hand, rel=1e-12)
    # and it is the literal formula, not a peak: the floor of the band pulls it toward 84 bpm
    assert result.hr_bpm - 72.0 > 1.0


def test_activevital_paper_takes_the_fundamental_where_ours_takes_the_harmonic_sum() -> None:
    """The paper's chain has no harmonic search: on a pulse-like heartbeat under a stronger lone line
    its centroid lies between the two lines, while ours finds the heart."""
    t = np.arange(int(20 * FS)) / FS
    heart = sum(a * np.cos(2 * np.pi * 1.2 * h * t) for h, a in ((1, 0.05), (2, 0.05), (3, 0.03)))
    phase = phase_of(2.5 * np.cos(2 * np.pi * 0.25 * t) + heart + 0.15 * np.cos(2 * np.pi * 0.95 * t))
    paper = ActiveVitalPaper().estimate(phase, FS, WAVELENGTH)
    assert 57.0 < paper.hr_bpm < 72.0 - 2.0
    assert ActiveVital().estimate(phase, FS, WAVELENGTH).hr_bpm == pytest.approx(72.0, abs=0.5)


def test_de_takes_the_period_not_twice_it_at_110_bpm_with_a_strong_second_harmonic() -> None:
    """110 bpm with its 2nd harmonic at half the fundamental's displacement (twice as strong after the
    second derivative) and a breathing harmonic at 0.9 Hz, whose period is close to 2T (55 bpm, inside
    the lag range): the autocorrelation's global maximum is at 2T, its first peak near it at T."""
    t = np.arange(int(20 * FS)) / FS
    f = 110.0 / 60.0
    heart = 0.08 * np.cos(2 * np.pi * f * t) + 0.04 * np.cos(2 * np.pi * 2 * f * t + 0.5)
    phase = phase_of(2.5 * np.cos(2 * np.pi * 0.3 * t) + 0.1 * np.cos(2 * np.pi * 0.9 * t + 1.0) + heart)
    result = SecondOrderDE().estimate(phase, FS, WAVELENGTH)
    assert result.hr_bpm == pytest.approx(110.0, abs=1.0)
    assert result.hr_quality_db is not None and result.hr_quality_db > 0.0
    # the old rule, the best peak of the lag range (peak_fraction 1), halves the rate
    assert SecondOrderDE(peak_fraction=1.0).estimate(phase, FS, WAVELENGTH).hr_bpm == pytest.approx(
        55.0, abs=1.0
    )


def test_first_periodic_lag_prefers_the_earliest_nearly_best_peak() -> None:
    lags = np.arange(40)
    acf = 0.9 * np.cos(2 * np.pi * lags / 11.0) * np.exp(-lags / 400.0)
    acf[22] = 0.95  # 2T slightly higher than T, as noise can make it
    assert int(np.argmax(acf[10:26])) + 10 == 22
    assert first_periodic_lag(acf, 10, 25, 0.8) == 11
    assert first_periodic_lag(acf, 10, 25, 0.99) == 22
    assert first_periodic_lag(-np.abs(acf), 10, 25, 0.8) is None
    with pytest.raises(ValueError):
        first_periodic_lag(acf, 0, 25, 0.8)


def test_scattering_model_keeps_a_heart_tone_on_a_breathing_multiple() -> None:
    """A heart at exactly 5 f_r (75 bpm at 15 / min): fitting 10 harmonics of f_r notches it; the model
    subtracts only the harmonics below the heart band (f_r, 2 f_r, 3 f_r < 0.8 Hz) and keeps it."""
    t = np.arange(int(20 * FS)) / FS
    breathing = sum(2.5 / k**2 * np.cos(2 * np.pi * 0.25 * k * t + k) for k in range(1, 4))
    heart = 0.1 * np.cos(2 * np.pi * 1.25 * t)
    assert breath_orders_below(0.25, 0.8, FS) == 3
    notched = subtract_harmonics(breathing + heart, FS, 0.25, harmonics=10)
    assert np.std(notched) < 0.1 * np.std(heart)
    phase = phase_of(breathing + heart)
    rows = np.stack([5.0 * np.exp(1j * phase)] * 3)
    result = ScatteringModel().estimate(phase, FS, WAVELENGTH, neighbour_signals=rows)
    assert result.hr_bpm == pytest.approx(75.0, abs=1.0)
    assert result.br_bpm == pytest.approx(15.0, abs=0.5)


def test_co_phased_sum_adds_bins_that_see_the_same_motion() -> None:
    rng = np.random.default_rng(3)
    motion = np.exp(1j * 2.0 * np.sin(np.linspace(0, 12, 300)))
    offsets = np.array([0.0, 2.5, -1.0])
    rows = np.array([1.0, 0.5, 0.8])[:, None] * np.exp(1j * offsets)[:, None] * motion
    rows += 0.01 * (rng.standard_normal(rows.shape) + 1j * rng.standard_normal(rows.shape))
    combined = co_phased_sum(rows, reference=0)
    # every bin turned onto the reference: amplitudes add (1 + 0.5 + 0.8) and the motion is kept
    np.testing.assert_allclose(np.abs(combined), 2.3, atol=0.05)
    np.testing.assert_allclose(np.angle(combined * motion.conj()), 0.0, atol=0.03)


def test_ti_filters_carry_their_state_from_one_window_to_the_next() -> None:
    """Two overlapping windows (20 s, the second 2 s later) filtered by a running TI equal one long
    causal filtering of the whole 22 s; without stamps each window restarts from rest."""
    t = np.arange(int(22 * FS)) / FS
    phase = phase_of(2.5 * np.cos(2 * np.pi * 0.25 * t) + 0.1 * np.cos(2 * np.pi * 1.2 * t))
    stamps = np.round(t * 1e9).astype(np.int64)
    first, second = slice(0, 400), slice(40, 440)
    ti = TI()
    ti.filtered(phase[first], FS, stamps[first])
    breath, heart = ti.filtered(phase[second], FS, stamps[second])

    difference = np.diff(phase, prepend=phase[0])
    long_heart = sosfilt(butter_bandpass((0.8, 4.0), FS, 4), difference)
    long_breath = sosfilt(butter_bandpass((0.1, 0.5), FS, 2), difference)
    np.testing.assert_allclose(heart, long_heart[second], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(breath, long_breath[second], rtol=1e-9, atol=1e-12)

    restarted = TI().filtered(phase[second], FS)[1]
    assert np.max(np.abs(restarted[:40] - long_heart[second][:40])) > 0.1 * np.max(np.abs(long_heart))
    # a reset, or a window that does not continue the last one, restarts the filters too
    ti.reset()
    np.testing.assert_allclose(ti.filtered(phase[second], FS, stamps[second])[1], restarted)
    gap = TI()
    gap.filtered(phase[:40], FS, stamps[:40])
    np.testing.assert_allclose(gap.filtered(phase[second], FS, stamps[second])[1], restarted)


def test_continuation_start_finds_the_new_frames() -> None:
    seen = np.arange(0, 400) * 50
    assert continuation_start(seen, np.arange(40, 440) * 50) == 360
    assert continuation_start(seen, np.arange(400, 800) * 50) is None  # no overlap: a gap
    assert continuation_start(seen, np.arange(40, 440) * 50 + 1) is None  # other frames
    assert continuation_start(None, seen) is None


def test_a_masked_burst_leaves_the_autocorrelation_rate_of_the_rest() -> None:
    """A 72 bpm beat with a 2 s burst 30 times as strong (a body movement): left in, the burst's own
    correlation dominates; masked, the beat's period and a high confidence come back."""
    t = np.arange(int(20 * FS)) / FS
    x = np.cos(2 * np.pi * 1.2 * t) + 0.05 * np.random.default_rng(4).standard_normal(t.size)
    burst = (t > 9.0) & (t < 11.0)
    x[burst] += 30.0 * np.sin(2 * np.pi * 0.9 * t[burst])
    weights = burst_mask(x, FS, 3.0)
    assert weights[burst].sum() == 0 and weights.mean() > 0.7
    masked_hr, masked_q = autocorrelation_rate(x, FS, 48.0, 120.0, weights=weights)
    _, plain_q = autocorrelation_rate(x, FS, 48.0, 120.0)
    assert masked_hr == pytest.approx(72.0, abs=0.5)
    assert masked_q > 10.0 and (plain_q is None or plain_q < masked_q - 6.0)
    # no burst: the mask keeps every sample and the rate is unchanged
    clean = np.cos(2 * np.pi * 1.2 * t)
    assert burst_mask(clean, FS, 3.0).all()


def test_ours_finds_a_weak_heart_under_slow_harmonic_rich_breathing_the_paper_centroid_misses() -> None:
    """8 / min breathing (rate swinging +-10 %) with 15 harmonics falling as 1/k^2 fills the heart band
    with respiration lines; a 0.12 mm heartbeat at 66 bpm with its 2nd harmonic at -6 dB: the
    autocorrelation of the second derivative finds it, the full-band centroid sits near 78 bpm."""
    t = np.arange(int(20 * FS)) / FS
    breath_hz = 8.0 / 60.0 * (1.0 + 0.1 * np.sin(2 * np.pi * t / 13.0))
    psi = 2 * np.pi * np.cumsum(breath_hz) / FS
    breathing = sum(4.0 / k**2 * np.cos(k * psi + k) for k in range(1, 16))
    heart = 0.06 * np.cos(2 * np.pi * 1.1 * t) + 0.03 * np.cos(2 * np.pi * 2.2 * t + 1.0)
    phase = phase_of(breathing + heart, noise_rad=0.02)
    ours = ActiveVital().estimate(phase, FS, WAVELENGTH)
    assert ours.hr_bpm == pytest.approx(66.0, abs=1.0)
    assert ours.hr_quality_db is not None and ours.hr_quality_db > hr_quality_threshold(
        "activevital", hr_bpm=ours.hr_bpm
    )
    assert abs(ActiveVitalPaper().estimate(phase, FS, WAVELENGTH).hr_bpm - 66.0) > 8.0


def test_our_heart_branch_keeps_the_systolic_peaks_the_breathing_branch_filter_clips() -> None:
    """The Hampel filter at tau 3 takes the beat's velocity peaks for impulses; the heart branch's tau 8
    keeps them, and the breathing branch (tau 3) is the same either way."""
    t = np.arange(int(20 * FS)) / FS
    breathing_mm = 2.0 * np.cos(2 * np.pi * 0.25 * t)
    beats = np.arange(0.3, 20.0, 0.8)  # 75 bpm, a 0.3 mm systolic bump of 60 ms sigma per beat
    heart_mm = 0.3 * np.exp(-((t[:, None] - beats[None, :]) ** 2) / (2 * 0.06**2)).sum(axis=1)
    phase = phase_of(breathing_mm + heart_mm, noise_rad=0.005)
    replaced = {tau: hampel(np.diff(phase), 6, tau)[1] for tau in (3.0, 8.0)}
    assert replaced[3.0].sum() >= 0.8 * beats.size  # about one sample per beat clipped at tau 3
    assert replaced[8.0].sum() <= 2
    ours = ActiveVital().estimate(phase, FS, WAVELENGTH)
    clipped = ActiveVital(heart_hampel_threshold=3.0).estimate(phase, FS, WAVELENGTH)
    assert ours.br_bpm == clipped.br_bpm
    np.testing.assert_array_equal(ours.breath_peak_times_s, clipped.breath_peak_times_s)
    assert ours.hr_bpm == pytest.approx(75.0, abs=1.5)
    # the beat the heart branch times is the one the chest made, not one with its peaks cut off: its
    # waveform follows the true one closer and its periodicity is clearer
    truth_mm = band_limited_waveform(heart_mm * 1e-3, FS, 0.8, 2.0) * 1e3
    error = {k: np.sqrt(np.mean((r.heart_mm - truth_mm) ** 2)) for k, r in (("ours", ours), ("3", clipped))}
    assert error["ours"] < 0.5 * error["3"]
    assert ours.hr_quality_db > clipped.hr_quality_db + 6.0
