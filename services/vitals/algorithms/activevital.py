"""ActiveVital: the paper's differential-phase chain (section "Differential Phase Enhancement")."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..dsp.hampel import hampel
from ..dsp.phase import circle_fit_center, phase_difference, unwrapped_phase
from ..dsp.spectrum import (
    band_limited_waveform,
    fir_band_response,
    gaussian_smooth,
    harmonic_sum,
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
    6. The heartbeat is a sharp pulse, so its chest motion is rich in harmonics and the difference
       raises them further: in simulation the 2nd-3rd heart harmonic often stands above the
       fundamental, while the respiration's own harmonics (smeared by breath-to-breath variability)
       are the strongest lines in 0.8-2.0 Hz. The heart line is therefore scored by the harmonic sum
       of ``heart_harmonics`` harmonics, each normalised by its own band's floor
       (:func:`~..dsp.spectrum.harmonic_sum`) [A]; with 4 harmonics a noise-only window exceeds the
       8 dB quality gate in about 1 % of cases (95th percentile 7.5 dB) [V].
    7. HR = 60 x energy-weighted centroid of the score [P]; the centroid mode is a parameter
       (``local``, ±0.1 Hz around the chosen peak, is the default because the literal full-band
       centroid is pulled to the band centre) and the peak is chosen harmonic-aware (a respiration
       harmonic loses to a nearby non-harmonic line) [A].
    8. Respiration: ``Δφ`` integrated back to displacement (cumsum), band-passed 0.1–0.6 Hz in the
       frequency domain, breath peaks by ``find_peaks`` (distance 0.6 / f_r, prominence 0.3 IQR,
       parabolic refinement) [A]; ``BR = 60 (K-1) / (t_K - t_1)`` [P].
    """

    params: ChainParams = field(default_factory=ChainParams)
    name: str = "activevital"
    heart_harmonics: int = 4
    """[-] heart harmonics summed, each over its own band's floor, in the heart-line score; 1 is the
    paper's fundamental-only spectrum [A]"""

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
        freqs, spectrum = magnitude_spectrum(refined, fs_hz, p.nfft)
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
