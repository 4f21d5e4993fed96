"""Second-order differential enhancement (Xiong et al., IEEE TIM 69(9):7108, 2020) as we reconstruct it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import detrend, sosfiltfilt

from ..dsp.spectrum import parabolic_peak
from .bandpass import bandpass_breath, butter_bandpass
from .base import AlgorithmResult, ChainParams, band_within_nyquist, check_inputs

__all__ = [
    "SecondOrderDE",
    "autocorrelation_peaks",
    "autocorrelation_rate",
    "burst_mask",
    "first_periodic_lag",
    "second_derivative",
]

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


def autocorrelation_peaks(acf: np.ndarray, lo: int, hi: int) -> np.ndarray:
    """The lags in ``[lo, hi]`` where ``acf`` has a local maximum above zero (a lower neighbour on each
    side, the lag just outside the range counting as one) [A], ascending; ``1 <= lo <= hi < len - 1``."""
    lags = np.arange(lo, hi + 1)
    return lags[(acf[lags] > acf[lags - 1]) & (acf[lags] >= acf[lags + 1]) & (acf[lags] > 0)]


def first_periodic_lag(acf: np.ndarray, lo: int, hi: int, fraction: float) -> int | None:
    """The first local maximum of ``acf`` in lags ``[lo, hi]`` that reaches ``fraction`` of their maximum.

    A heartbeat of period T correlates with itself at T, 2T, 3T ...; with a strong 2nd harmonic the
    peaks at T and 2T are nearly equal, so the global maximum of the lag range picks 2T (half the rate)
    about as often as T. Taking the earliest peak that is nearly as high as the best one (the rule of
    autocorrelation pitch trackers) returns T [A]. A local maximum needs a lower neighbour on each side;
    one at the range's edge counts only if the lag just outside the range is lower.

    Parameters
    ----------
    acf : numpy.ndarray
        Normalised autocorrelation, lag 0 first, shape (L,).
    lo, hi : int
        Lag range [samples], ``1 <= lo <= hi < L - 1``.
    fraction : float
        (0, 1]: how close to the range's maximum the chosen peak must come.

    Returns
    -------
    int or None
        The lag [samples]; None when the range holds no local maximum above zero.
    """
    if not 1 <= lo <= hi < acf.size - 1:
        raise ValueError(f"lag range [{lo}, {hi}] must lie inside 1 .. {acf.size - 2}")
    if not 0 < fraction <= 1:
        raise ValueError(f"fraction must be in (0, 1], got {fraction}")
    peaks = autocorrelation_peaks(acf, lo, hi)
    if peaks.size == 0:
        return None
    best = float(acf[peaks].max())
    return int(peaks[np.flatnonzero(acf[peaks] >= fraction * best)[0]])


def burst_mask(x: np.ndarray, fs: float, ratio: float, block_s: float = 1.0) -> np.ndarray:
    """Weights 0 over the bursts of ``x`` (body movement), 1 elsewhere [A], shape of ``x``.

    ``x`` is cut into blocks of ``block_s``; a block whose RMS exceeds ``ratio`` times the median block
    RMS is a burst, and it is masked together with half a block on each side (the zero-phase band-pass
    before spreads a transient over its neighbours). A trailing partial block follows the last block.
    """
    if not fs > 0 or not ratio > 0 or not block_s > 0:
        raise ValueError("need fs, ratio and block_s > 0")
    block = max(2, round(block_s * fs))
    count = x.size // block
    weights = np.ones(x.size)
    if count < 3:
        return weights
    rms = np.sqrt(np.mean(x[: count * block].reshape(count, block) ** 2, axis=1))
    bursts = np.flatnonzero(rms > ratio * np.median(rms))
    for index in bursts:
        stop = x.size if index == count - 1 else (index + 1) * block + block // 2
        weights[max(0, index * block - block // 2) : stop] = 0.0
    return weights


def autocorrelation_rate(
    x: np.ndarray,
    fs: float,
    min_bpm: float,
    max_bpm: float,
    *,
    fraction: float = 0.8,
    weights: np.ndarray | None = None,
    revise_lag: Callable[[np.ndarray, int, int, int], int] | None = None,
) -> tuple[float | None, float | None]:
    """Rate of the periodicity of ``x`` by its normalised autocorrelation [A], and its confidence.

    The period is the first autocorrelation peak within the lags of ``[min_bpm, max_bpm]`` that reaches
    ``fraction`` of the highest peak there (:func:`first_periodic_lag`), refined by a parabola through
    its three lags. Confidence: the normalised autocorrelation r at that lag as ``20 log10(r / (1 - r))``
    [dB] (periodic over aperiodic amplitude; r = 0.5 gives 0 dB, 0.7 gives 7.4 dB).

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,), e.g. a band-passed second derivative of chest displacement.
    fs : float
        Sample rate [Hz].
    min_bpm, max_bpm : float
        Rates searched [per minute].
    fraction : float
        See :func:`first_periodic_lag`.
    weights : numpy.ndarray, optional
        0/1 per sample, shape (M,): samples with weight 0 are left out (e.g. :func:`burst_mask`); each
        lag's sum is divided by the number of sample pairs it kept, so a masked stretch neither adds
        nor removes correlation. Lags with fewer than a fifth of the kept samples as pairs count as 0.
    revise_lag : callable, optional
        ``revise_lag(acf, lag, lo, hi)`` returns the lag to use instead of the chosen one (a lag of the
        range ``[lo, hi]``), e.g. half of it when the chosen one is a subharmonic; the refinement and the
        confidence are taken there.

    Returns
    -------
    rate_bpm, quality_db : float or None
        None when the lag range does not fit in ``x`` or holds no peak.
    """
    if not fs > 0 or not 0 < min_bpm < max_bpm:
        raise ValueError("need fs > 0 and 0 < min_bpm < max_bpm")
    centred = np.asarray(x, dtype=np.float64) - np.mean(x)
    full = np.correlate(centred, centred, mode="full")[centred.size - 1 :]
    if weights is not None and 0 < weights.sum() < weights.size:
        if weights.shape != centred.shape:
            raise ValueError(f"weights shape {weights.shape} differs from x {centred.shape}")
        kept = centred * weights
        pairs = np.correlate(weights, weights, mode="full")[weights.size - 1 :]
        sums = np.correlate(kept, kept, mode="full")[kept.size - 1 :]
        full = np.where(pairs > 0.2 * weights.sum(), sums / np.maximum(pairs, 1.0), 0.0) * weights.size
    lo = max(int(np.ceil(fs * 60.0 / max_bpm)), 1)
    hi = int(np.floor(fs * 60.0 / min_bpm))
    if not full[0] > 0 or hi >= full.size - 1 or lo >= hi:
        return None, None
    normalised = full / full[0]
    lag = first_periodic_lag(normalised, lo, hi, fraction)
    if lag is None:
        return None, None
    if revise_lag is not None:
        lag = revise_lag(normalised, lag, lo, hi)
    fractional, height = parabolic_peak(normalised, lag)
    r = min(height, 1.0 - 1e-9)
    return 60.0 * fs / fractional, (float(20.0 * np.log10(r / (1.0 - r))) if r > 0 else None)


@dataclass(frozen=True)
class SecondOrderDE:
    """HR from the autocorrelation of the second derivative of chest displacement (Xiong et al. [2.12.2]).

    [S] (the abstract of ``2.12.2``, the paper's citation key): a differential operation boosts the
    heartbeat, and its higher harmonics most, against respiration-harmonic interference; HR comes from
    autocorrelation-based periodicity extraction on sliding windows. [A] steps: displacement
    ``lambda phi / (4 pi)``, linear detrend; the 7-point noise-robust second-derivative stencil above
    (from a public re-implementation); zero-phase 4th-order Butterworth 0.8-4.0 Hz (harmonics kept);
    normalised autocorrelation; the period is the FIRST autocorrelation peak in the lags of
    [48, 120] bpm that reaches ``peak_fraction`` of the highest peak there (:func:`first_periodic_lag`;
    the global maximum took 2T for hearts above 96 bpm, whose 2T still lies in the range), refined by
    a parabola through its three lags (one lag is 4.3 bpm at 72 bpm and 20 Hz). BR and breath peaks come
    from the band-pass branch (:class:`~.bandpass.Bandpass`) [A].
    HR quality [A]: the autocorrelation's natural confidence, the normalised autocorrelation at the
    chosen lag (1 for a perfectly periodic signal), as ``20 log10(r / (1 - r))`` [dB] (an amplitude
    ratio of periodic to aperiodic part; r = 0.7 gives 7.4 dB); None for r <= 0.
    """

    params: ChainParams = field(default_factory=ChainParams)
    name: str = "second-order-de"
    de_band_hz: tuple[float, float] = (0.8, 4.0)
    min_bpm: float = 48.0
    max_bpm: float = 120.0
    peak_fraction: float = 0.8
    """[-] the first autocorrelation peak at least this fraction of the highest is the period [A]"""

    def estimate(
        self,
        phase: np.ndarray,
        fs_hz: float,
        wavelength_m: float,
        *,
        bin_signal: np.ndarray | None = None,
        neighbour_signals: np.ndarray | None = None,
        stamps_ns: np.ndarray | None = None,
    ) -> AlgorithmResult:
        """Estimate HR by autocorrelation; see :class:`~.base.Algorithm` for inputs."""
        p = self.params
        phase = check_inputs(phase, fs_hz, wavelength_m)
        away_m = detrend(phase * (wavelength_m / (4.0 * np.pi)))
        band = band_within_nyquist(self.de_band_hz, fs_hz)
        accel = sosfiltfilt(butter_bandpass(band, fs_hz, 4), second_derivative(away_m, fs_hz))
        hr, hr_quality = autocorrelation_rate(
            accel, fs_hz, self.min_bpm, self.max_bpm, fraction=self.peak_fraction
        )

        toward_m = -detrend(phase) * (wavelength_m / (4.0 * np.pi))
        br, br_quality, peaks, breath_mm = bandpass_breath(toward_m, fs_hz, p)
        heart_mm = (
            sosfiltfilt(butter_bandpass(band_within_nyquist(p.heart_band_hz, fs_hz), fs_hz, 4), toward_m)
            * 1e3
        )
        return AlgorithmResult(hr, br, peaks, hr_quality, br_quality, breath_mm, heart_mm)

    def reset(self) -> None:
        """Nothing to forget: every window stands alone."""
