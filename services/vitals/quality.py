"""Per-frame and per-window quality: defective frames, body motion, spectral peak-to-floor ratio."""

from __future__ import annotations

import bisect
import math
from enum import IntFlag
from typing import Literal

import numpy as np

__all__ = [
    "HR_GATE_JUDGES_BODY_MOTION",
    "HR_GATE_RATE_EDGES_BPM",
    "HR_MAX_JUMP_BPM",
    "HR_QUALITY_THRESHOLDS",
    "HR_QUALITY_THRESHOLDS_ON_ARM",
    "FrameDefect",
    "adc_rails",
    "band_energy_ratio_db",
    "body_motion_samples",
    "frame_defects",
    "hr_quality_threshold",
    "hr_rate_band",
    "peak_to_floor_db",
]

HR_GATE_RATE_EDGES_BPM: tuple[float, ...] = (60.0, 70.0, 80.0)
"""[bpm] the HR gate's rate bands: below 60, 60-70, 70-80 and from 80 bpm on. Each algorithm has one gate
per band, set on the heart-free windows whose (wrong) rate fell in it [A, V]. Why: where a window without
a heartbeat finds its period is not spread over the heart band but a property of the chain (ours: 87 %
of the heart-free windows of development seeds 1000, 1100, 1800 and 1900 at 55-80 bpm, where the
band-passed second derivative of a breathing chest rings; 5 % on a fixed mount and 10 % on the arm
from 80 bpm on, of the six `GATE_SEEDS`), so one gate over all
rates failed the fast hearts to keep out the slow rates' noise. A gate per band passes at most 10 % of
the heart-free windows in each band, and so of all of them; no band's gate lies more than
:data:`~activevital.evaluation.gates.BAND_FLOOR_BELOW_DB` below the gate over every band, because what
passes a band that heart-free windows seldom reach is a heart read at a multiple of its rate. Chosen on
development seeds 1000, 1100, 1800, 1900, 1910 and 1920, each scored under the gates of the other five
(docs/results.md)."""

HR_QUALITY_THRESHOLDS: dict[str, tuple[float, ...]] = {
    "activevital": (-3.0, -2.6, -5.8, -6.1),
    "activevital-paper": (11.6, 11.6, 11.6, 10.0),
    "second-order-de": (-6.4, -6.5, -7.6, -8.9),
    "bandpass": (17.4, 16.5, 14.2, 17.2),
    "scattering-model": (16.3, 13.5, 12.8, 12.8),
    "ti": (0.1, 0.2, -1.1, 0.1),
}
"""[dB] per algorithm and rate band (:data:`HR_GATE_RATE_EDGES_BPM`): the HR quality
(``AlgorithmResult.hr_quality_db``, each algorithm's own figure, see its class) at or above which a
window's HR is valid when the radar is on a fixed mount (the pipeline is handed no arm state; on the arm,
:data:`HR_QUALITY_THRESHOLDS_ON_ARM`), by the band the window's HR falls in. Each is the 90th percentile
of its algorithm's quality over the static heart-free control windows (``heart.present = false``) of
the measurement span whose HR fell in that band, so that at most 10 % of them pass; a band with fewer
than :data:`~activevital.evaluation.gates.MIN_BAND_WINDOWS` such windows takes the percentile over every
band, and none lies more than :data:`~activevital.evaluation.gates.BAND_FLOOR_BELOW_DB` below that one;
rounded up to 0.1 dB. The arm's is the same over the active windows. Calibrated by
``activevital bench gates --workers 2 --json`` (SIMULATED, development seeds 1000, 1100, 1800, 1900,
1910 and 1920 pooled, 16 subjects each x 75 s per paradigm, 534 s; on the simulator and chain of the
twenty-fifth report run). Ours recalibrated alone after the heart's-third-harmonic exception to the
breath-harmonic rule (``bench gates --algorithm activevital --workers 2``, 635 s): the static 90th
percentiles per band -3.07 / -2.61 / -5.90 / -8.76 dB over 499 / 1310 / 424 / 108 windows, -3.17 over
every band, so the fastest band's gate is the floor, -6.1; on the arm -5.91 / -5.40 / -6.21 / -10.55
over 480 / 1251 / 572 / 246 windows, -5.85 over every band, the fastest band -8.8. A seed's draw of 16
subjects passes 4.5-12.1 % of ours on a fixed mount and 5.8-17.7 % on the arm under the gates of the
other five (the JSON's ``held_out``; 4.5-11.8 and 5.2-16.6 % before that exception, 2.4-14.5 % on the
simulator before the twenty-third run). The figures differ in kind:
``activevital`` and ``second-order-de`` report an autocorrelation confidence (r = 0.5 is 0 dB), ``ti``
TI's energy ratio, the others a spectral peak-to-floor ratio. The pipeline setting
``hr_min_quality_db`` overrides both tables, at every rate, for one run. Until the twenty-second report
run one gate served every rate (-1.8 dB for ours here, -4.9 on the arm; docs/results.md)."""

HR_QUALITY_THRESHOLDS_ON_ARM: dict[str, tuple[float, ...]] = {
    "activevital": (-5.9, -5.3, -6.2, -8.8),
    "activevital-paper": (11.2, 11.2, 11.2, 8.8),
    "second-order-de": (-9.6, -8.2, -8.9, -11.0),
    "bandpass": (16.9, 16.3, 13.8, 16.7),
    "scattering-model": (15.9, 12.8, 12.2, 12.2),
    "ti": (-0.1, 0.1, -1.2, -3.1),
}
"""[dB] per algorithm and rate band: the HR gate of a radar on the arm (the pipeline is handed arm states
within the window or the one before it), from the active heart-free control windows from the first
hold, by the run and rule of :data:`HR_QUALITY_THRESHOLDS`."""

HR_GATE_JUDGES_BODY_MOTION: frozenset[str] = frozenset({"activevital"})
"""Algorithms whose HR a window's body motion (``body_motion_samples``) does not refuse: their HR quality
gate judges it; body motion refuses every algorithm's BR, and arm motion both [A, V]. The pipeline
setting ``body_motion_refuses_hr`` overrides it for one run. Ours only, because only ours keeps its
accuracy there. SIMULATED, every window of development seeds 1000 and 1100 (12 subjects x 75 s, static
and active) scored gated, body motion refusing the HR / not: ours 0.55 bpm at 129 of 192 windows ->
0.58 at 153 (static, 1000), 0.79 at 95 -> 0.80 at 120 (active, 1000), 1.07 at 153 -> 1.03 at 166
and 0.87 at 145 -> 0.86 at 155 (1100); second-order DE 0.58 -> 1.07 and 3.98 -> 5.92 bpm static. On
the report seeds with the rule for every chain (report run 26, docs/results.md) the heart-free
windows passing TI's gate went 11 -> 55 of 336 and second-order DE's 16 -> 33: their quality figures
rise with a movement, ours (an autocorrelation confidence after the moving-RMS gain) does not (24 -> 30)."""

HR_MAX_JUMP_BPM: dict[str, float] = {"activevital": 15.0}
"""[bpm] per algorithm: the pipeline's HR-jump rule (a valid HR this far from the last valid one is held
invalid, see ``VitalsPipeline._hr_jumps``); an algorithm without an entry has no such rule (the
paper's chain and the baselines: their sources describe none). The pipeline setting
``hr_max_jump_bpm`` overrides it for one run. For ours it is nearly neutral on the development set
(SIMULATED, seed 1000, 14 subjects x 50 s: gated HR MAE static 0.83 bpm at 63.3 % coverage with it,
0.84 at 64.3 % without; active unchanged)."""


def hr_rate_band(hr_bpm: float) -> int:
    """Index of the rate band of :data:`HR_GATE_RATE_EDGES_BPM` that ``hr_bpm`` falls in (an edge starts
    the band above it)."""
    return bisect.bisect_right(HR_GATE_RATE_EDGES_BPM, hr_bpm)


def hr_quality_threshold(algorithm: str, mount: Literal["fixed", "arm"] = "fixed", *, hr_bpm: float) -> float:
    """The HR gate [dB] of ``algorithm`` for a window whose HR is ``hr_bpm``, with the radar on a fixed
    mount (:data:`HR_QUALITY_THRESHOLDS`) or on the arm (:data:`HR_QUALITY_THRESHOLDS_ON_ARM`).

    Raises
    ------
    KeyError
        For a name without a threshold (every registered algorithm has both; a test checks it).
    ValueError
        For a mount other than ``fixed`` or ``arm``, or an HR that is not a finite number.
    """
    tables = {"fixed": HR_QUALITY_THRESHOLDS, "arm": HR_QUALITY_THRESHOLDS_ON_ARM}
    if mount not in tables:
        raise ValueError(f"mount must be 'fixed' or 'arm', got {mount!r}")
    if not math.isfinite(hr_bpm):
        raise ValueError(f"hr_bpm must be a finite rate, got {hr_bpm!r}")
    try:
        gates = tables[mount][algorithm]
    except KeyError:
        raise KeyError(f"no HR quality threshold for algorithm {algorithm!r} on a {mount} mount") from None
    return gates[hr_rate_band(hr_bpm)]


class FrameDefect(IntFlag):
    """Why a frame cannot be trusted; any defect in a window makes the window invalid [A]."""

    NONE = 0
    ZEROS = 1  # every sample is zero: the source delivered an empty buffer
    SATURATED = 2  # samples at the ADC rails, or the source's SATURATED flag
    STUCK_RX = 4  # one receiver's samples are all equal: a dead or stuck channel
    INCOMPLETE = 8  # the source's INCOMPLETE flag or missing bytes (zero-filled)
    FRAME_RATE = 16  # stamped off the configured frame period: the slow-time rate is not the config's


FLAG_NAMES: dict[FrameDefect, str] = {
    FrameDefect.ZEROS: "zeros",
    FrameDefect.SATURATED: "saturated",
    FrameDefect.STUCK_RX: "stuck_rx",
    FrameDefect.INCOMPLETE: "incomplete",
    FrameDefect.FRAME_RATE: "frame_rate",
}


def adc_rails(sample_dtype: str, adc_bits: int) -> tuple[int, int]:
    """Lowest and highest code of an ADC of ``adc_bits`` delivered as ``sample_dtype`` [ADC counts].

    Signed samples span ``[-2^(b-1), 2^(b-1) - 1]``, offset-binary (uint16) ``[0, 2^b - 1]``.
    """
    if not 1 <= adc_bits <= 16:
        raise ValueError(f"adc_bits must be 1..16, got {adc_bits}")
    if sample_dtype == "uint16":
        return 0, 2**adc_bits - 1
    if sample_dtype == "int16":
        return -(2 ** (adc_bits - 1)), 2 ** (adc_bits - 1) - 1
    raise ValueError(f"sample_dtype must be 'int16' or 'uint16', got {sample_dtype!r}")


def frame_defects(
    adc: np.ndarray, rails: tuple[int, int], *, incomplete: bool = False, saturated: bool = False
) -> FrameDefect:
    """Defects of one frame of raw samples, shape (rx, chirps, samples) [A].

    ``incomplete`` and ``saturated`` pass the source's own flags. A frame that reaches the rails is
    flagged saturated: the phase of a clipped echo is not the chest's. The zero test checks the raw
    samples, so an offset-binary frame of zeros (every sample at the bottom rail) counts as zeros.
    """
    if adc.ndim != 3:
        raise ValueError(f"adc must have shape (rx, chirps, samples), got {adc.shape}")
    per_rx = adc.reshape(adc.shape[0], -1)
    high = per_rx.max(axis=1)
    low = per_rx.min(axis=1)
    defects = FrameDefect.NONE
    if incomplete:
        defects |= FrameDefect.INCOMPLETE
    if not high.any() and not low.any():
        return defects | FrameDefect.ZEROS
    if saturated or high.max() >= rails[1] or low.min() <= rails[0]:
        defects |= FrameDefect.SATURATED
    if (high == low).any():
        defects |= FrameDefect.STUCK_RX
    return defects


def body_motion_samples(
    phase_difference: np.ndarray,
    fs: float,
    *,
    block_s: float = 1.0,
    burst_ratio: float = 4.0,
    max_step_rad: float = 0.8 * np.pi,
) -> np.ndarray:
    """Body movement from the radar itself, and where it is: a burst of phase-derivative energy [A].

    The RMS of the phase difference is taken in blocks of ``block_s``; breathing alone keeps every
    block within a small factor of the median block (its velocity is smooth), while a posture change or
    a gesture makes one block ``burst_ratio`` times larger. A run of steps above ``max_step_rad`` means
    the chest moved faster than unwrapping can follow (lambda/4 per frame) and also counts.

    Parameters
    ----------
    phase_difference : numpy.ndarray
        [rad per sample], shape (M,), the difference *before* impulse removal.
    fs : float
        Sample rate [Hz].

    Returns
    -------
    numpy.ndarray
        (M,) bool: True on the samples of each burst block and of each run of fast steps (the window
        holds body movement when any is True). A trailing partial block is never a burst.
    """
    if not fs > 0:
        raise ValueError(f"fs must be positive, got {fs}")
    moving = np.zeros(phase_difference.size, dtype=bool)
    block = max(2, round(block_s * fs))
    count = phase_difference.size // block
    if count < 3:
        return moving
    blocks = phase_difference[: count * block].reshape(count, block)
    rms = np.sqrt(np.mean(blocks * blocks, axis=1))
    median = float(np.median(rms))
    if median > 0:
        moving[: count * block] = np.repeat(rms > burst_ratio * median, block)
    # a run of steps near pi: faster than unwrapping can follow (isolated slips are Hampel's job)
    fast = np.abs(phase_difference) > max_step_rad
    run = fast[1:] & fast[:-1]
    moving[1:] |= run
    moving[:-1] |= run
    return moving


def peak_to_floor_db(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    low_hz: float,
    high_hz: float,
    peak_hz: float,
    *,
    exclude_hz: float = 0.1,
) -> float | None:
    """Spectral peak-to-floor ratio [dB] of the line at ``peak_hz`` inside a band [A].

    Peak: the largest magnitude within ``peak_hz ± exclude_hz / 2``. Floor: the median magnitude of the
    band outside ``peak_hz ± exclude_hz``. ``20 log10(peak / floor)``; None when the floor is zero or
    the band has no sample outside the exclusion.
    """
    if freqs.shape != spectrum.shape:
        raise ValueError("freqs and spectrum must have the same shape")
    band = (freqs >= low_hz) & (freqs <= high_hz)
    near = band & (np.abs(freqs - peak_hz) <= 0.5 * exclude_hz)
    rest = band & (np.abs(freqs - peak_hz) > exclude_hz)
    if not near.any() or not rest.any():
        return None
    floor = float(np.median(spectrum[rest]))
    peak = float(spectrum[near].max())
    if not floor > 0 or not peak > 0:
        return None
    return float(20.0 * np.log10(peak / floor))


def band_energy_ratio_db(
    freqs: np.ndarray,
    spectrum: np.ndarray,
    low_hz: float,
    high_hz: float,
    peak_hz: float,
    *,
    half_width_hz: float = 0.1,
) -> float | None:
    """Energy near a line over the energy of the rest of the band [dB] (TI's heart confidence) [S, A].

    ``10 log10(sum |X|^2 within peak_hz ± half_width_hz / sum |X|^2 elsewhere in the band)``, both
    inside ``[low_hz, high_hz]``; None when either part is empty or holds no energy. TI's demo divides
    the energy of the peak's neighbourhood by the rest of the band; the dB scale is ours.
    """
    if freqs.shape != spectrum.shape:
        raise ValueError("freqs and spectrum must have the same shape")
    band = (freqs >= low_hz) & (freqs <= high_hz)
    near = band & (np.abs(freqs - peak_hz) <= half_width_hz)
    rest = band & ~near
    power = np.asarray(spectrum, dtype=np.float64) ** 2
    peak, other = float(power[near].sum()), float(power[rest].sum())
    if not peak > 0 or not other > 0:
        return None
    return float(10.0 * np.log10(peak / other))
