"""Breathing and heartbeat waveforms generated from exact event times.

Both generators draw their events first and build the waveform around them, so ground truth is exact by
construction (dsp-and-sim.md 3.3's analytic generator: the phase advances by 2*pi per cycle, piecewise
linearly between events; an event is a whole multiple of 2*pi). Sources and ranges of every parameter:
docs/simulator.md.

Breathing: breath intervals are log-normal with coefficient of variation ``rate_variability`` and AR(1)
correlation 0.26 between neighbours (short-term memory, docs/simulator.md). A cycle runs from one breath
peak (end of inhalation, maximum anterior displacement) to the next: a passive exhalation, an exponential decay
``exp(-u^1.5 / tau)`` of the warped exhale time ``u = 1 - (1 - t / T_e)^2`` (``tau`` is
``exhale_time_constant``; the warps round the peak and bring the flow to zero at end-expiration), then
an active inhalation over ``inhale_fraction`` of the cycle whose volume rises as ``1 - (1 - S)^2`` with
``S`` the cubic smoothstep of the inhale time (flow zero at both ends, highest early: a parabolic
volume profile with smooth ends). The volume is C1 everywhere, so its harmonics fall as 1/k^3. Toward fast rates the
shape blends into a raised cosine (weight a smoothstep from ``sinusoidal_above_bpm`` - 8 /min to
``sinusoidal_above_bpm``, the inhale fraction moving toward one half with it): at fast rates the
exhalation has no time to reach its plateau. Each breath has its own depth (CV ``depth_variability``,
AR(1) 0.30 between neighbours) and inhale fraction (SD ``inhale_fraction_sd``). Sighs multiply one
breath's depth.
Breath holds (``apneas``) stop the breathing clock: the chest stays where it was and every later breath
moves later by the hold's length, so the event times stay exact.

Heart: inter-beat intervals follow the breathing with respiratory sinus arrhythmia (heart rate highest at
mid-inhalation, a swing of ``rsa_bpm`` peak to peak) plus an AR(1) term that makes up the rest of
``hrv_sdnn_ms``. A beat time is the electrical (R-peak-like) event. The chest-wall motion is a smooth
systole/diastole template defined in beat phase ``psi`` (0 at a beat, 2*pi at the next) by its first
three harmonics: ``cos(psi - p1) + r2 cos(2 psi - p2) + r3 cos(3 psi - p3)`` with ``r2`` from
``second_harmonic_db`` and ``r3 = r2 / 2``; the harmonics peak together 0.15 s after the beat (the
systolic outward motion), so the fundamental dominates whenever ``second_harmonic_db < 0``. Its peak to
peak is normalised to 1. Instantaneous rates are 60 / (the interval between the events around t).
"""

from __future__ import annotations

import math

import numpy as np

from .scenario import Apnea, Breathing, Heart, Sigh

# Lag-1 autocorrelations of breath-to-breath variation at rest: expiratory time 0.26 +- 0.12 (the
# intervals'), tidal volume 0.30 +- 0.15 (the depths') [S: Tobin et al. 1995, docs/simulator.md].
_AR_BREATH = 0.26
_AR_DEPTH = 0.30
_AR_HEART = 0.7
_EXHALE_WARP = 1.5  # > 1 gives the peak zero slope (a rounded end of inspiration) [A]
_SINE_BLEND_WIDTH_BPM = 8.0
_SYSTOLE_PEAK_S = 0.15  # [s] after the beat: the precordial outward motion of early systole [A]
_THIRD_HARMONIC_RATIO = 0.5
_MIN_RR_S, _MAX_RR_S = 0.3, 2.0


def _clip(x: np.ndarray | float, low: np.ndarray | float, high: np.ndarray | float) -> np.ndarray:
    """``np.clip`` by two ufuncs: the same values without its wrapper's cost on the per-frame scalars."""
    return np.minimum(np.maximum(x, low), high)


def _ar1_normal(rng: np.random.Generator, n: int, rho: float) -> np.ndarray:
    """Unit-variance AR(1) sequence of length ``n``."""
    z = rng.standard_normal(n)
    out = np.empty(n)
    out[0] = z[0]
    scale = math.sqrt(1.0 - rho * rho)
    for i in range(1, n):
        out[i] = rho * out[i - 1] + scale * z[i]
    return out


def _smoothstep(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


class BreathingClock:
    """Maps scenario time to breathing time, which stands still during breath holds.

    Parameters
    ----------
    apneas
        Breath holds (scenario time); overlapping holds merge.
    """

    def __init__(self, apneas: list[Apnea]) -> None:
        spans: list[list[float]] = []
        for hold in sorted(apneas, key=lambda a: a.start_s):
            start, end = hold.start_s, hold.start_s + hold.duration_s
            if spans and start <= spans[-1][1]:
                spans[-1][1] = max(spans[-1][1], end)
            else:
                spans.append([start, end])
        self.starts_s = np.array([s for s, _ in spans], float)
        self.durations_s = np.array([e - s for s, e in spans], float)
        # Breathing time at which each hold starts.
        self._breath_starts_s = self.starts_s - np.concatenate([[0.0], np.cumsum(self.durations_s)[:-1]])

    def breath_time(self, t_s: np.ndarray | float) -> np.ndarray:
        """[s] breathing time of scenario time ``t_s`` (same shape)."""
        t = np.asarray(t_s, float)
        if not len(self.starts_s):
            return t
        held = _clip(t[..., None] - self.starts_s, 0.0, self.durations_s).sum(axis=-1)
        return t - held

    def scenario_time(self, tau_s: np.ndarray) -> np.ndarray:
        """[s] scenario time of breathing times ``tau_s`` (events never fall inside a hold)."""
        tau = np.asarray(tau_s, float)
        if not len(self.starts_s):
            return tau
        shift = (tau[..., None] > self._breath_starts_s) * self.durations_s
        return tau + shift.sum(axis=-1)

    def holding(self, t_s: float) -> bool:
        """True while a breath hold is in progress at ``t_s``."""
        return bool(((t_s >= self.starts_s) & (t_s < self.starts_s + self.durations_s)).any())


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
    apneas, sighs
        Breath holds and sighs (scenario time).
    """

    def __init__(
        self,
        settings: Breathing,
        rng: np.random.Generator,
        t_end_s: float,
        apneas: list[Apnea] | None = None,
        sighs: list[Sigh] | None = None,
    ) -> None:
        self.clock = BreathingClock(list(apneas or []))
        mean_interval = 60.0 / settings.rate_bpm
        n = math.ceil((t_end_s + 4.0 * mean_interval) / (mean_interval * 0.5)) + 4
        sigma = math.sqrt(math.log(1.0 + settings.rate_variability**2))
        intervals = mean_interval * np.exp(sigma * _ar1_normal(rng, n, _AR_BREATH) - 0.5 * sigma * sigma)
        intervals = np.clip(intervals, 0.35 * mean_interval, 3.0 * mean_interval)
        first = -rng.uniform(0.0, 1.0) * intervals[0]
        peaks_tau = first + np.concatenate([[0.0], np.cumsum(intervals)])
        tau_end = float(self.clock.breath_time(t_end_s))
        keep = int(np.searchsorted(peaks_tau, tau_end + mean_interval)) + 2
        self._peaks_tau = peaks_tau[:keep]
        self._intervals_tau = np.diff(self._peaks_tau)
        self.peaks_s = self.clock.scenario_time(self._peaks_tau)
        self.intervals_s = np.diff(self.peaks_s)
        depth = 1.0 + settings.depth_variability * _ar1_normal(rng, keep, _AR_DEPTH)
        self.depths_mm = settings.depth_mm * np.clip(depth, 0.3, 2.0)
        for sigh in sighs or []:
            k = int(np.argmin(np.abs(self.peaks_s - sigh.start_s)))
            self.depths_mm[k] *= sigh.depth_factor
        self.exhale_time_constant = settings.exhale_time_constant
        centre = settings.sinusoidal_above_bpm - 0.5 * _SINE_BLEND_WIDTH_BPM
        self.sine_weight = _smoothstep(0.5 + (settings.rate_bpm - centre) / _SINE_BLEND_WIDTH_BPM)
        # Fast breathing is also symmetric: the inhale fraction moves toward one half with the blend.
        inhale = settings.inhale_fraction + self.sine_weight * (0.5 - settings.inhale_fraction)
        self.inhale_fraction = np.clip(
            inhale + settings.inhale_fraction_sd * rng.standard_normal(keep - 1), 0.15, 0.85
        )

    def cycle_index(self, t_s: np.ndarray | float) -> np.ndarray:
        """Index k of the cycle [peak k, peak k+1) holding each time."""
        k = np.searchsorted(self.peaks_s, t_s, side="right") - 1
        return _clip(k, 0, len(self.intervals_s) - 1)

    def _fraction(self, t_s: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        tau = self.clock.breath_time(t_s)
        k = _clip(np.searchsorted(self._peaks_tau, tau, side="right") - 1, 0, len(self._intervals_tau) - 1)
        x = _clip((tau - self._peaks_tau[k]) / self._intervals_tau[k], 0.0, 1.0)
        return k, x

    def displacement_mm(self, t_s: np.ndarray | float) -> np.ndarray:
        """[mm] anterior displacement above the end-expiratory level at the sternum, same shape as t."""
        k, x = self._fraction(t_s)
        exhale = 1.0 - self.inhale_fraction[k]
        in_exhale = x < exhale
        xe = _clip(x / exhale, 0.0, 1.0)
        xi = _clip((x - exhale) / (1.0 - exhale), 0.0, 1.0)
        tc = self.exhale_time_constant
        floor = math.exp(-1.0 / tc)
        # Both phases start and end with zero flow, so the volume is smooth (C1) and its harmonics fall
        # as 1/k^3: a kink at end-expiration would put 1/k^2 harmonics of a 5 mm breath into the heart band.
        ue = 1.0 - (1.0 - xe) ** 2
        passive = (np.exp(-(ue**_EXHALE_WARP) / tc) - floor) / (1.0 - floor)
        rise = xi * xi * (3.0 - 2.0 * xi)
        parabola = 1.0 - (1.0 - rise) ** 2
        w = self.sine_weight
        if w == 0.0:  # the same numbers as the blend below (1 * x + 0 = x), without its cosines
            falling, rising = passive, parabola
        else:
            falling = (1.0 - w) * passive + w * 0.5 * (1.0 + np.cos(np.pi * xe))
            rising = (1.0 - w) * parabola + w * 0.5 * (1.0 - np.cos(np.pi * xi))
        return np.where(in_exhale, self.depths_mm[k] * falling, self.depths_mm[k + 1] * rising)

    def cycle_fraction(self, t_s: float) -> tuple[float, float]:
        """(fraction of the current cycle elapsed, inhale fraction of that cycle) at ``t_s``."""
        k, x = self._fraction(t_s)
        return float(x), float(self.inhale_fraction[int(k)])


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
        hr0 = settings.rate_bpm
        rr0 = 60.0 / hr0
        sdnn = settings.hrv_sdnn_ms * 1e-3
        # RSA of swing A bpm moves RR by about rr0 * A / (2 hr0) in amplitude; its variance is half of
        # that squared. The AR(1) term makes up the rest of the SDNN (at least a third of it).
        rsa_rr = rr0 * 0.5 * settings.rsa_bpm / hr0
        noise_sd = math.sqrt(max(sdnn * sdnn - 0.5 * rsa_rr * rsa_rr, (sdnn / 3.0) ** 2))
        n = math.ceil((t_end_s + 4.0) / (rr0 * 0.5)) + 8
        ar = _ar1_normal(rng, n, _AR_HEART)
        beats = [-rng.uniform(0.0, 1.0) * rr0 - 1.0]
        i = 0
        while beats[-1] < t_end_s + 2.0 * rr0 + 1.0 and i < n:
            x, inhale = breathing.cycle_fraction(beats[-1])
            mid_inhale = 1.0 - 0.5 * inhale
            hr = hr0 + 0.5 * settings.rsa_bpm * math.cos(2.0 * math.pi * (x - mid_inhale))
            rr = 60.0 / hr + noise_sd * ar[i]
            beats.append(beats[-1] + min(_MAX_RR_S, max(_MIN_RR_S, rr)))
            i += 1
        self.beats_s = np.asarray(beats)
        self.intervals_s = np.diff(self.beats_s)
        r2 = 10.0 ** (settings.second_harmonic_db / 20.0)
        self._ratios = np.array([1.0, r2, _THIRD_HARMONIC_RATIO * r2])
        peak_phase = 2.0 * math.pi * _SYSTOLE_PEAK_S / rr0
        jitter = rng.uniform(-0.3, 0.3, 2)
        self._phases = np.array([peak_phase, 2.0 * peak_phase + jitter[0], 3.0 * peak_phase + jitter[1]])
        grid = np.linspace(0.0, 2.0 * math.pi, 2049)
        shape = self._template(grid)
        self._offset = float(shape.min())
        self._p2p = float(shape.max() - shape.min())

    def _template(self, psi: np.ndarray) -> np.ndarray:
        k = np.arange(1, 4)
        # An elementwise product and a sum over the last axis: the same number for an instant whatever
        # the array it comes in (a matrix-vector product rounds a single row differently).
        return (np.cos(np.multiply.outer(psi, k) - self._phases) * self._ratios).sum(axis=-1)

    def beat_index(self, t_s: np.ndarray | float) -> np.ndarray:
        """Index j of the interval [beat j, beat j+1) holding each time."""
        j = np.searchsorted(self.beats_s, t_s, side="right") - 1
        return _clip(j, 0, len(self.intervals_s) - 1)

    def displacement(self, t_s: np.ndarray | float) -> np.ndarray:
        """[-] chest-wall motion in units of its peak-to-peak (outward positive, 0..1), same shape as t."""
        t = np.asarray(t_s, dtype=float)
        j = self.beat_index(t)
        psi = 2.0 * math.pi * _clip((t - self.beats_s[j]) / self.intervals_s[j], 0.0, 1.0)
        return (self._template(psi) - self._offset) / self._p2p

    def harmonic_ratios(self) -> np.ndarray:
        """(3,) [-] amplitudes of the template's harmonics 1-3 relative to the fundamental."""
        return self._ratios.copy()
