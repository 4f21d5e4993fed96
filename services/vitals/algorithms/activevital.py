"""ActiveVital: the paper's differential-phase chain (section "Differential Phase Enhancement")."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..dsp.hampel import hampel
from ..dsp.harmonics import breath_phase, subtract_breath_harmonics
from ..dsp.phase import circle_fit_center, phase_difference, unwrapped_phase
from ..dsp.spectrum import (
    band_limited_waveform,
    fir_band_response,
    gaussian_smooth,
    magnitude_spectrum,
    spectral_centroid,
    spectral_peaks,
)
from ..quality import peak_to_floor_db
from .base import AlgorithmResult, ChainParams, band_within_nyquist, breath_branch, check_inputs

__all__ = ["ActiveVital", "choose_heart_peak", "scaled_taps"]


def scaled_taps(taps_at_20hz: int, fs_hz: float) -> int:
    """FIR length for ``fs_hz`` with the same duration as ``taps_at_20hz`` taps at 20 Hz (odd) [A]."""
    taps = max(3, round(taps_at_20hz * fs_hz / 20.0))
    return taps if taps % 2 else taps + 1


def choose_heart_peak(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    band_hz: tuple[float, float],
    breath_hz: float | None,
    *,
    tolerance_hz: float = 0.03,
    keep_ratio: float = 0.3,
    max_harmonic: int = 12,
) -> int | None:
    """Index of the heart line: the band maximum unless it is a respiration harmonic [A].

    When the highest peak lies within ``tolerance_hz`` of ``k * breath_hz`` (k >= 2) and another peak,
    not on a harmonic, reaches ``keep_ratio`` of its height, that peak is taken instead: a respiration
    harmonic is the commonest wrong pick (dsp-and-sim.md section 4).
    """
    candidates = spectral_peaks(freqs, spectrum, *band_hz)
    if candidates.size == 0:
        return None
    top = int(candidates[0])
    if breath_hz is None or breath_hz <= 0:
        return top

    def on_harmonic(index: int) -> bool:
        order = round(freqs[index] / breath_hz)
        return 2 <= order <= max_harmonic and abs(freqs[index] - order * breath_hz) <= tolerance_hz

    if not on_harmonic(top):
        return top
    for index in candidates[1:]:
        if spectrum[index] < keep_ratio * spectrum[top]:
            break
        if not on_harmonic(int(index)):
            return int(index)
    return top


def harmonic_sum(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    band_hz: tuple[float, float],
    harmonics: int,
    *,
    fundamental: np.ndarray | None = None,
) -> np.ndarray:
    """Harmonic-sum score of candidate heart lines: ``sum_h S(h f) / floor_h`` [A].

    Each harmonic h is read from ``spectrum`` at ``h f`` and divided by the median of ``spectrum`` over
    its own band ``h * band_hz`` (the first difference raises the noise floor with frequency, so raw
    magnitudes would let the highest harmonic dominate). Harmonics above the grid are skipped. The
    result is non-zero only inside ``band_hz``; ``fundamental`` replaces the first term (e.g. the
    band-passed spectrum).
    """
    low, high = band_hz
    band = (freqs >= low) & (freqs <= high)
    score = np.zeros_like(spectrum)
    for h in range(1, harmonics + 1):
        if h * high > freqs[-1]:
            break
        source = fundamental if h == 1 and fundamental is not None else spectrum
        inside = (freqs >= h * low) & (freqs <= h * high)
        floor = float(np.median(source[inside]))
        if not floor > 0:
            continue
        score[band] += np.interp(h * freqs[band], freqs, source) / floor
    return score


@dataclass(frozen=True)
class ActiveVital:
    """The paper's chain [P] with the note's parameters and our refinements [A].

    1. Phase of the chest bin, unwrapped [P]; before ``arg``, the static in-bin component is removed by
       a Kåsa circle fit when ``params.circle_fit`` [A].
    2. First-order difference ``Δφ`` [P].
    3. Hampel filter, kappa 1.4826 [P], r = 6, tau = 3 [A].
    4. Magnitude spectrum ``|FFT(w Δφ)|``, Hann, 4096 points [P for |FFT|, A for the rest].
    5. "Gaussian smoothing and FIR band-pass" applied to the spectrum:
       ``P_band = G_sigma * (|H_band| P)``, sigma 0.02 Hz, Hamming FIRs of 401/161 taps at 20 Hz [A].
    6. HR = 60 x energy-weighted centroid of ``P_heart`` [P]; the centroid mode is a parameter
       (``local``, ±0.1 Hz around the chosen peak, is the default because the literal full-band
       centroid is pulled to the band centre) and the peak is chosen harmonic-aware (a respiration
       harmonic loses to a nearby non-harmonic line) [A].
    7. Respiration: ``Δφ`` integrated back to displacement (cumsum), band-passed 0.1–0.6 Hz in the
       frequency domain, breath peaks by ``find_peaks`` (distance 0.6 / f_r, prominence 0.3 IQR,
       parabolic refinement) [A]; ``BR = 60 (K-1) / (t_K - t_1)`` [P].
    """

    params: ChainParams = field(default_factory=ChainParams)
    name: str = "activevital"
    breath_harmonics: int = 12
    """[-] respiration harmonics removed breath-synchronously before the heart search; 0: none [A]"""
    heart_harmonics: int = 1
    """[-] heart harmonics summed (each over its own band's floor) in the heart-line score [A]"""

    def estimate(
        self,
        phase: np.ndarray,
        fs_hz: float,
        wavelength_m: float,
        *,
        bin_signal: np.ndarray | None = None,
        neighbour_signals: np.ndarray | None = None,
    ) -> AlgorithmResult:
        """Estimate HR, BR and breath peaks of one window; see :class:`~.base.Algorithm` for inputs."""
        p = self.params
        phase = check_inputs(phase, fs_hz, wavelength_m)
        if p.circle_fit and bin_signal is not None:
            if bin_signal.shape != phase.shape:
                raise ValueError(f"bin_signal shape {bin_signal.shape} differs from phase {phase.shape}")
            centre = circle_fit_center(bin_signal)
            if centre != 0j:
                phase = unwrapped_phase(bin_signal, center=centre)
        refined, _ = hampel(
            phase_difference(phase), p.hampel_half_window, p.hampel_threshold, kappa=p.hampel_kappa
        )

        # chest displacement toward the radar: breathing in brings the chest closer (phase falls)
        toward_m = -np.concatenate(([0.0], np.cumsum(refined))) * (wavelength_m / (4.0 * np.pi))
        br, br_quality, peaks, breath_mm, breath_hz = breath_branch(toward_m, fs_hz, p)

        heart_band = band_within_nyquist(p.heart_band_hz, fs_hz)
        cardiac = refined
        if self.breath_harmonics and breath_hz is not None:
            orders = min(self.breath_harmonics, int((heart_band[1] + 0.3) / breath_hz))
            if orders >= 1:
                psi = breath_phase(toward_m, fs_hz, breath_hz)
                cardiac = subtract_breath_harmonics(refined, psi, orders)
        freqs, spectrum = magnitude_spectrum(cardiac, fs_hz, p.nfft)
        response = fir_band_response(
            fs_hz, *heart_band, scaled_taps(p.heart_fir_taps, fs_hz), freqs.size * 2 - 2
        )
        heart_spectrum = gaussian_smooth(response * spectrum, freqs[1] - freqs[0], p.gaussian_sigma_hz)
        if self.heart_harmonics > 1:
            heart_spectrum = harmonic_sum(
                freqs,
                gaussian_smooth(spectrum, freqs[1] - freqs[0], p.gaussian_sigma_hz),
                heart_band,
                self.heart_harmonics,
                fundamental=heart_spectrum,
            )
        peak = choose_heart_peak(
            freqs,
            heart_spectrum,
            heart_band,
            breath_hz if p.harmonic_aware else None,
            tolerance_hz=p.harmonic_tolerance_hz,
            keep_ratio=p.harmonic_keep_ratio,
        )
        hr = hr_quality = None
        if peak is not None:
            heart_hz = spectral_centroid(
                freqs,
                heart_spectrum,
                *heart_band,
                mode=p.centroid_mode,
                peak_index=peak,
                local_half_width_hz=p.local_half_width_hz,
            )
            if heart_hz is not None:
                hr = 60.0 * heart_hz
                hr_quality = peak_to_floor_db(
                    freqs, heart_spectrum, *heart_band, float(freqs[peak]), exclude_hz=p.quality_exclude_hz
                )
        heart_mm = band_limited_waveform(toward_m, fs_hz, *heart_band) * 1e3
        return AlgorithmResult(hr, br, peaks, hr_quality, br_quality, breath_mm, heart_mm)
