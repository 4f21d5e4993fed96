"""Breath peaks of a respiration waveform: peak times, breath intervals and the rate they imply."""

from __future__ import annotations

import numpy as np
from scipy.signal import find_peaks, peak_prominences

from .spectrum import parabolic_peak

__all__ = ["breath_intervals", "breath_peak_times", "rate_from_peaks", "refine_peak_times"]


def breath_peak_times(
    waveform: np.ndarray,
    fs: float,
    breath_hz: float | None,
    *,
    distance_factor: float = 0.6,
    prominence_iqr: float = 0.3,
    max_breath_hz: float = 0.6,
    close_distance_factor: float | None = None,
    close_prominence_ratio: float = 0.5,
) -> np.ndarray:
    """Times of the maxima of a respiration waveform [s from the first sample] [P, A].

    ``scipy.signal.find_peaks`` with a minimum distance of ``distance_factor / breath_hz`` and a
    minimum prominence of ``prominence_iqr`` times the waveform's inter-quartile range [A]; each peak is
    refined by a parabola through its three samples [A].

    With ``close_distance_factor`` a second pass admits peaks down to that fraction of the period
    apart, when their prominence reaches ``close_prominence_ratio`` times the median prominence of the
    first pass's peaks; of two peaks closer than that the higher stays [A]. An uneven rhythm has short
    breaths that the first pass's distance skips (an interval of 0.55 periods lies 1.4 standard
    deviations below the mean at the largest of Tobin et al. 1988's interval CVs, 0.32), while a
    ripple on a long exhale, which a short distance alone would count, rises far less than a breath.
    That a short breath is about as deep as the others is our assumption: the simulator draws depth
    and interval independently.

    Parameters
    ----------
    waveform : numpy.ndarray
        Real, shape (M,): band-passed chest displacement toward the radar (maxima = end of inhalation).
    fs : float
        Sample rate [Hz].
    breath_hz : float, optional
        Breathing frequency estimate [Hz] that sets the minimum peak distance; None uses
        ``max_breath_hz``.
    distance_factor : float
        Minimum peak distance as a fraction of the breath period [-].
    prominence_iqr : float
        Minimum prominence as a fraction of the inter-quartile range [-].
    max_breath_hz : float
        Highest breathing frequency considered [Hz] (the distance never falls below its period times
        ``distance_factor``).
    close_distance_factor : float, optional
        Shortest distance of the second pass as a fraction of the breath period [-]; None: one pass.
    close_prominence_ratio : float
        Prominence a second-pass peak needs, as a fraction of the first pass's median prominence [-].

    Returns
    -------
    numpy.ndarray
        [s], float64, increasing.
    """
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs}")
    waveform = np.asarray(waveform, dtype=np.float64)
    if waveform.ndim != 1:
        raise ValueError(f"waveform must be 1-D, got shape {waveform.shape}")
    if close_distance_factor is not None and not 0 < close_distance_factor <= distance_factor:
        raise ValueError(
            f"close_distance_factor must be in (0, distance_factor], got {close_distance_factor}"
        )
    if waveform.size < 3:
        return np.zeros(0)
    rate = max_breath_hz if breath_hz is None or breath_hz <= 0 else min(breath_hz, max_breath_hz)
    distance = max(1, int(distance_factor * fs / rate))
    q75, q25 = np.percentile(waveform, [75.0, 25.0])
    prominence = prominence_iqr * (q75 - q25)
    indices, props = find_peaks(
        waveform, distance=distance, prominence=prominence if prominence > 0 else None
    )
    if close_distance_factor is not None and indices.size:
        prominences = (
            props["prominences"] if "prominences" in props else peak_prominences(waveform, indices)[0]
        )
        close = max(1, int(close_distance_factor * fs / rate))
        deep = max(prominence, close_prominence_ratio * float(np.median(prominences)))
        extra, _ = find_peaks(waveform, distance=close, prominence=deep if deep > 0 else None)
        kept: list[int] = []
        for i in np.union1d(indices, extra):
            if kept and i - kept[-1] < close:
                if waveform[i] > waveform[kept[-1]]:
                    kept[-1] = int(i)
                continue
            kept.append(int(i))
        indices = np.asarray(kept, dtype=np.intp)
    refined = [parabolic_peak(waveform, int(i))[0] for i in indices]
    return np.asarray(refined, dtype=np.float64) / fs


def refine_peak_times(
    waveform: np.ndarray, fs: float, peak_times_s: np.ndarray, radius_s: float
) -> np.ndarray:
    """Each peak moved to the highest sample of ``waveform`` within ``radius_s`` of it, refined by a
    parabola through its three samples [A].

    For peaks found on a narrow band-pass of a breath, refined on a wider one: the narrow band keeps the
    search safe from noise, but it rounds an uneven breath's top toward the breath's middle, and the
    wider band puts the top back where the chest turned.

    Parameters
    ----------
    waveform : numpy.ndarray
        Real, shape (M,): the waveform the peaks are refined on, sampled as the one they were found on.
    fs : float
        Sample rate [Hz].
    peak_times_s : numpy.ndarray
        [s from the first sample], increasing.
    radius_s : float
        [s] how far a peak may move, >= 0.

    Returns
    -------
    numpy.ndarray
        [s], float64, one per input peak (a peak whose search window holds fewer than three samples
        stays where it was).
    """
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs}")
    if not radius_s >= 0:
        raise ValueError(f"radius_s must be >= 0, got {radius_s}")
    waveform = np.asarray(waveform, dtype=np.float64)
    if waveform.ndim != 1:
        raise ValueError(f"waveform must be 1-D, got shape {waveform.shape}")
    radius = round(float(radius_s) * fs)
    out = []
    for t in np.asarray(peak_times_s, dtype=np.float64):
        i = round(float(t) * fs)
        # the first and last samples are left out: a top there is the window's edge, not the chest's
        start, stop = max(1, i - radius), min(waveform.size - 1, i + radius + 1)
        if stop - start < 3:
            out.append(float(t))
            continue
        j = start + int(np.argmax(waveform[start:stop]))
        out.append(parabolic_peak(waveform, j)[0] / fs)
    return np.asarray(out, dtype=np.float64)


def breath_intervals(peak_times_s: np.ndarray) -> np.ndarray:
    """Breath intervals ``BI_k = t_{k+1} - t_k`` [s] [P]."""
    return np.diff(np.asarray(peak_times_s, dtype=np.float64))


def rate_from_peaks(peak_times_s: np.ndarray) -> float | None:
    """Rate from K peaks: ``60 (K - 1) / (t_K - t_1)`` [per minute] [P]; None for fewer than 2 peaks."""
    times = np.asarray(peak_times_s, dtype=np.float64)
    if times.size < 2 or not times[-1] > times[0]:
        return None
    return float(60.0 * (times.size - 1) / (times[-1] - times[0]))
