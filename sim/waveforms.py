"""Breathing and heartbeat waveforms generated from exact event times.

Both generators draw their events first and build the waveform around them, so ground truth is exact by
construction (dsp-and-sim.md 3.3's analytic generator: the phase advances by 2*pi per cycle, piecewise
linearly between events; an event is a whole multiple of 2*pi).

Breathing [A]: breath intervals are log-normal with coefficient of variation ``rate_variability`` and
AR(1) correlation 0.5 between neighbours (slow rate drifts, as in breathmetrics-like data [S:
neurokit2 rsp_simulate gave CV 8-11 % at 12/min]). A cycle runs from one breath peak (end of inhalation,
maximum anterior displacement) to the next: a passive, time-warped raised-cosine exhalation that falls
fast and approaches the end-expiratory level slowly, then a raised-cosine inhalation over
``inhale_fraction`` of the cycle (about 0.4 [S: I:E ratio about 1:1.5]). Each breath has its own depth
(CV ``depth_variability``) and inhale fraction, so the waveform is neither sinusoidal nor periodic; it
is continuous with zero slope at every peak, so the peak times are the waveform's exact maxima.

Heart [A]: inter-beat intervals carry respiratory sinus arrhythmia (shortest at mid-inhalation) and an
AR(1) term, together giving ``hrv_sdnn_ms``. A beat time is the electrical (R-peak-like) event; the
chest-wall template is a systolic outward pulse 0.10 s after the beat and a smaller diastolic return at
0.30 s, its peak-to-peak normalised to 1, and overlapping templates add, so the motion is continuous.
Instantaneous rates are 60 / (the interval between the events around t), held constant between events.
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import Breathing, Heart

_AR_BREATH = 0.5
_AR_HEART = 0.7
_EXHALE_WARP = 0.7  # <1 makes the exhalation fall faster at first: passive recoil [A]
_SYSTOLE_S, _SYSTOLE_WIDTH_S = 0.10, 0.03
_DIASTOLE_S, _DIASTOLE_WIDTH_S, _DIASTOLE_GAIN = 0.30, 0.06, 0.4
_TEMPLATE_SUPPORT_S = 0.8
_MIN_RR_S, _MAX_RR_S = 0.3, 2.0


def _ar1_normal(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    """Unit-variance AR(1) sequence of length ``n``."""
    z = rng.standard_normal(n)
    out = np.empty(n)
    out[0] = z[0]
    scale = math.sqrt(1.0 - rho * rho)
    for i in range(1, n):
        out[i] = rho * out[i - 1] + scale * z[i]
    return out


class BreathingWaveform:
    """Respiratory displacement with exact breath-peak times.

    Parameters
    ----------
    settings
        Breathing parameters of the scenario.
    rng
        Generator of the draws (its state is consumed).
    t_end_s
        [s] events are generated beyond this time so that every t in [0, t_end_s] lies inside a cycle.
    """

    def __init__(self, settings: Breathing, rng: np.random.Generator, t_end_s: float) -> None:
        mean_interval = 60.0 / settings.rate_bpm
        n = math.ceil((t_end_s + 4.0 * mean_interval) / (mean_interval * 0.5)) + 4
        sigma = math.sqrt(math.log(1.0 + settings.rate_variability**2))
        intervals = mean_interval * np.exp(sigma * _ar1_normal(rng, n, _AR_BREATH) - 0.5 * sigma * sigma)
        intervals = np.clip(intervals, 0.35 * mean_interval, 3.0 * mean_interval)
        first = -rng.uniform(0.0, 1.0) * intervals[0]
        peaks = first + np.concatenate([[0.0], np.cumsum(intervals)])
        keep = int(np.searchsorted(peaks, t_end_s + mean_interval)) + 2
        self.peaks_s = peaks[:keep]
        self.intervals_s = np.diff(self.peaks_s)
        depth = 1.0 + settings.depth_variability * rng.standard_normal(keep)
        self.depths_mm = settings.depth_mm * np.clip(depth, 0.3, 2.0)
        self.inhale_fraction = np.clip(
            settings.inhale_fraction + 0.03 * rng.standard_normal(keep - 1), 0.15, 0.85
        )

    def cycle_index(self, t_s: np.ndarray | float) -> np.ndarray:
        """Index k of the cycle [peak k, peak k+1) holding each time."""
        k = np.searchsorted(self.peaks_s, t_s, side="right") - 1
        return np.clip(k, 0, len(self.intervals_s) - 1)

    def displacement_mm(self, t_s: np.ndarray | float) -> np.ndarray:
        """[mm] anterior displacement above the end-expiratory level at the sternum, same shape as t."""
        t = np.asarray(t_s, dtype=float)
        k = self.cycle_index(t)
        x = np.clip((t - self.peaks_s[k]) / self.intervals_s[k], 0.0, 1.0)
        exhale = 1.0 - self.inhale_fraction[k]
        in_exhale = x < exhale
        xe = np.clip(x / exhale, 0.0, 1.0) ** _EXHALE_WARP
        xi = np.clip((x - exhale) / (1.0 - exhale), 0.0, 1.0)
        falling = self.depths_mm[k] * 0.5 * (1.0 + np.cos(np.pi * xe))
        rising = self.depths_mm[k + 1] * 0.5 * (1.0 - np.cos(np.pi * xi))
        return np.where(in_exhale, falling, rising)

    def cycle_fraction(self, t_s: float) -> tuple[float, float]:
        """(fraction of the current cycle elapsed, inhale fraction of that cycle) at ``t_s``."""
        k = int(self.cycle_index(t_s))
        x = (t_s - self.peaks_s[k]) / self.intervals_s[k]
        return float(x), float(self.inhale_fraction[k])


def _heart_template(tau_s: np.ndarray) -> np.ndarray:
    systole = np.exp(-0.5 * ((tau_s - _SYSTOLE_S) / _SYSTOLE_WIDTH_S) ** 2)
    diastole = np.exp(-0.5 * ((tau_s - _DIASTOLE_S) / _DIASTOLE_WIDTH_S) ** 2)
    shape = systole - _DIASTOLE_GAIN * diastole
    return np.where((tau_s >= 0.0) & (tau_s < _TEMPLATE_SUPPORT_S), shape, 0.0)


_TEMPLATE_GRID = np.linspace(0.0, _TEMPLATE_SUPPORT_S, 4001)
_TEMPLATE_VALUES = _heart_template(_TEMPLATE_GRID)
_TEMPLATE_P2P = float(_TEMPLATE_VALUES.max() - _TEMPLATE_VALUES.min())


class HeartWaveform:
    """Cardiac chest-wall displacement (unit peak-to-peak template) with exact beat times.

    Parameters
    ----------
    settings
        Heart parameters of the scenario.
    breathing
        The breathing waveform, whose phase modulates the intervals (respiratory sinus arrhythmia).
    rng
        Generator of the draws.
    t_end_s
        [s] beats are generated beyond this time.
    """

    def __init__(
        self, settings: Heart, breathing: BreathingWaveform, rng: np.random.Generator, t_end_s: float
    ) -> None:
        rr0 = 60.0 / settings.rate_bpm
        sdnn = settings.hrv_sdnn_ms * 1e-3
        rsa = sdnn / rr0  # RSA share: variance sdnn^2 / 2 [A]
        noise_sd = sdnn / math.sqrt(2.0)
        n = math.ceil((t_end_s + 4.0) / (rr0 * 0.5)) + 8
        ar = _ar1_normal(rng, n, _AR_HEART)
        beats = [-rng.uniform(0.0, 1.0) * rr0 - _TEMPLATE_SUPPORT_S]
        i = 0
        while beats[-1] < t_end_s + 2.0 * rr0 + 1.0 and i < n:
            x, inhale = breathing.cycle_fraction(beats[-1])
            mid_inhale = 1.0 - 0.5 * inhale
            rr = rr0 * (1.0 - rsa * math.cos(2.0 * math.pi * (x - mid_inhale))) + noise_sd * ar[i]
            beats.append(beats[-1] + min(_MAX_RR_S, max(_MIN_RR_S, rr)))
            i += 1
        self.beats_s = np.asarray(beats)
        self.intervals_s = np.diff(self.beats_s)

    def beat_index(self, t_s: np.ndarray | float) -> np.ndarray:
        """Index j of the interval [beat j, beat j+1) holding each time."""
        j = np.searchsorted(self.beats_s, t_s, side="right") - 1
        return np.clip(j, 0, len(self.intervals_s) - 1)

    def displacement(self, t_s: np.ndarray | float) -> np.ndarray:
        """[-] chest-wall motion in units of its peak-to-peak (outward positive), same shape as t."""
        t = np.asarray(t_s, dtype=float)
        j = self.beat_index(t)
        total = np.zeros_like(t)
        # The template lasts 0.8 s and beats are >= 0.3 s apart: three beats can overlap.
        for back in range(3):
            jj = np.maximum(j - back, 0)
            total = total + _heart_template(t - self.beats_s[jj]) * (j - back >= 0)
        return total / _TEMPLATE_P2P
