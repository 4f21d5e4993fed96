"""Second-order differential enhancement (Xiong et al., IEEE TIM 69(9):7108, 2020) as we reconstruct it."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.signal import detrend, sosfiltfilt

from ..dsp.spectrum import magnitude_spectrum, parabolic_peak
from ..quality import peak_to_floor_db
from .bandpass import bandpass_breath, butter_bandpass
from .base import AlgorithmResult, ChainParams, band_within_nyquist, check_inputs

__all__ = ["SecondOrderDE", "second_derivative"]

# Noise-robust second-derivative stencil over 7 points (Holoborodko's form):
# [(x_{k+3} + x_{k-3}) + 2 (x_{k+2} + x_{k-2}) - (x_{k+1} + x_{k-1}) - 4 x_k] / (16 T^2).
# The note writes it with the opposite sign, which gives -x'' on a parabola; the sign does not change
# an autocorrelation, but the function should return the derivative it is named after.
_STENCIL = np.array([1.0, 2.0, -1.0, -4.0, -1.0, 2.0, 1.0]) / 16.0


def second_derivative(x: np.ndarray, fs: float) -> np.ndarray:
    """Second derivative by the 7-point noise-robust stencil [A: from a public re-implementation].

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,), M >= 7.
    fs : float
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        [units of x per s^2], shape (M - 6,) (valid part only).
    """
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs}")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 7:
        raise ValueError(f"x must be 1-D with at least 7 samples, got shape {x.shape}")
    return np.convolve(x, _STENCIL, mode="valid") * fs * fs


@dataclass(frozen=True)
class SecondOrderDE:
    """HR from the autocorrelation of the second derivative of chest displacement.

    [S] (abstract only): differentiation boosts heartbeat harmonics against respiration-harmonic
    interference; HR by autocorrelation-based periodicity extraction on sliding windows.
    [A] steps: displacement ``λφ/(4π)``, linear detrend; the 7-point stencil above; zero-phase
    4th-order Butterworth 0.8–4.0 Hz (harmonics kept); normalised autocorrelation; the best lag in
    [60/120, 60/48] s with parabolic interpolation (one lag is 4.3 bpm at 20 Hz, so interpolation is
    required). BR and breath peaks come from the band-pass branch (:class:`~.bandpass.Bandpass`) [A].
    HR quality: peak-to-floor of the derivative's spectrum at the found rate, in the heart band [A].
    """

    params: ChainParams = field(default_factory=ChainParams)
    name: str = "second-order-de"
    de_band_hz: tuple[float, float] = (0.8, 4.0)
    min_bpm: float = 48.0
    max_bpm: float = 120.0

    def estimate(
        self,
        phase: np.ndarray,
        fs_hz: float,
        wavelength_m: float,
        *,
        bin_signal: np.ndarray | None = None,
        neighbour_signals: np.ndarray | None = None,
    ) -> AlgorithmResult:
        """Estimate HR by autocorrelation; see :class:`~.base.Algorithm` for inputs."""
        p = self.params
        phase = check_inputs(phase, fs_hz, wavelength_m)
        away_m = detrend(phase * (wavelength_m / (4.0 * np.pi)))
        band = band_within_nyquist(self.de_band_hz, fs_hz)
        accel = sosfiltfilt(butter_bandpass(band, fs_hz, 4), second_derivative(away_m, fs_hz))
        centred = accel - accel.mean()
        full = np.correlate(centred, centred, mode="full")[centred.size - 1 :]
        hr = hr_quality = None
        lo = int(np.ceil(fs_hz * 60.0 / self.max_bpm))
        hi = int(np.floor(fs_hz * 60.0 / self.min_bpm))
        if full[0] > 0 and hi < full.size - 1 and lo < hi:
            normalised = full / full[0]
            lag = lo + int(np.argmax(normalised[lo : hi + 1]))
            fractional, _ = parabolic_peak(normalised, lag)
            hr = 60.0 * fs_hz / fractional
            heart_band = band_within_nyquist(p.heart_band_hz, fs_hz)
            freqs, spectrum = magnitude_spectrum(centred, fs_hz, p.nfft)
            hr_quality = peak_to_floor_db(
                freqs, spectrum, *heart_band, hr / 60.0, exclude_hz=p.quality_exclude_hz
            )

        toward_m = -detrend(phase) * (wavelength_m / (4.0 * np.pi))
        br, br_quality, peaks, breath_mm = bandpass_breath(toward_m, fs_hz, p)
        heart_mm = (
            sosfiltfilt(butter_bandpass(band_within_nyquist(p.heart_band_hz, fs_hz), fs_hz, 4), toward_m)
            * 1e3
        )
        return AlgorithmResult(hr, br, peaks, hr_quality, br_quality, breath_mm, heart_mm)
