"""Scattering-model baseline (after Hu, Xia, Xu, IEEE TIM 73, 2024) as we reconstruct it."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import eigh

from ..dsp.phase import circle_fit_center, unwrapped_phase
from ..dsp.spectrum import band_limited_waveform, magnitude_spectrum, parabolic_peak, spectral_peaks
from ..quality import peak_to_floor_db
from .base import AlgorithmResult, ChainParams, band_within_nyquist, breath_branch, check_inputs

__all__ = ["ScatteringModel", "subtract_harmonics"]


def subtract_harmonics(
    x: np.ndarray, fs: float, fundamental_hz: float, *, harmonics: int = 10, segment_s: float = 10.0
) -> np.ndarray:
    """Residual of ``x`` after a least-squares fit of a line plus ``harmonics`` of ``fundamental_hz``.

    The fit ``c0 + c1 t + sum_k (a_k cos + b_k sin)(2 pi k f t)`` is made separately in consecutive
    segments of ``segment_s`` (a trailing piece shorter than half a segment joins the previous one),
    so a slowly drifting breathing pattern is still followed [A]. Harmonics above Nyquist are left out.

    Parameters
    ----------
    x : numpy.ndarray
        Real, shape (M,).
    fs : float
        Sample rate [Hz].
    fundamental_hz : float
        Respiration fundamental [Hz], > 0.

    Returns
    -------
    numpy.ndarray
        float64, shape (M,).
    """
    if not fs > 0 or not fundamental_hz > 0:
        raise ValueError("fs and fundamental_hz must be positive")
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1:
        raise ValueError(f"x must be 1-D, got shape {x.shape}")
    orders = np.arange(1, harmonics + 1)
    orders = orders[orders * fundamental_hz < 0.5 * fs]
    segment = max(round(segment_s * fs), 2 * orders.size + 3)
    starts = list(range(0, x.size, segment))
    if len(starts) > 1 and x.size - starts[-1] < segment // 2:
        starts.pop()
    bounds = [*starts, x.size]
    residual = np.empty_like(x)
    for start, stop in itertools.pairwise(bounds):
        t = np.arange(start, stop) / fs
        arguments = 2.0 * np.pi * fundamental_hz * np.outer(t, orders)
        design = np.column_stack((np.ones_like(t), t - t.mean(), np.cos(arguments), np.sin(arguments)))
        coefficients, *_ = np.linalg.lstsq(design, x[start:stop], rcond=None)
        residual[start:stop] = x[start:stop] - design @ coefficients
    return residual


@dataclass(frozen=True)
class ScatteringModel:
    """Multi-bin model-based separation of respiration and heartbeat.

    [S] (title and citing text only): the chest as a few scattering centres (GTD IF model), with
    respiration and heartbeat separated by a model rather than by filters. [A] reconstruction, to be
    replaced once the paper is read:

    1. bins ``j* ± 2``; per-bin Kåsa circle-fit DC removal; unwrap; displacement;
    2. respiration from the bin whose complex echo has the most respiration-band power (rate from its line,
       breath peaks from its band-passed waveform);
    3. per bin, least-squares fit and subtraction of a line plus 10 harmonics of f_r in 10 s segments;
    4. the residuals combined with the generalised eigenvector that maximises heart-band over
       out-of-band energy; HR at the spectral peak (parabolic refinement on the 4096-point grid).
    """

    params: ChainParams = field(default_factory=ChainParams)
    name: str = "scattering-model"
    harmonics: int = 10
    segment_s: float = 10.0

    def estimate(
        self,
        phase: np.ndarray,
        fs_hz: float,
        wavelength_m: float,
        *,
        bin_signal: np.ndarray | None = None,
        neighbour_signals: np.ndarray | None = None,
    ) -> AlgorithmResult:
        """Estimate from the chest bin and its neighbours; see :class:`~.base.Algorithm` for inputs."""
        p = self.params
        phase = check_inputs(phase, fs_hz, wavelength_m)
        if neighbour_signals is None:
            neighbour_signals = (bin_signal if bin_signal is not None else np.exp(1j * phase))[None, :]
        if neighbour_signals.ndim != 2 or neighbour_signals.shape[1] != phase.size:
            raise ValueError(
                f"neighbour_signals must have shape (bins, {phase.size}), got {neighbour_signals.shape}"
            )
        scale = -wavelength_m / (4.0 * np.pi)
        toward = np.stack(
            [unwrapped_phase(row, center=circle_fit_center(row)) * scale for row in neighbour_signals]
        )
        resp_band = band_within_nyquist(p.resp_band_hz, fs_hz)
        heart_band = band_within_nyquist(p.heart_band_hz, fs_hz)
        # the bin whose complex echo carries the most respiration-band power: a weak bin's phase is
        # noise-dominated and would win on phase energy alone [A]
        resp_power = [
            np.sum(band_limited_waveform(row.real, fs_hz, *resp_band) ** 2)
            + np.sum(band_limited_waveform(row.imag, fs_hz, *resp_band) ** 2)
            for row in neighbour_signals
        ]
        resp_row = int(np.argmax(resp_power))
        br, br_quality, peaks, breath_mm, breath_hz = breath_branch(
            toward[resp_row], fs_hz, p, count_peaks=False
        )

        hr = hr_quality = None
        heart_mm = band_limited_waveform(toward[resp_row], fs_hz, *heart_band) * 1e3
        if breath_hz is not None:
            residuals = np.stack(
                [
                    subtract_harmonics(
                        row, fs_hz, breath_hz, harmonics=self.harmonics, segment_s=self.segment_s
                    )
                    for row in toward
                ]
            )
            in_band = np.stack([band_limited_waveform(row, fs_hz, *heart_band) for row in residuals])
            out_band = residuals - in_band
            signal_cov = in_band @ in_band.T
            noise_cov = out_band @ out_band.T
            noise_cov += 1e-9 * np.trace(noise_cov) * np.eye(noise_cov.shape[0]) + 1e-30 * np.eye(
                noise_cov.shape[0]
            )
            _, vectors = eigh(signal_cov, noise_cov)
            weights = vectors[:, -1]
            weights = weights * np.sign(weights[np.argmax(np.abs(weights))])
            combined = weights @ residuals
            freqs, spectrum = magnitude_spectrum(combined, fs_hz, p.nfft)
            candidates = spectral_peaks(freqs, spectrum, *heart_band)
            if candidates.size:
                index, _ = parabolic_peak(spectrum, int(candidates[0]))
                heart_hz = index * (freqs[1] - freqs[0])
                hr = 60.0 * heart_hz
                hr_quality = peak_to_floor_db(
                    freqs, spectrum, *heart_band, heart_hz, exclude_hz=p.quality_exclude_hz
                )
                heart_mm = (
                    band_limited_waveform(combined / max(np.abs(weights).sum(), 1e-12), fs_hz, *heart_band)
                    * 1e3
                )
        return AlgorithmResult(hr, br, peaks, hr_quality, br_quality, breath_mm, heart_mm)
