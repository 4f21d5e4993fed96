"""Slow-time spectra: magnitude spectrum, FIR band responses, Gaussian smoothing, centroids, peaks."""

from __future__ import annotations

from functools import lru_cache
from typing import Literal

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import firwin

__all__ = [
    "CentroidMode",
    "band_limited_waveform",
    "fir_band_response",
    "gaussian_smooth",
    "harmonic_level_db",
    "harmonic_sum",
    "harmonic_terms",
    "magnitude_spectrum",
    "parabolic_peak",
    "spectral_centroid",
    "spectral_peaks",
]

CentroidMode = Literal["fullband", "local", "floor"]


def _check_fs(fs: float) -> None:
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs}")


def _check_band(fs: float, low_hz: float, high_hz: float) -> None:
    _check_fs(fs)
    if not 0 <= low_hz < high_hz <= fs / 2:
        raise ValueError(f"band [{low_hz}, {high_hz}] Hz must satisfy 0 <= low < high <= fs/2 = {fs / 2}")


def magnitude_spectrum(
    x: np.ndarray, fs: float, nfft: int = 4096, *, window: str = "hann", detrend: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided magnitude spectrum ``|FFT(w * x)|`` of a real slow-time signal [P]; Hann, zero-padded [A].

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,), M >= 2.
    fs : float
        Sample rate [Hz].
    nfft : int
        FFT length (zero padding) [samples]; raised to M when smaller.
    window : {"hann", "boxcar"}
        Taper applied before the FFT.
    detrend : bool
        Remove the mean first, so the DC line does not leak into the respiration band.

    Returns
    -------
    freqs : numpy.ndarray
        [Hz], shape (nfft // 2 + 1,).
    magnitude : numpy.ndarray
        [units of x], same shape.
    """
    _check_fs(fs)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 2:
        raise ValueError(f"x must be 1-D with at least 2 samples, got shape {x.shape}")
    if detrend:
        x = x - x.mean()
    if window == "hann":
        x = x * np.hanning(x.size)
    elif window != "boxcar":
        raise ValueError(f"window must be 'hann' or 'boxcar', got {window!r}")
    nfft = max(int(nfft), x.size)
    return np.fft.rfftfreq(nfft, 1.0 / fs), np.abs(np.fft.rfft(x, nfft))


def harmonic_level_db(
    x: np.ndarray,
    fs: float,
    f0_hz: float,
    order: int,
    *,
    half_width_hz: float = 0.03,
    nfft: int = 4096,
) -> float | None:
    """[dB] the line at ``order`` times ``f0_hz`` against the line at ``f0_hz`` in the magnitude spectrum
    of ``x`` (:func:`magnitude_spectrum`, Hann, mean removed) [A].

    Each line is the spectrum's highest value within ``half_width_hz`` of ``f0_hz`` and within
    ``order * half_width_hz`` of ``order * f0_hz`` (a rate that wanders by a share over the window
    spreads its harmonics by that share of their frequency). None when ``order * f0_hz`` plus its
    half width is past the Nyquist frequency, ``f0_hz`` is not positive, ``order`` is below 2 or the line
    at ``f0_hz`` is zero.

    A pulse train (a heartbeat) has harmonics of its own at a set level below its fundamental; a line
    that is itself the k-th harmonic of a slower periodicity (a breath's) has at ``order`` times its
    frequency only that periodicity's ``order * k``-th harmonic, which falls steeply with its order
    (1/k^3 for a breath smooth to its first derivative), and the noise.
    """
    _check_fs(fs)
    if order < 2 or not f0_hz > 0 or half_width_hz <= 0:
        return None
    high_hz = order * (f0_hz + half_width_hz)
    if high_hz >= fs / 2.0:
        return None
    freqs, magnitude = magnitude_spectrum(x, fs, nfft)

    def line(centre_hz: float, half_hz: float) -> float:
        near = np.abs(freqs - centre_hz) <= half_hz
        return float(magnitude[near].max()) if near.any() else 0.0

    fundamental = line(f0_hz, half_width_hz)
    if fundamental <= 0.0:
        return None
    harmonic = line(order * f0_hz, order * half_width_hz)
    return 20.0 * float(np.log10(max(harmonic, 1e-300) / fundamental))


@lru_cache(maxsize=64)
def _fir_response_cached(fs: float, low_hz: float, high_hz: float, numtaps: int, nfft: int) -> np.ndarray:
    taps = firwin(numtaps, [low_hz, high_hz], pass_zero=False, fs=fs, window="hamming")
    response = np.abs(np.fft.rfft(taps, nfft))
    response.setflags(write=False)
    return response


def fir_band_response(fs: float, low_hz: float, high_hz: float, numtaps: int, nfft: int) -> np.ndarray:
    """Magnitude response ``|H(f)|`` of a Hamming-window FIR band-pass on the rFFT grid of ``nfft`` [A].

    Parameters
    ----------
    fs : float
        Sample rate [Hz].
    low_hz, high_hz : float
        Pass band edges [Hz] (the -6 dB points of the windowed design).
    numtaps : int
        Filter length [taps], odd.
    nfft : int
        FFT grid length; the result has ``nfft // 2 + 1`` points.

    Returns
    -------
    numpy.ndarray
        [-], read-only, cached per argument set.
    """
    _check_band(fs, low_hz, high_hz)
    if numtaps < 3 or numtaps % 2 == 0:
        raise ValueError(f"numtaps must be odd and >= 3, got {numtaps}")
    return _fir_response_cached(float(fs), float(low_hz), float(high_hz), int(numtaps), int(nfft))


def gaussian_smooth(spectrum: np.ndarray, df_hz: float, sigma_hz: float, *, axis: int = -1) -> np.ndarray:
    """Gaussian smoothing of a spectrum along frequency, kernel sigma ``sigma_hz`` [Hz] [P, A].

    ``sigma_hz <= 0`` returns a copy unchanged. Edges are reflected.
    """
    if df_hz <= 0:
        raise ValueError(f"df_hz must be positive, got {df_hz}")
    spectrum = np.asarray(spectrum, dtype=np.float64)
    if sigma_hz <= 0:
        return spectrum.copy()
    return gaussian_filter1d(spectrum, sigma_hz / df_hz, axis=axis, mode="reflect")


def band_limited_waveform(
    x: np.ndarray, fs: float, low_hz: float, high_hz: float, *, transition_hz: float = 0.05
) -> np.ndarray:
    """Zero-phase band-pass of one window by spectral masking with raised-cosine edges [A].

    A time-domain FIR of the lengths the note gives (401 taps = 20 s) is as long as the window itself,
    so inside one window the band is applied in the frequency domain instead: the signal is linearly
    detrended, mirrored on both ends (to avoid a wrap-around step), transformed, multiplied by a mask
    that is 1 in ``[low, high]`` and falls to 0 over ``transition_hz`` outside it, and transformed back.

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,), M >= 4.
    fs : float
        Sample rate [Hz].
    low_hz, high_hz : float
        Pass band [Hz].
    transition_hz : float
        Width of each raised-cosine edge [Hz].

    Returns
    -------
    numpy.ndarray
        float64, shape (M,).
    """
    _check_band(fs, low_hz, high_hz)
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or x.size < 4:
        raise ValueError(f"x must be 1-D with at least 4 samples, got shape {x.shape}")
    m = x.size
    t = np.arange(m)
    slope, intercept = np.polyfit(t, x, 1)
    residual = x - (slope * t + intercept)
    extended = np.concatenate((residual[::-1], residual, residual[::-1]))
    freqs = np.fft.rfftfreq(extended.size, 1.0 / fs)
    mask = np.zeros_like(freqs)
    inside = (freqs >= low_hz) & (freqs <= high_hz)
    mask[inside] = 1.0
    if transition_hz > 0:
        below = (freqs < low_hz) & (freqs > low_hz - transition_hz)
        mask[below] = 0.5 + 0.5 * np.cos(np.pi * (low_hz - freqs[below]) / transition_hz)
        above = (freqs > high_hz) & (freqs < high_hz + transition_hz)
        mask[above] = 0.5 + 0.5 * np.cos(np.pi * (freqs[above] - high_hz) / transition_hz)
    filtered = np.fft.irfft(np.fft.rfft(extended) * mask, extended.size)
    return filtered[m : 2 * m]


def parabolic_peak(values: np.ndarray, index: int) -> tuple[float, float]:
    """Vertex of the parabola through ``values[index-1:index+2]``: (fractional index, height) [A].

    At the ends of the array the sample itself is returned.
    """
    if not 0 <= index < values.size:
        raise ValueError(f"index {index} outside an array of {values.size}")
    if index == 0 or index == values.size - 1:
        return float(index), float(values[index])
    left, centre, right = float(values[index - 1]), float(values[index]), float(values[index + 1])
    denominator = left - 2.0 * centre + right
    if denominator >= 0:
        return float(index), centre
    offset = 0.5 * (left - right) / denominator
    offset = min(max(offset, -0.5), 0.5)
    return index + offset, centre - 0.25 * (left - right) * offset


def spectral_peaks(freqs: np.ndarray, spectrum: np.ndarray, low_hz: float, high_hz: float) -> np.ndarray:
    """Indices of the local maxima of ``spectrum`` inside ``[low_hz, high_hz]``, highest first.

    A band edge sample counts as a maximum only when the spectrum falls away from it inside the band
    and rises beyond it, i.e. never; a monotonic band therefore returns no peak.
    """
    if freqs.shape != spectrum.shape:
        raise ValueError("freqs and spectrum must have the same shape")
    inside = np.flatnonzero((freqs >= low_hz) & (freqs <= high_hz))
    if inside.size < 3:
        return np.zeros(0, dtype=np.int64)
    lo, hi = inside[0], inside[-1]
    lo_ext, hi_ext = max(lo - 1, 0), min(hi + 1, spectrum.size - 1)
    segment = spectrum[lo_ext : hi_ext + 1]
    core = segment[1:-1]
    is_peak = (core > segment[:-2]) & (core >= segment[2:])
    indices = np.flatnonzero(is_peak) + lo_ext + 1
    indices = indices[(indices >= lo) & (indices <= hi)]
    return indices[np.argsort(-spectrum[indices], kind="stable")]


def spectral_centroid(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    low_hz: float,
    high_hz: float,
    *,
    mode: CentroidMode = "local",
    peak_index: int | None = None,
    local_half_width_hz: float = 0.1,
) -> float | None:
    """Energy-weighted mean frequency ``sum f P / sum P`` in a band [P], in one of three modes [A].

    Parameters
    ----------
    freqs, spectrum : numpy.ndarray
        [Hz] and magnitude, same 1-D shape.
    low_hz, high_hz : float
        The band [Hz].
    mode : {"fullband", "local", "floor"}
        ``fullband``: the paper's formula over the whole band (biased toward the band centre when the
        spectrum has a floor). ``local``: only ``peak ± local_half_width_hz``. ``floor``: the whole
        band after subtracting the band's median (negative values clipped to 0).
    peak_index : int, optional
        Centre of the ``local`` mode; default the band maximum.
    local_half_width_hz : float
        Half width of the ``local`` interval [Hz].

    Returns
    -------
    float or None
        [Hz]; None when the band holds no energy.
    """
    if freqs.shape != spectrum.shape or freqs.ndim != 1:
        raise ValueError("freqs and spectrum must be 1-D and of the same shape")
    band = (freqs >= low_hz) & (freqs <= high_hz)
    if not band.any():
        raise ValueError(f"band [{low_hz}, {high_hz}] Hz holds no frequency of the grid")
    weights = np.where(band, spectrum, 0.0)
    if mode == "local":
        if peak_index is None:
            peak_index = int(np.argmax(weights))
        centre = freqs[peak_index]
        weights = np.where(np.abs(freqs - centre) <= local_half_width_hz, weights, 0.0)
    elif mode == "floor":
        weights = np.clip(weights - np.median(spectrum[band]), 0.0, None) * band
    elif mode != "fullband":
        raise ValueError(f"mode must be 'fullband', 'local' or 'floor', got {mode!r}")
    total = float(weights.sum())
    if not total > 0:
        return None
    return float((freqs * weights).sum() / total)


def harmonic_terms(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    band_hz: tuple[float, float],
    harmonics: int,
    *,
    fundamental: np.ndarray | None = None,
) -> np.ndarray:
    """Floor-normalised harmonic terms ``S(h f) / floor_h`` of candidate fundamentals ``f`` [A].

    Parameters
    ----------
    freqs : numpy.ndarray
        [Hz], uniform grid from 0, shape (F,).
    spectrum : numpy.ndarray
        Magnitude on ``freqs``, shape (F,).
    band_hz : tuple of float
        [Hz] band of the candidate fundamentals.
    harmonics : int
        Harmonics H, >= 1.
    fundamental : numpy.ndarray, optional
        Replaces ``spectrum`` for the first term (e.g. the band-passed spectrum), shape (F,).

    Returns
    -------
    numpy.ndarray
        [-] shape (H, F); row ``h - 1`` is harmonic h, zero outside ``band_hz``.

    Harmonic h is read from ``spectrum`` at ``h f`` and divided by the median of ``spectrum`` over its
    own band ``h * band_hz`` (the first difference raises the noise floor with frequency, so raw
    magnitudes would let the highest harmonic dominate): a term near 1 is the floor, i.e. no evidence.
    Rows of harmonics above the grid, or whose band floor is zero, stay zero.
    """
    if freqs.shape != spectrum.shape or freqs.ndim != 1:
        raise ValueError("freqs and spectrum must be 1-D and of the same shape")
    if fundamental is not None and fundamental.shape != spectrum.shape:
        raise ValueError("fundamental must have the shape of spectrum")
    if harmonics < 1:
        raise ValueError(f"harmonics must be >= 1, got {harmonics}")
    low, high = band_hz
    band = (freqs >= low) & (freqs <= high)
    terms = np.zeros((harmonics, freqs.size))
    for h in range(1, harmonics + 1):
        if h * high > freqs[-1]:
            break
        source = fundamental if h == 1 and fundamental is not None else spectrum
        inside = (freqs >= h * low) & (freqs <= h * high)
        floor = float(np.median(source[inside]))
        if not floor > 0:
            continue
        terms[h - 1, band] = np.interp(h * freqs[band], freqs, source) / floor
    return terms


def harmonic_sum(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    band_hz: tuple[float, float],
    harmonics: int,
    *,
    fundamental: np.ndarray | None = None,
) -> np.ndarray:
    """Harmonic-sum score of candidate fundamentals: ``sum_h S(h f) / floor_h`` [A], shape (F,).

    The sum over h of :func:`harmonic_terms` (same parameters); zero outside ``band_hz``.
    """
    return harmonic_terms(freqs, spectrum, band_hz, harmonics, fundamental=fundamental).sum(axis=0)
