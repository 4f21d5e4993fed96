"""The one interface of the vitals algorithms, their shared parameters and result type."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from ..dsp.peaks import breath_intervals, breath_peak_times, rate_from_peaks, refine_peak_times
from ..dsp.spectrum import (
    CentroidMode,
    band_limited_waveform,
    magnitude_spectrum,
    parabolic_peak,
    spectral_peaks,
)
from ..quality import peak_to_floor_db

__all__ = [
    "Algorithm",
    "AlgorithmResult",
    "ChainParams",
    "breath_branch",
    "check_inputs",
    "continuation_start",
]


@dataclass(frozen=True)
class ChainParams:
    """Parameters shared by the algorithms; defaults from dsp-and-sim.md section 1.4 [A unless noted]."""

    resp_band_hz: tuple[float, float] = (0.1, 0.6)
    heart_band_hz: tuple[float, float] = (0.8, 2.0)
    resp_fir_taps: int = 401
    heart_fir_taps: int = 161
    hampel_half_window: int = 6
    hampel_threshold: float = 3.0
    hampel_kappa: float = 1.4826  # [P]
    nfft: int = 4096
    gaussian_sigma_hz: float = 0.02
    centroid_mode: CentroidMode = "local"
    local_half_width_hz: float = 0.1
    circle_fit: bool = True
    harmonic_aware: bool = True
    harmonic_tolerance_hz: float = 0.03
    harmonic_keep_ratio: float = 0.3
    peak_distance_factor: float = 0.6
    peak_prominence_iqr: float = 0.3
    quality_exclude_hz: float = 0.1

    def __post_init__(self) -> None:
        for name in ("resp_band_hz", "heart_band_hz"):
            low, high = getattr(self, name)
            if not 0 <= low < high:
                raise ValueError(f"{name} must satisfy 0 <= low < high, got {(low, high)}")
        if self.hampel_half_window < 1 or self.hampel_threshold <= 0 or self.nfft < 16:
            raise ValueError("need hampel_half_window >= 1, hampel_threshold > 0, nfft >= 16")


@dataclass
class AlgorithmResult:
    """What an algorithm found in one window.

    Attributes
    ----------
    hr_bpm, br_bpm : float or None
        [bpm], [breaths/min]; None when the algorithm found nothing.
    breath_peak_times_s : numpy.ndarray
        [s from the first sample of the window] every breath peak (end of inhalation).
    hr_quality_db, br_quality_db : float or None
        [dB] the algorithm's own confidence in its heart / respiration line (most use the spectral
        peak-to-floor ratio; each class says which); the HR gate compares ``hr_quality_db`` with the
        algorithm's threshold in :data:`~..quality.HR_QUALITY_THRESHOLDS` (a fixed mount) or
        :data:`~..quality.HR_QUALITY_THRESHOLDS_ON_ARM` (the radar on the arm) for the rate band
        ``hr_bpm`` falls in (:data:`~..quality.HR_GATE_RATE_EDGES_BPM`).
    breath_mm, heart_mm : numpy.ndarray
        [mm] band-passed chest displacement toward the radar, one sample per frame.
    flags : list of str
        Algorithm-specific observations (e.g. TI's motion gate).
    """

    hr_bpm: float | None
    br_bpm: float | None
    breath_peak_times_s: np.ndarray
    hr_quality_db: float | None
    br_quality_db: float | None
    breath_mm: np.ndarray
    heart_mm: np.ndarray
    flags: list[str] = field(default_factory=list)

    @property
    def breath_intervals_s(self) -> np.ndarray:
        """[s] intervals between consecutive breath peaks."""
        return breath_intervals(self.breath_peak_times_s)


@runtime_checkable
class Algorithm(Protocol):
    """One vitals algorithm: slow-time chest signal of one window in, rates and waveforms out.

    Inputs of :meth:`estimate`:

    - ``phase``: unwrapped phase of the chest bin ``unwrap(arg(x))`` [rad], shape (M,), one sample per
      frame, positive = range grew;
    - ``fs_hz``: frame rate [Hz]; ``wavelength_m``: carrier wavelength of the sampled sweep [m];
    - ``bin_signal``: the complex chest-bin signal itself, shape (M,) (for in-bin DC removal);
    - ``neighbour_signals``: complex, shape (2K+1, M), bins ``j* - K .. j* + K`` (row K is the chest
      bin), for multi-bin methods;
    - ``stamps_ns``: int64, shape (M,), the frames' stamps [ns]. Windows of one stream overlap
      (20 s every 2 s), and an algorithm that keeps state across them (TI's running filters, our heart
      track) finds the frames it has not seen by their stamps; without stamps every window stands
      alone.

    :meth:`reset` forgets that state (the pipeline calls it on a time jump or a new configuration).

    An algorithm whose class sets ``uses_ego_motion = True`` also gets ``ego_toward_m`` (M,) [m], the
    radar mount's own slow motion toward the chest from ``arm/state`` (:mod:`..dsp.egomotion`), when the
    pipeline has the arm's poses for the window. One whose class sets ``uses_mount_imu = True`` gets
    ``mount_toward_m`` (M,) [m], the mount's path along the boresight from the frames' IMU increments
    (:func:`~..dsp.egomotion.imu_toward_m`), when every frame of the window carries them.
    """

    @property
    def name(self) -> str:
        """The algorithm's name, as ``names()`` lists it."""
        ...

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
        """Rates, breath peaks, quality and waveforms of one window (inputs: see the class)."""
        ...

    def reset(self) -> None:
        """Forget what earlier windows left (no-op for an algorithm that keeps nothing)."""
        ...


def check_inputs(phase: np.ndarray, fs_hz: float, wavelength_m: float, min_samples: int = 16) -> np.ndarray:
    """Validate the common inputs; returns ``phase`` as float64."""
    phase = np.asarray(phase, dtype=np.float64)
    if phase.ndim != 1 or phase.size < min_samples:
        raise ValueError(f"phase must be 1-D with at least {min_samples} samples, got shape {phase.shape}")
    if not np.isfinite(phase).all():
        raise ValueError("phase holds NaN or infinite values")
    if not fs_hz > 0:
        raise ValueError(f"fs_hz must be positive, got {fs_hz}")
    if not wavelength_m > 0:
        raise ValueError(f"wavelength_m must be positive, got {wavelength_m}")
    return phase


def band_within_nyquist(band: tuple[float, float], fs_hz: float) -> tuple[float, float]:
    """Clip a band's upper edge below Nyquist (slow frame rates, e.g. 12.9 Hz, keep working) [A]."""
    low, high = band
    high = min(high, 0.49 * fs_hz)
    if not low < high:
        raise ValueError(f"band {band} Hz does not fit below the Nyquist frequency {fs_hz / 2} Hz")
    return low, high


def breath_branch(
    toward_m: np.ndarray,
    fs_hz: float,
    params: ChainParams,
    *,
    count_peaks: bool = True,
    refine_band_hz: tuple[float, float] | None = None,
    refine_radius_s: float = 1.0,
    refine_period_fraction: float = 0.25,
    close_distance_factor: float | None = None,
    close_prominence_ratio: float = 0.5,
) -> tuple[float | None, float | None, np.ndarray, np.ndarray, float | None]:
    """Respiration from chest displacement toward the radar [A except the BR formula, P].

    Band-pass the displacement to the respiration band, take the strongest spectral line (parabolic
    refinement) as the breathing frequency, find the breath peaks with a distance set by it, and
    compute BR from the peaks (``60 (K-1) / (t_K - t_1)``) when ``count_peaks``, else from the line.
    With ``refine_band_hz`` each peak then moves to the top of the displacement band-passed to that
    wider band within ``min(refine_radius_s, refine_period_fraction / breathing frequency)``
    (:func:`~..dsp.peaks.refine_peak_times`), before the rate is counted [A]. ``close_distance_factor``
    and ``close_prominence_ratio`` admit deep breaths closer than the usual distance
    (:func:`~..dsp.peaks.breath_peak_times`); two peaks the refinement put on the same top count once.

    Returns
    -------
    br_bpm, br_quality_db, breath_peak_times_s, breath_mm, breath_hz
    """
    low, high = band_within_nyquist(params.resp_band_hz, fs_hz)
    breath = band_limited_waveform(toward_m, fs_hz, low, high)
    freqs, spectrum = magnitude_spectrum(breath, fs_hz, params.nfft)
    candidates = spectral_peaks(freqs, spectrum, low, high)
    if candidates.size == 0:
        return None, None, np.zeros(0), breath * 1e3, None
    index, _ = parabolic_peak(spectrum, int(candidates[0]))
    breath_hz = float(index * (freqs[1] - freqs[0]))
    quality = peak_to_floor_db(freqs, spectrum, low, high, breath_hz, exclude_hz=params.quality_exclude_hz)
    peaks = breath_peak_times(
        breath,
        fs_hz,
        breath_hz,
        distance_factor=params.peak_distance_factor,
        prominence_iqr=params.peak_prominence_iqr,
        max_breath_hz=high,
        close_distance_factor=close_distance_factor,
        close_prominence_ratio=close_prominence_ratio,
    )
    if refine_band_hz is not None and peaks.size:
        wide = band_limited_waveform(toward_m, fs_hz, *band_within_nyquist(refine_band_hz, fs_hz))
        peaks = refine_peak_times(
            wide, fs_hz, peaks, min(refine_radius_s, refine_period_fraction / breath_hz)
        )
        # close peaks may share a top of the wider band: one breath
        peaks = peaks[np.concatenate(([True], np.diff(peaks) > 1.0 / fs_hz))]
    br = rate_from_peaks(peaks) if count_peaks else 60.0 * breath_hz
    return br, quality, peaks, breath * 1e3, breath_hz


def continuation_start(seen_stamps_ns: np.ndarray | None, stamps_ns: np.ndarray | None) -> int | None:
    """Index of the first frame of ``stamps_ns`` not in ``seen_stamps_ns``, when the window continues them.

    A window continues the frames seen so far when its first frame was seen and every frame up to the
    last seen one is the same frame (same stamp, same position): then only ``stamps_ns[start:]`` is new.
    Returns None when it does not (no stamps, the first window, a gap between the windows, a stream
    that restarted), and the caller starts afresh on the whole window.

    Parameters
    ----------
    seen_stamps_ns : numpy.ndarray or None
        int64 [ns], increasing: the last frames the caller has processed.
    stamps_ns : numpy.ndarray or None
        int64 [ns], increasing: the frames of the new window.
    """
    if seen_stamps_ns is None or stamps_ns is None or seen_stamps_ns.size == 0 or stamps_ns.size == 0:
        return None
    first = int(np.searchsorted(seen_stamps_ns, stamps_ns[0]))
    if first == seen_stamps_ns.size or seen_stamps_ns[first] != stamps_ns[0]:
        return None
    overlap = seen_stamps_ns[first:]
    if overlap.size > stamps_ns.size or not np.array_equal(overlap, stamps_ns[: overlap.size]):
        return None
    return int(overlap.size)
