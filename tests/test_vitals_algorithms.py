"""The five vitals algorithms on an analytic chest phase, and the registry."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.common.errors import ConfigError
from activevital.services.vitals import algorithms
from activevital.services.vitals.algorithms.activevital import (
    ActiveVital,
    choose_heart_peak,
    on_breath_harmonic,
)
from activevital.services.vitals.algorithms.scattering import subtract_harmonics
from activevital.services.vitals.algorithms.second_order_de import second_derivative
from activevital.services.vitals.algorithms.ti import remove_impulses

FS = 20.0
WAVELENGTH = 4.96e-3


def chest_phase(seconds: float = 20.0, seed: int = 0, noise_rad: float = 0.05) -> np.ndarray:
    """Phase of a chest moving toward the radar: 15 / min, 5 mm p-p; 72 bpm, 0.3 mm p-p; white noise."""
    t = np.arange(int(seconds * FS)) / FS
    toward = 2.5e-3 * np.cos(2 * np.pi * 0.25 * t) + 0.15e-3 * np.cos(2 * np.pi * 1.2 * t)
    rng = np.random.default_rng(seed)
    return -toward * 4 * np.pi / WAVELENGTH + noise_rad * rng.standard_normal(t.size)


def test_registry_lists_five_and_refuses_unknown_names() -> None:
    assert algorithms.names() == ["activevital", "second-order-de", "bandpass", "scattering-model", "ti"]
    with pytest.raises(ConfigError, match="activevital, second-order-de"):
        algorithms.get("music")


@pytest.mark.parametrize("name", ["activevital", "second-order-de", "bandpass", "scattering-model", "ti"])
def test_each_algorithm_finds_hr_and_br(name: str) -> None:
    phase = chest_phase()
    algorithm = algorithms.get(name)
    assert isinstance(algorithm, algorithms.Algorithm) and algorithm.name == name
    result = algorithm.estimate(phase, FS, WAVELENGTH, bin_signal=5.0 * np.exp(1j * phase))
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
    ours = ActiveVital(params=params).estimate(phase, FS, WAVELENGTH)
    paper = ActiveVital(params=params, heart_harmonics=1).estimate(phase, FS, WAVELENGTH)
    assert ours.hr_bpm == pytest.approx(72.0, abs=0.5)
    assert paper.hr_bpm == pytest.approx(57.0, abs=1.0)
