"""ActiveVital: the paper's differential-phase chain (section "Differential Phase Enhancement")."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar, Literal

import numpy as np
from scipy.signal import sosfiltfilt

from ..dsp.gain import moving_rms_normalised
from ..dsp.hampel import hampel
from ..dsp.phase import circle_fit_center, phase_difference, unwrapped_phase
from ..dsp.spectrum import (
    band_limited_waveform,
    fir_band_response,
    gaussian_smooth,
    harmonic_level_db,
    harmonic_terms,
    magnitude_spectrum,
    spectral_centroid,
    spectral_peaks,
)
from ..quality import peak_to_floor_db
from .bandpass import butter_bandpass
from .base import AlgorithmResult, ChainParams, band_within_nyquist, breath_branch, check_inputs
from .second_order_de import autocorrelation_peaks, autocorrelation_rate, burst_mask, second_derivative

__all__ = [
    "ActiveVital",
    "choose_heart_peak",
    "on_breath_harmonic",
    "on_lowest_breath_harmonics",
    "scaled_taps",
    "subharmonic_lag",
]


def scaled_taps(taps_at_20hz: int, fs_hz: float) -> int:
    """FIR length for ``fs_hz`` with the same duration as ``taps_at_20hz`` taps at 20 Hz (odd) [A]."""
    taps = max(3, round(taps_at_20hz * fs_hz / 20.0))
    return taps if taps % 2 else taps + 1


def choose_heart_peak(
    freqs: np.ndarray,
    terms: np.ndarray,
    band_hz: tuple[float, float],
    *,
    subharmonic_ratio: float = 1.6,
    search_hz: float = 0.05,
) -> int | None:
    """Index of the heart line: the harmonic-sum maximum, moved to its double when it is a subharmonic [A].

    ``terms`` are the floor-normalised harmonic terms (:func:`~..dsp.spectrum.harmonic_terms`, shape
    (H, F)). A candidate ``f`` at half the true rate collects the true lines on its even harmonics
    (``2f, 4f``) while its odd ones (``f, 3f``) sit on the floor or on an unrelated (respiration) line;
    so when ``2f`` is still in the band and the even terms exceed ``subharmonic_ratio`` times the odd
    ones, the highest score peak within ``2f ± search_hz`` is taken instead. With H = 1 nothing moves.
    """
    if terms.ndim != 2 or terms.shape[1] != freqs.size:
        raise ValueError(f"terms must have shape (H, {freqs.size}), got {terms.shape}")
    score = terms.sum(axis=0)
    candidates = spectral_peaks(freqs, score, *band_hz)
    if candidates.size == 0:
        return None
    top = int(candidates[0])
    double_hz = 2.0 * float(freqs[top])
    if double_hz > band_hz[1]:
        return top
    odd, even = float(terms[0::2, top].sum()), float(terms[1::2, top].sum())
    if not even > subharmonic_ratio * odd:
        return top
    near = spectral_peaks(freqs, score, double_hz - search_hz, min(band_hz[1], double_hz + search_hz))
    return int(near[0]) if near.size else top


def on_breath_harmonic(
    freq_hz: float, breath_hz: float | None, *, max_order: int = 3, tolerance_hz: float = 0.08
) -> bool:
    """Whether ``freq_hz`` lies within ``tolerance_hz`` of ``k * breath_hz`` for ``2 <= k <= max_order`` [A].

    Only low orders count: they are the strong respiration lines in the cardiac band, and a heart-like
    harmonic comb on them (``h k f_br`` are respiration harmonics too) is what a window without any
    heartbeat shows. Higher orders are weak and, for slow breathing, so dense that most of the band
    would be within the tolerance of one. None or a non-positive ``breath_hz`` gives False.
    """
    if breath_hz is None or not breath_hz > 0:
        return False
    order = round(freq_hz / breath_hz)
    return 2 <= order <= max_order and abs(freq_hz - order * breath_hz) <= tolerance_hz


def subharmonic_lag(
    acf: np.ndarray,
    lag: int,
    lo: int,
    hi: int,
    x: np.ndarray,
    fs_hz: float,
    ratio: float,
    *,
    nfft: int = 4096,
    search_hz: float = 0.05,
) -> int:
    """Half of ``lag`` when the chosen period is twice the heart's, else ``lag`` [A].

    The autocorrelation peaks at every multiple of the period; when the one at 2T exceeds the one at T
    by more than 1 / peak_fraction the first-peak rule returns 2T, half the rate. The spectrum tells:
    at the rate ``f = fs / lag`` a heart at 2f has its lines on the even multiples (2f, 4f) and nothing
    at f and 3f, while a heart at f has its fundamental and 3rd harmonic there. So when the even lines
    (each the maximum within ``search_hz`` of the magnitude spectrum of ``x``, the signal ``acf`` was
    taken of, masked samples zeroed) exceed ``ratio`` times the odd ones, the highest autocorrelation
    peak within 1.5 lags of ``lag / 2`` in ``[lo, hi]`` is taken instead, the rule
    :func:`choose_heart_peak` applies to the harmonic sum of step 6b. Without such a peak ``lag`` stays
    (and no spectrum is computed).
    """
    peaks = autocorrelation_peaks(acf, lo, hi)
    near = peaks[np.abs(peaks - lag / 2.0) <= 1.5]
    if near.size == 0:
        return lag
    freqs, spectrum = magnitude_spectrum(x - np.mean(x), fs_hz, nfft)
    f0 = fs_hz / lag

    def line(f_hz: float) -> float:
        inside = np.abs(freqs - f_hz) <= search_hz
        return float(spectrum[inside].max()) if inside.any() else 0.0

    odd, even = line(f0) + line(3.0 * f0), line(2.0 * f0) + line(4.0 * f0)
    return int(near[np.argmax(acf[near])]) if even > ratio * odd else lag


def on_lowest_breath_harmonics(
    freq_hz: float,
    breath_hz: float | None,
    band_low_hz: float,
    *,
    orders: int = 1,
    tolerance_hz: float = 0.05,
) -> bool:
    """Whether ``freq_hz`` lies within ``tolerance_hz`` of one of the lowest ``orders`` respiration
    harmonics ``k * breath_hz`` (k >= 2) inside the heart band (``k * breath_hz >= band_low_hz``) [A].

    A breath's harmonics fall with their order (1/k^3 for a smooth breath), so the strongest periodicity
    breathing puts into the heart band is its lowest harmonic there: the 4th at 13 /min, the 2nd at
    25 /min. A window without a heartbeat finds its period there (development seeds, see
    :class:`ActiveVital`'s step 6a), and a heart at that rate cannot be told from it. ``orders`` < 1,
    None or a non-positive ``breath_hz`` gives False.
    """
    if breath_hz is None or not breath_hz > 0 or orders < 1:
        return False
    lowest = max(2, math.ceil(band_low_hz / breath_hz - 1e-9))
    order = round(freq_hz / breath_hz)
    return lowest <= order < lowest + orders and abs(freq_hz - order * breath_hz) <= tolerance_hz


@dataclass(frozen=True)
class ActiveVital:
    """The paper's chain [P] with the note's parameters and our refinements [A].

    1. Phase of the chest bin, unwrapped [P]; before ``arg``, the static in-bin component is removed by
       a Kåsa circle fit when ``params.circle_fit`` [A].
    2. First-order difference ``Δφ`` [P].
    3. Hampel filter, kappa 1.4826 [P], r = 6, tau = 3 [A]; the heart branch (6a, the heart waveform) runs
       steps 1-3 with its own tau, ``heart_hampel_threshold`` (8) [A, V]: at 3 the filter takes the
       heartbeat's own velocity peaks for impulses (see that field).
    4. (6b only) Magnitude spectrum ``|FFT(w Δφ)|``, Hann, 4096 points [P for |FFT|, A for the rest].
    5. (6b only) "Gaussian smoothing and FIR band-pass" applied to the spectrum:
       ``P_band = G_sigma * (|H_band| P)``, sigma 0.02 Hz, Hamming FIRs of 401/161 taps at 20 Hz [A].
    6a. Heart rate (``heart_method = "periodicity"``, the default) [A, V]: the refined difference
       integrated back to displacement, its second derivative (the 7-point stencil of
       :func:`~.second_order_de.second_derivative`), a zero-phase 4th-order Butterworth band-pass
       ``periodicity_band_hz`` 0.8-6.0 Hz (the heart's harmonics kept: up to the third of the fastest
       heart searched, 3 x 2.0 Hz; see that field), its normalised autocorrelation, and the period at the first
       autocorrelation peak in the lags of the heart band (48-120 bpm) that reaches ``peak_fraction``
       (0.7) of the highest one there, refined by a parabola
       (:func:`~.second_order_de.autocorrelation_rate`). Blocks of 1 s whose RMS exceeds
       ``burst_ratio`` (3) times the median block (a body movement, an arm step) are left out of the
       autocorrelation, each lag normalised by the sample pairs it kept. Then the second derivative is
       divided by its own RMS over a moving ``gain_window_s`` (0.75 s, about one beat;
       :func:`~..dsp.gain.moving_rms_normalised`), so that every stretch of the window weighs alike
       in the autocorrelation: the strong stretches around each breath's turns (whose second
       derivative is several times the heartbeat's, with its own ringing in 0.8-4 Hz) no longer set
       the period, and the heartbeat, which runs through the whole window, does. Measured on captured
       heart-branch windows (SIMULATED, development seeds 1000, 1100 and 1800, 12 subjects x 16
       windows each, every window scored; static / active): without the gain 2.19 / 3.61, 6.29 / 6.69,
       4.82 / 8.26 bpm; with it 1.04 / 2.64, 3.17 / 5.44, 2.29 / 6.51. Without the burst mask (which
       finds no block three times the median once the gain has run) the means over the six sets are
       3.58 / 3.52 / 3.69 / 4.26 bpm for windows of 0.5 / 0.75 / 1.0 / 1.5 s; with the mask taken
       before the gain, as here, 3.52 at 0.75 s. Checked afterwards on development seed 1900 (nothing
       chosen on it) it is worse: 2.38 / 3.90 -> 3.52 / 4.87 bpm (docs/results.md). The with/without
       figures: ``python -m activevital.benchmarks.heart_dev --seed S --subjects 12 --variant
       gain_window_s=0``.
       Quality: the autocorrelation r at that lag as ``20 log10(r / (1 - r))`` [dB]; none, and the
       flag ``breath_harmonic``, when the rate lies within 3 bpm of the lowest respiration harmonic
       inside the heart band (:func:`on_lowest_breath_harmonics`, with the window's breathing rate):
       there heart-free windows find their period, so the gate, calibrated on them, had to sit high
       enough to keep them out and failed half of the true heart windows with them. Our gate went
       -0.2 -> -1.6 dB with the rule (``activevital bench gates``, dev 1000); coverage and gated MAE on
       dev 1000, 1100, 1800, 1900 (chosen on) and 1910, 1920 (checked) are in docs/results.md.
       A rate on that harmonic keeps its quality when the heart displacement has a line of its own at
       three times the rate (``breath_harmonic_heart_third_db``; flag ``breath_harmonic_heart``): most
       windows the rule refused held a heart read right (dev 1000: 23 of 25 static).
       Why: with breathing at 8-20 /min its 4th-15th harmonics tile the heart band with lines as
       strong as a 0.1-0.2 mm heartbeat, so any spectral line search (the paper's centroid, 6b)
       often lands on one; their comb repeats only every breath (3-7 s),
       outside the heart's lags, while the heartbeat and its 2nd harmonic (boosted 4x by the second
       derivative, where breathing is weak) repeat at the beat period. It is the second-order DE
       baseline's periodicity rule on our front end (circle fit, Hampel-cleaned difference).
       Measured (SIMULATED, development seed 1000, 14 subjects x 50 s, every window scored,
       ``python benchmarks/vitals_dev.py --seed 1000 --subjects 14``): HR MAE static 8.39 -> 2.91 bpm,
       active 11.38 -> 8.32 bpm against 6b; the burst mask then static 2.91 -> 1.89 bpm, active
       7.50 -> 5.61 bpm (the simulator of 17:45 UTC with the detector keypoint model; 8.32 -> 8.74 on
       the one before it); burst_ratio 2 / 2.5 gave static 1.87 / 1.87, active 7.51 / 6.56. Tried
       and not kept (no consistent win on the same set):
       a prior from the previous windows' HR with a jump penalty (static 1.96-4.7, active 8.7-13.1
       depending on the penalty: it locks onto a wrong line), breathing harmonics cancelled by least
       squares in the breath's own phase (worse: 12.7 / 14.2), co-phased neighbour bins (3.71 / 9.72
       for +-1 bin), spectral refinement of the autocorrelation rate (3.3 / 11.6), 5x resampling
       (2.83 / 9.32), peak_fraction 0.8 / 0.9 (3.16 / 8.89, 3.13 / 10.11). Checked on development
       seed 1100 (10 subjects, used for no choice): 6b 9.54 / 10.77, 6a without the mask 2.72 / 7.85,
       with it 2.64 / 5.85 bpm (static / active); proximity 19.37 bpm (no heart line to find: the
       paper's centroid, pulled to the band centre, scores 14.0 there).
    6b. ``heart_method = "harmonic-sum"`` (the previous estimator, tuned on the first simulator whose
       pulse-like heartbeat had harmonics above its fundamental): the spectrum's heart line scored by
       the harmonic sum of ``heart_harmonics`` harmonics, each normalised by its own band's floor
       (:func:`~..dsp.spectrum.harmonic_terms`), a pick at half the heart rate moved to its double
       when its even harmonics outweigh its odd ones ``subharmonic_ratio`` times
       (:func:`choose_heart_peak`); HR = 60 x the energy-weighted centroid of the score [P] in
       ``params.centroid_mode`` (``local``, ±0.1 Hz around the chosen peak) [A]; quality: peak-to-floor
       of the score at the line [dB]; with ``params.harmonic_aware`` a line within
       ``breath_tolerance_hz`` of the 2nd or 3rd harmonic of the window's respiration line gets no
       quality and the flag ``breath_harmonic`` (:func:`on_breath_harmonic`) [A].
    7. The HR gate is the algorithm's entry in :data:`~..quality.HR_QUALITY_THRESHOLDS` (fixed mount) or
       :data:`~..quality.HR_QUALITY_THRESHOLDS_ON_ARM` (on the arm) for the window's rate band, chosen on
       heart-free windows (see there): this chain's heart-free windows find their period mostly at
       55-80 bpm, so its gates there are high and from 80 bpm on lower (by at most 3 dB).
    8. Respiration: ``Δφ`` integrated back to displacement (cumsum), band-passed 0.1–0.6 Hz in the
       frequency domain, breath peaks by ``find_peaks`` (distance 0.6 / f_r, prominence 0.3 IQR,
       parabolic refinement; closer ones down to 0.3 / f_r when as prominent as half the median breath,
       ``breath_close_distance_factor``), each then moved to the top of the 0.08-1.0 Hz displacement within a
       quarter breath (``breath_peak_refine_band_hz``) [A]; ``BR = 60 (K-1) / (t_K - t_1)`` [P]. With the arm's poses
       (``ego_toward_m``), the mount's own slow motion toward the chest is subtracted first [A]
       (:mod:`..dsp.egomotion`; the paper's chain has no such step).
    9. With the radar board's IMU (``mount_toward_m``: the mount's path along the boresight rebuilt from
       the frames' accelerometer increments, high-passed above 0.4 Hz), the heart branch (6a and the
       heart waveform) runs steps 1-3 again on the bin turned back by it [A]: the arm's tracking jitter
       (0.5-5 Hz) is weighed by the second derivative like a heartbeat, and joint encoders do not see
       it (:mod:`..dsp.egomotion`; the paper's chain has no such step).
    """

    uses_ego_motion: ClassVar[bool] = True
    """The pipeline hands :meth:`estimate` the arm's slow motion (``ego_toward_m``)."""
    uses_mount_imu: ClassVar[bool] = True
    """The pipeline hands :meth:`estimate` the mount's path from the board's IMU (``mount_toward_m``)."""
    params: ChainParams = field(default_factory=ChainParams)
    name: str = "activevital"
    heart_method: Literal["periodicity", "harmonic-sum"] = "periodicity"
    """[enum] how the heart rate is found: step 6a (default) or the former spectral search 6b"""
    periodicity_band_hz: tuple[float, float] = (0.8, 6.0)
    """[Hz] band of the second derivative whose periodicity gives the heart rate [A, V]: its top is three
    times the heart band's (``params.heart_band_hz``, 2.0 Hz, 120 bpm), so the first three harmonics of
    every heart searched pass whole. The 0.8-4.0 Hz of the second-order DE and TI sources cut the third
    harmonic of any heart above 80 bpm and attenuated it from about 65 bpm on (the 4th-order edge); the
    second derivative weighs that harmonic by 9, and without it a fast heart's period rests on its first
    two harmonics, whose peaks at T/2 multiples (1.5 T) and breathing's ringing it confuses more often.
    The simulator's cardiac template has exactly three harmonics (our assumption, docs/simulator.md):
    what the band gains on people depends on their chest's cardiac motion in 4-6 Hz.
    Measured (SIMULATED, development seeds, 12 subjects x 16 windows, every window, static / active;
    captured heart-branch windows replayed offline, and ``python -m activevital.benchmarks.heart_dev
    --variant 'periodicity_band_hz=[0.8, 4.0]'`` reproduces them): see docs/results.md's changelog."""
    peak_fraction: float = 0.7
    """[-] the first autocorrelation peak at least this fraction of the highest is the period [A, V]"""
    burst_ratio: float = 3.0
    """[-] 1 s blocks of the second derivative whose RMS exceeds this times the median block are left
    out of the autocorrelation (body movement, :func:`~.second_order_de.burst_mask`); 0 keeps every
    sample [A, V]"""
    gain_window_s: float = 0.75
    """[s] the band-passed second derivative is divided by its own RMS over this moving window before
    the autocorrelation (:func:`~..dsp.gain.moving_rms_normalised`); 0 leaves it as it is [A, V]"""
    breath_harmonic_orders: int = 1
    """[-] step 6a: a heart rate on one of the lowest this many respiration harmonics inside the heart band
    (:func:`on_lowest_breath_harmonics`) gets no quality and the flag ``breath_harmonic``; 0 turns the
    rule off [A, V]"""
    breath_harmonic_tolerance_hz: float = 0.05
    """[Hz] step 6a: how near that harmonic counts as on it (3 bpm) [A, V]"""
    breath_harmonic_heart_third_db: float | None = -21.0
    """[dB] step 6a: a rate on the lowest respiration harmonic keeps its quality (and the gate judges
    it) when the heart displacement's line at three times the rate is no more than this below the line
    at the rate (:func:`~..dsp.spectrum.harmonic_level_db`, half width 0.03 Hz at the rate): a
    heartbeat has harmonics of its own, a breath's harmonic has at three times its frequency only the
    breath's far weaker harmonic of three times its order; the flag is then ``breath_harmonic_heart``.
    None refuses every such rate [A, V]. The third, not the second: a heart read at half its rate on a
    breath's harmonic has its own fundamental at twice the rate read, none at three times. SIMULATED
    (the simulator's cardiac template has three harmonics, the third 6 dB below the second,
    docs/simulator.md: our assumption): docs/results.md has the seeds and figures."""
    heart_harmonics: int = 4
    """[-] heart harmonics summed, each over its own band's floor, in the heart-line score; 1 is the
    paper's fundamental-only spectrum [A]"""
    subharmonic_ratio: float = 1.6
    """[-] even-over-odd harmonic evidence above which a pick moves to its double, in step 6b's spectrum
    and (since the sixteenth report run) for step 6a's period, halved by :func:`subharmonic_lag`; 0 turns
    the latter off [A, V]: on 60 s
    simulated windows (bench seed 0, 8 subjects; seeds 7 and 11, 6 subjects; heart-free seed 13) every
    ratio from 1.4 to 1.8 gives the same valid lines and no wrong one; 2.0 kept a 107 bpm heart at its
    half (53.7 bpm, even/odd 1.89, 10.4 dB, seed 0 active), 1.2 doubles true lines of slow hearts."""
    heart_hampel_threshold: float = 8.0
    """[-] tau of the Hampel filter of step 3 for the heart branch [A, V]; the breathing branch keeps
    ``params.hampel_threshold`` (3). Over ±6 samples (0.6 s, less than a beat) the systolic peaks of the
    phase difference are outliers by construction: at tau 3 the filter replaced 1.2 % of the samples of
    windows with a heart and 0.3 % of heart-free ones (SIMULATED, development seed 1000, static, 12
    subjects x 16 windows; active 1.1 and 0.8 %), flattening the beat the autocorrelation times; at 8 it
    replaces 0.01-0.05 %, still a guard against phase impulses. Chosen on captured heart-branch windows of
    development seeds 1000, 1100, 1800 and 1900 (12 subjects x 16 windows per paradigm, every window;
    tau 3, 4, 5, 6, 8, none, r 3 / 6 / 10), checked on 1910 and 1920 (docs/results.md); ``python -m
    activevital.benchmarks.heart_dev --variant heart_hampel_threshold=3`` gives a seed's before and after."""
    breath_peak_refine_band_hz: tuple[float, float] | None = (0.08, 1.0)
    """[Hz] step 8: each breath peak found on the 0.1-0.6 Hz band moves to the top of the displacement in
    this wider band within a quarter breath (at most 1 s); None leaves the peaks where the narrow band put
    them [A, V]. The narrow band rounds each breath's top toward its middle, by an amount that follows
    the breath's shape: on the simulator's breathing alone (Tobin et al. 1988's variability) the peaks
    fall 0.31 s early with a spread of 0.12 s from breath to breath, after the refinement 0.22 s with
    0.05 s (with a 4 Hz top 0.10 s with 0.10 s, and on radar data the heart and noise come in;
    ``tests/test_vitals_dsp.py``).
    The spread is what the breath intervals feel. BI MAE every window, static / active (SIMULATED,
    development seeds 1000 and 1100, 12 subjects x 75 s each; chosen on them among 0.8 / 1.0 / 1.2 /
    1.5 Hz tops and 0.5 / 1.0 s / a quarter-breath radius, with
    ``breath_peak_refine_max_mount_m``): 0.343 / 0.480 -> 0.295 / 0.346 s and 0.177 / 0.129 -> 0.125 /
    0.083 s; checked on 1980: 0.210 / 0.183 -> 0.147 / 0.123 s (docs/results.md)."""
    breath_close_distance_factor: float | None = 0.3
    """[-] step 8: breath peaks closer than the usual 0.6 periods, down to this fraction of the period,
    count when their prominence reaches ``breath_close_prominence_ratio`` times the median of the
    others (:func:`~..dsp.peaks.breath_peak_times`); None: the usual distance only [A, V]. On Tobin et
    al. 1988's uneven breaths the usual distance skipped short breaths (dev 1001: 8 true peaks in 7 of the
    statistics table's 30 recordings, intervals of 1.7-2.1 s in a 4.6 s rhythm), while a shorter
    distance alone added ripples on long exhales to the breath intervals. SIMULATED, every window:
    the statistics table's BR MAE on dev 1001 0.79 -> 0.29 /min with BI MAE static / active on dev 1000
    0.295 / 0.346 -> 0.295 / 0.345 s and 1100 0.125 / 0.083 unchanged (distance 0.35 alone: 0.30 /min,
    BI on 1000 0.355 / 0.389 s); the same from 0.2 to 0.35 periods and ratios 0.3-0.7; checked on dev
    1981 (statistics) and 1980 (BI): docs/results.md."""
    breath_close_prominence_ratio: float = 0.5
    """[-] step 8: prominence a close breath peak needs, as a fraction of the median prominence of the
    breaths found at the usual distance [A, V]"""
    breath_peak_refine_max_mount_m: float = 1e-3
    """[m] step 8: a window in which the arm's poses show the mount moving more than this toward or away
    from the chest (peak to peak) keeps its narrow-band peaks: the ego-motion correction takes out the
    mount's move only below 0.6 Hz, and in the refinement's wider band the rest of the move would set
    the tops (``tests/test_vitals_egomotion.py``: BI 0.16 s with it, 0.33 s without) [A]"""
    breath_max_order: int = 3
    """[-] highest respiration harmonic order that invalidates a heart line on it [A, V]"""
    breath_tolerance_hz: float = 0.08
    """[Hz] distance to a respiration harmonic that counts as on it [A, V]"""

    def estimate(
        self,
        phase: np.ndarray,
        fs_hz: float,
        wavelength_m: float,
        *,
        bin_signal: np.ndarray | None = None,
        neighbour_signals: np.ndarray | None = None,
        stamps_ns: np.ndarray | None = None,
        ego_toward_m: np.ndarray | None = None,
        mount_toward_m: np.ndarray | None = None,
    ) -> AlgorithmResult:
        """Estimate HR, BR and breath peaks of one window; see :class:`~.base.Algorithm` for inputs.

        ``ego_toward_m`` (M,) [m]: the radar mount's own slow motion toward the chest in this window
        (``arm/state``, :mod:`..dsp.egomotion`); the breathing branch runs steps 1-3 again on the bin
        turned back by it, the heart branch keeps the bin as the radar saw it [A].

        ``mount_toward_m`` (M,) [m]: the mount's path along the boresight from the radar board's IMU
        (:func:`~..dsp.egomotion.imu_toward_m`); the heart branch runs steps 1-3 on the bin turned back by
        it (step 9) [A]."""
        p = self.params
        phase = check_inputs(phase, fs_hz, wavelength_m)
        if bin_signal is not None and bin_signal.shape != phase.shape:
            raise ValueError(f"bin_signal shape {bin_signal.shape} differs from phase {phase.shape}")
        chest_phase = self._chest_phase(phase, bin_signal)
        refined, toward_m = self._refine(chest_phase, wavelength_m)
        breathing_m = toward_m
        if ego_toward_m is not None:
            if ego_toward_m.shape != phase.shape:
                raise ValueError(f"ego_toward_m shape {ego_toward_m.shape} differs from phase {phase.shape}")
            # The mount's move shortened the range of every reflector of the bin alike: turn the bin
            # back before the circle fit and the Hampel filter, which would otherwise clip the move.
            turn = (4.0 * np.pi / wavelength_m) * ego_toward_m
            _, breathing_m = self._front_end(
                phase + turn, None if bin_signal is None else bin_signal * np.exp(1j * turn), wavelength_m
            )
        refine = self.breath_peak_refine_band_hz
        if ego_toward_m is not None and np.ptp(ego_toward_m) > self.breath_peak_refine_max_mount_m:
            # the slow ego-motion taken out above stops at its cut-off: above it, in the wider band,
            # the mount's move is still there, and the refinement would chase it
            refine = None
        br, br_quality, peaks, breath_mm, breath_hz = breath_branch(
            breathing_m,
            fs_hz,
            p,
            refine_band_hz=refine,
            close_distance_factor=self.breath_close_distance_factor,
            close_prominence_ratio=self.breath_close_prominence_ratio,
        )
        heart_m = toward_m
        heart_tau = self.heart_hampel_threshold
        if mount_toward_m is not None:
            if mount_toward_m.shape != phase.shape:
                raise ValueError(
                    f"mount_toward_m shape {mount_toward_m.shape} differs from phase {phase.shape}"
                )
            # As for the breathing branch: turned back before the Hampel filter, which clips the jitter's
            # larger phase steps and leaves half of it behind when the path is subtracted after it.
            turn = (4.0 * np.pi / wavelength_m) * mount_toward_m
            _, heart_m = self._front_end(
                phase + turn,
                None if bin_signal is None else bin_signal * np.exp(1j * turn),
                wavelength_m,
                heart_tau,
            )
        elif heart_tau != p.hampel_threshold:
            _, heart_m = self._refine(chest_phase, wavelength_m, heart_tau)  # step 1 as for breathing

        heart_band = band_within_nyquist(p.heart_band_hz, fs_hz)
        if self.heart_method == "periodicity":
            hr, hr_quality = self._periodicity(heart_m, fs_hz, heart_band)
            flags: list[str] = []
            # the breaths' own rate (from their peaks) places the harmonics better than the line's bin
            breaths_hz = br / 60.0 if br is not None else breath_hz
            if hr is not None and on_lowest_breath_harmonics(
                hr / 60.0,
                breaths_hz,
                heart_band[0],
                orders=self.breath_harmonic_orders,
                tolerance_hz=self.breath_harmonic_tolerance_hz,
            ):
                least_db = self.breath_harmonic_heart_third_db
                third = (
                    None if least_db is None else harmonic_level_db(heart_m, fs_hz, hr / 60.0, 3, nfft=p.nfft)
                )
                if third is not None and least_db is not None and third >= least_db:
                    flags.append("breath_harmonic_heart")
                else:
                    hr_quality = None
                    flags.append("breath_harmonic")
        else:
            hr, hr_quality, flags = self._harmonic_sum(refined, fs_hz, heart_band, breath_hz)
        heart_mm = band_limited_waveform(heart_m, fs_hz, *heart_band) * 1e3
        return AlgorithmResult(hr, br, peaks, hr_quality, br_quality, breath_mm, heart_mm, flags)

    def _front_end(
        self,
        phase: np.ndarray,
        bin_signal: np.ndarray | None,
        wavelength_m: float,
        hampel_threshold: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps 1-3: the refined phase difference and the chest displacement toward the radar [m];
        ``hampel_threshold`` replaces ``params.hampel_threshold`` (the heart branch's)."""
        return self._refine(self._chest_phase(phase, bin_signal), wavelength_m, hampel_threshold)

    def _chest_phase(self, phase: np.ndarray, bin_signal: np.ndarray | None) -> np.ndarray:
        """Step 1: the chest bin's phase, with the static in-bin component removed when it can be."""
        if self.params.circle_fit and bin_signal is not None:
            centre = circle_fit_center(bin_signal)
            if centre != 0j:
                return unwrapped_phase(bin_signal, center=centre)
        return phase

    def _refine(
        self, phase: np.ndarray, wavelength_m: float, hampel_threshold: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Steps 2-3 on the chest phase: the refined difference and the displacement toward the radar [m]."""
        p = self.params
        tau = p.hampel_threshold if hampel_threshold is None else hampel_threshold
        refined, _ = hampel(phase_difference(phase), p.hampel_half_window, tau, kappa=p.hampel_kappa)
        # chest displacement toward the radar: breathing in brings the chest closer (phase falls)
        toward_m = -np.concatenate(([0.0], np.cumsum(refined))) * (wavelength_m / (4.0 * np.pi))
        return refined, toward_m

    def _periodicity(
        self, toward_m: np.ndarray, fs_hz: float, heart_band: tuple[float, float]
    ) -> tuple[float | None, float | None]:
        """Step 6a: HR from the autocorrelation of the band-passed second derivative [A]."""
        band = band_within_nyquist(self.periodicity_band_hz, fs_hz)
        accel = sosfiltfilt(butter_bandpass(band, fs_hz, 4), second_derivative(toward_m, fs_hz))
        weights = burst_mask(accel, fs_hz, self.burst_ratio) if self.burst_ratio > 0 else None
        if self.gain_window_s > 0:
            accel = moving_rms_normalised(accel, fs_hz, self.gain_window_s)
        kept = accel if weights is None else accel * weights

        def halve_a_subharmonic(acf: np.ndarray, lag: int, lo: int, hi: int) -> int:
            return subharmonic_lag(
                acf, lag, lo, hi, kept, fs_hz, self.subharmonic_ratio, nfft=self.params.nfft
            )

        return autocorrelation_rate(
            accel,
            fs_hz,
            60.0 * heart_band[0],
            60.0 * heart_band[1],
            fraction=self.peak_fraction,
            weights=weights,
            revise_lag=halve_a_subharmonic if self.subharmonic_ratio > 0 else None,
        )

    def _harmonic_sum(
        self, refined: np.ndarray, fs_hz: float, heart_band: tuple[float, float], breath_hz: float | None
    ) -> tuple[float | None, float | None, list[str]]:
        """Step 6b: the harmonic-sum spectral search and its breath-harmonic rule [A]."""
        p = self.params
        freqs, spectrum = magnitude_spectrum(refined, fs_hz, p.nfft)
        response = fir_band_response(
            fs_hz, *heart_band, scaled_taps(p.heart_fir_taps, fs_hz), freqs.size * 2 - 2
        )
        heart_spectrum = gaussian_smooth(response * spectrum, freqs[1] - freqs[0], p.gaussian_sigma_hz)
        terms = harmonic_terms(
            freqs,
            gaussian_smooth(spectrum, freqs[1] - freqs[0], p.gaussian_sigma_hz),
            heart_band,
            self.heart_harmonics,
            fundamental=heart_spectrum,
        )
        heart_score = terms.sum(axis=0)
        peak = choose_heart_peak(freqs, terms, heart_band, subharmonic_ratio=self.subharmonic_ratio)
        hr = hr_quality = None
        flags: list[str] = []
        if peak is not None:
            heart_hz = spectral_centroid(
                freqs,
                heart_score,
                *heart_band,
                mode=p.centroid_mode,
                peak_index=peak,
                local_half_width_hz=p.local_half_width_hz,
            )
            if heart_hz is not None:
                hr = 60.0 * heart_hz
                hr_quality = peak_to_floor_db(
                    freqs, heart_score, *heart_band, float(freqs[peak]), exclude_hz=p.quality_exclude_hz
                )
                if p.harmonic_aware and on_breath_harmonic(
                    float(freqs[peak]),
                    breath_hz,
                    max_order=self.breath_max_order,
                    tolerance_hz=self.breath_tolerance_hz,
                ):
                    hr_quality = None
                    flags.append("breath_harmonic")
        return hr, hr_quality, flags

    def reset(self) -> None:
        """Nothing to forget: every window stands alone."""
