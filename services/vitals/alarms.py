"""Alarms from the vitals stream: a pure state machine, estimates and frame stamps in, alarm events out.

The monitor sees three inputs, all stamped in sensor time: every radar frame's stamp and index
(:meth:`AlarmMonitor.on_frame`), every window's estimate and waveform (:meth:`AlarmMonitor.on_window`)
and every chest anchor (:meth:`AlarmMonitor.on_anchor`); :meth:`AlarmMonitor.on_wall_clock` is the one
input in wall time, because frames that stop coming stop sensor time too. "Now" is the newest frame
stamp, so time-based conditions (apnea, signal lost, subject lost) are checked at the frame rate, not
only every window hop, and an alarm is raised on the first frame past its threshold.

Every alarm is latched (IEC 60601-1-8 style): ``raised`` when its condition has held for its set time,
``ended`` when the condition stops holding, ``acknowledged`` by a person, and ``cleared`` once it has
both ended and been acknowledged. While one alarm of a kind is open (not cleared) the same kind raises
no second alarm; the open one becomes active again instead. This module imports no transport.
"""

from __future__ import annotations

import bisect
import itertools
from collections import deque
from collections.abc import Callable

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from activevital.common.errors import ActiveVitalError
from activevital.common.messages import AlarmKind, Header, VitalsAlarm, VitalsEstimate, VitalsWaveform

__all__ = ["SEVERITY", "AlarmMonitor", "AlarmSettings", "UnknownAlarmError"]

_NS = 1_000_000_000

SEVERITY: dict[AlarmKind, str] = {
    AlarmKind.APNEA: "high",
    AlarmKind.HR_HIGH: "medium",
    AlarmKind.HR_LOW: "medium",
    AlarmKind.BR_HIGH: "medium",
    AlarmKind.BR_LOW: "medium",
    AlarmKind.SENSOR_FAULT: "medium",
    AlarmKind.SIGNAL_LOST: "low",
    AlarmKind.SUBJECT_LOST: "low",
}

# Window flags that say the radar data itself is broken: such a window neither shows nor rules out a
# breath, so it does not move the apnea clock (the sensor-fault alarm speaks for it).
_DEFECT_FLAGS = frozenset({"zeros", "saturated", "stuck_rx", "incomplete", "frame_rate", "time_jump"})


class UnknownAlarmError(ActiveVitalError):
    """An acknowledgement named an alarm id that is not open."""


class AlarmSettings(BaseModel):
    """Thresholds of every alarm; times are sensor time unless marked wall."""

    model_config = ConfigDict(extra="forbid")

    apnea_s: float = Field(
        default=20.0, ge=10.0, le=120.0, description="[s] no breath for this long raises apnea"
    )
    breath_min_mm: float = Field(
        default=0.5, ge=0.0, description="[mm] smallest peak-to-trough excursion that counts as a breath"
    )
    breath_min_fraction: float = Field(
        default=0.5,
        ge=0.0,
        le=1.0,
        description="[-] a breath must reach this fraction of the median excursion of the last minute's breaths",
    )
    breath_floor_breaths: int = Field(
        default=3,
        ge=1,
        description="[-] the relative floors (breath_min_fraction, inhalation_min_fraction) apply once the last "
        "minute holds this many breaths: one outsized first excursion (an arm still settling) must not refuse "
        "every normal breath after it",
    )
    inhalation_min_fraction: float = Field(
        default=0.6,
        ge=0.0,
        le=1.0,
        description="[-] a rise after the last confirmed peak restarts the apnea clock when it reaches this "
        "fraction of the median breath excursion (a breath held at the top of an inhalation)",
    )
    motion_settle_s: float = Field(
        default=3.0,
        ge=0.0,
        le=30.0,
        description="[s] after a body or arm motion ends (VitalsEstimate.motion_end_ns) the chest is taken to "
        "show breathing again: a motion window's breaths after this count, and its clock runs",
    )
    apnea_seen_after_motion_s: float = Field(
        default=6.0,
        ge=0.0,
        le=60.0,
        description="[s] after a motion has settled, the chest must be watched this long before apnea can be "
        "raised (a breath during the motion was not seen)",
    )
    max_inhalation_s: float = Field(
        default=5.0,
        gt=0.0,
        le=30.0,
        description="[s] a breath's depth is the rise within this long before its peak: an inhalation "
        "takes at most about half of a breath at 6 /min (the br_low default), while a slow drift of a "
        "still chest (sway, the band-pass settling after the last breath) rises over longer",
    )
    inhalation_edge_s: float = Field(
        default=1.0,
        ge=0.0,
        le=10.0,
        description="[s] a rise whose top lies in a window's last this-many seconds waits for a later window "
        "(inhalation_min_fraction): at the window's edge the breathing band-pass makes a still chest seem to rise",
    )
    breath_merge_s: float = Field(
        default=1.0, gt=0, description="[s] peaks closer than this to a known breath are that breath"
    )
    hr_low_bpm: float = Field(default=40.0, gt=0, description="[bpm] valid HR below this is out of range")
    hr_high_bpm: float = Field(default=130.0, gt=0, description="[bpm] valid HR above this is out of range")
    br_low_bpm: float = Field(
        default=6.0, gt=0, description="[breaths/min] valid BR below this is out of range"
    )
    br_high_bpm: float = Field(
        default=30.0, gt=0, description="[breaths/min] valid BR above this is out of range"
    )
    out_of_range_s: float = Field(
        default=30.0, ge=0, description="[s] HR or BR out of range for this long raises hr_/br_ high/low"
    )
    signal_lost_s: float = Field(
        default=30.0, gt=0, description="[s] no window with a valid HR or BR for this long raises signal_lost"
    )
    subject_lost_s: float = Field(
        default=15.0,
        gt=0,
        description="[s] no valid chest anchor for this long raises subject_lost (armed by the first anchor)",
    )
    window_s: float = Field(
        default=20.0, gt=0, description="[s] the estimator's window: the first estimate can come this late"
    )
    frames_missing_fraction: float = Field(
        default=0.2, gt=0, le=1, description="[-] share of frames lost (index gaps) that is a sensor fault"
    )
    frames_missing_span: int = Field(
        default=100, ge=10, description="[frames] the frames over which the lost share is measured"
    )
    stalled_frames: int = Field(
        default=10, ge=2, description="[frames] this many frames in a row whose stamp does not advance"
    )
    no_frames_wall_s: float = Field(
        default=5.0, gt=0, description="[s, wall] no radar frame for this long is a sensor fault"
    )

    @model_validator(mode="after")
    def _ordered(self) -> AlarmSettings:
        if not self.hr_low_bpm < self.hr_high_bpm:
            raise ValueError(f"hr_low_bpm ({self.hr_low_bpm}) must be below hr_high_bpm ({self.hr_high_bpm})")
        if not self.br_low_bpm < self.br_high_bpm:
            raise ValueError(f"br_low_bpm ({self.br_low_bpm}) must be below br_high_bpm ({self.br_high_bpm})")
        return self


class _Open:
    """One open (not yet cleared) alarm."""

    def __init__(self, alarm: VitalsAlarm) -> None:
        self.alarm = alarm


class AlarmMonitor:
    """Alarm conditions of one radar's vitals stream.

    Parameters
    ----------
    settings : AlarmSettings
        Thresholds.
    radar_id : str
        Radar the events name.
    new_id : callable, optional
        Returns a fresh alarm id (the store's counter in the service); default a local counter.
    """

    def __init__(
        self,
        settings: AlarmSettings | None = None,
        radar_id: str = "radar0",
        new_id: Callable[[], str] | None = None,
    ) -> None:
        self.settings = settings if settings is not None else AlarmSettings()
        self.radar_id = radar_id
        counter = itertools.count(1)
        self._new_id = new_id if new_id is not None else (lambda: str(next(counter)))
        self._seq = 0
        self.open: dict[AlarmKind, _Open] = {}
        self.now_ns: int | None = None
        self._first_frame_ns: int | None = None
        # breaths: unique peak times and their excursions [mm]
        self.breaths: list[int] = []
        self._excursions: deque[tuple[int, float]] = deque()
        self._apnea_from_ns: int | None = None  # when the apnea clock started (last breath or first window)
        self._apnea_paused = False
        self._watched_from_ns: int | None = None  # a motion settled: apnea can be raised from here on
        # (first sample, settled) of recent motion windows: a later window that still holds the motion
        # but is not flagged (the detector judges each window afresh) must not count its peaks either
        self._motion_spans: deque[tuple[int, int]] = deque()
        self._last_valid_ns: int | None = None
        self._out_since: dict[AlarmKind, int | None] = dict.fromkeys(
            (AlarmKind.HR_HIGH, AlarmKind.HR_LOW, AlarmKind.BR_HIGH, AlarmKind.BR_LOW)
        )
        self._last_values: dict[str, float] = {}
        self._anchor_seen = False
        self._last_anchor_ns: int | None = None
        # sensor faults
        self._last_stamp: int | None = None
        self._stalled = 0
        self._indices: deque[tuple[int, int]] = deque(maxlen=self.settings.frames_missing_span)
        self._last_frame_wall_ns: int | None = None
        self._no_frames = False

    # ------------------------------------------------------------------------------------ restore

    def restore(self, alarms: list[VitalsAlarm], last_breath_ns: int | None = None) -> list[VitalsAlarm]:
        """Take over alarms that were open when the service stopped; returns their re-raised events.

        Their conditions are assumed to still hold until the new data shows otherwise, so an alarm
        that was active stays active across a restart; ``last_breath_ns`` restarts the apnea clock
        where it was.
        """
        events = []
        for alarm in alarms:
            if alarm.cleared_ns is not None or alarm.kind in self.open:
                continue
            # A new event of this service: the next seq of its stream (the stored header's seq belongs
            # to the run that stopped, and reusing it reads as a gap or a repeat to every subscriber).
            self._seq += 1
            header = alarm.header.model_copy(update={"seq": self._seq})
            restored = alarm.model_copy(update={"event": "raised", "restored": True, "header": header})
            self.open[alarm.kind] = _Open(restored)
            events.append(restored)
        if last_breath_ns is not None:
            self.breaths = [last_breath_ns]
            self._apnea_from_ns = last_breath_ns
        apnea = self.open.get(AlarmKind.APNEA)
        if apnea is not None and self._apnea_from_ns is None:
            self._apnea_from_ns = apnea.alarm.started_ns
        return events

    # ------------------------------------------------------------------------------------- inputs

    def on_frame(self, stamp_ns: int, frame_index: int, wall_ns: int, count: int = 1) -> list[VitalsAlarm]:
        """A radar frame arrived (sensor stamp, source frame counter, wall time of arrival [ns]);
        a block of ``count`` slow-time samples passes its last stamp and its first index."""
        events: list[VitalsAlarm] = []
        self._last_frame_wall_ns = wall_ns
        if self._no_frames:
            self._no_frames = False
        if self._last_stamp is not None and stamp_ns <= self._last_stamp:
            self._stalled += 1
        else:
            self._stalled = 0
            self._last_stamp = stamp_ns
        if self._indices and frame_index < self._indices[-1][0] + self._indices[-1][1] - 1:
            self._indices.clear()  # the source restarted its counter
        self._indices.append((frame_index, count))
        if self._first_frame_ns is None:
            self._first_frame_ns = stamp_ns
        if self.now_ns is None or stamp_ns > self.now_ns:
            self.now_ns = stamp_ns
        events += self._sensor_fault()
        events += self._timed_conditions()
        return events

    def on_wall_clock(self, wall_ns: int) -> list[VitalsAlarm]:
        """The wall clock moved on (called about once a second): frames that stopped coming."""
        last = self._last_frame_wall_ns
        if last is not None and wall_ns - last >= round(self.settings.no_frames_wall_s * _NS):
            self._no_frames = True
        return self._sensor_fault(wall_ns)

    def on_anchor(self, stamp_ns: int, valid: bool) -> list[VitalsAlarm]:
        """A chest anchor (its stamp and whether pixel and depth can be trusted)."""
        self._anchor_seen = True
        if valid and (self._last_anchor_ns is None or stamp_ns > self._last_anchor_ns):
            self._last_anchor_ns = stamp_ns
        return self._timed_conditions()

    def on_window(
        self, estimate: VitalsEstimate, waveform: VitalsWaveform | None = None
    ) -> list[VitalsAlarm]:
        """One window's estimate (and its breathing waveform, which tells a breath from a ripple)."""
        s = self.settings
        end = estimate.header.stamp_ns
        if self.now_ns is None or end > self.now_ns:
            self.now_ns = end
        if self._first_frame_ns is None:
            self._first_frame_ns = estimate.window_start_ns
        events: list[VitalsAlarm] = []
        # -- breaths and the apnea clock
        # Broken radar data neither shows nor rules out a breath. Body or arm motion moves the chest bin
        # by millimetres too: its peaks are not breaths, but the stretch after the motion has settled
        # shows the chest again, and its breaths count (a motion early in a window flags every window
        # that holds it, for a whole window length, or some of them: a later window that no longer
        # flags it still counts nothing before it settled).
        defective = bool(_DEFECT_FLAGS.intersection(estimate.flags)) or estimate.frames == 0
        settled_ns: int | None = None
        if estimate.motion:
            motion_end = estimate.motion_end_ns if estimate.motion_end_ns is not None else end
            settled_ns = motion_end + round(s.motion_settle_s * _NS)
            watched = settled_ns + round(s.apnea_seen_after_motion_s * _NS)
            if self._watched_from_ns is None or watched > self._watched_from_ns:
                self._watched_from_ns = watched
            self._motion_spans.append((estimate.window_start_ns, settled_ns))
        while self._motion_spans and self._motion_spans[0][1] < estimate.window_start_ns:
            self._motion_spans.popleft()
        remembered = [
            settled
            for first, settled in self._motion_spans
            if first < estimate.window_end_ns and settled > estimate.window_start_ns
        ]
        if remembered:
            settled_ns = max(remembered)
        self._apnea_paused = defective
        if not defective and (settled_ns is None or settled_ns < estimate.window_end_ns):
            if self._apnea_from_ns is None:
                self._apnea_from_ns = estimate.window_start_ns if settled_ns is None else settled_ns
            for peak, excursion in self._breaths_of(estimate, waveform, settled_ns):
                self._add_breath(peak, excursion)
            inhaled = self._inhalation_after_last_peak(estimate, waveform, settled_ns)
            if inhaled is not None and (self._apnea_from_ns is None or inhaled > self._apnea_from_ns):
                self._apnea_from_ns = inhaled
        # -- validity and ranges
        if estimate.hr_valid or estimate.br_valid:
            self._last_valid_ns = end
        if estimate.hr_valid and estimate.hr_bpm is not None:
            self._last_values["hr_bpm"] = estimate.hr_bpm
            events += self._range(
                AlarmKind.HR_HIGH, estimate.hr_bpm > s.hr_high_bpm, end, "HR", estimate.hr_bpm
            )
            events += self._range(
                AlarmKind.HR_LOW, estimate.hr_bpm < s.hr_low_bpm, end, "HR", estimate.hr_bpm
            )
        if estimate.br_valid and estimate.br_bpm is not None:
            self._last_values["br_bpm"] = estimate.br_bpm
            events += self._range(
                AlarmKind.BR_HIGH, estimate.br_bpm > s.br_high_bpm, end, "BR", estimate.br_bpm
            )
            events += self._range(
                AlarmKind.BR_LOW, estimate.br_bpm < s.br_low_bpm, end, "BR", estimate.br_bpm
            )
        events += self._timed_conditions()
        return events

    def acknowledge(self, alarm_id: str) -> list[VitalsAlarm]:
        """Acknowledge the open alarm ``alarm_id`` at the current sensor time; returns its events
        (``acknowledged``, and ``cleared`` when its condition has already ended).

        Raises
        ------
        UnknownAlarmError
            No open alarm has this id (never raised, or already cleared).
        """
        kind = next((k for k, e in self.open.items() if e.alarm.alarm_id == alarm_id), None)
        if kind is None:
            known = ", ".join(sorted(e.alarm.alarm_id for e in self.open.values())) or "none"
            raise UnknownAlarmError(f"no open alarm with id {alarm_id!r} (open: {known})")
        entry = self.open[kind]
        if entry.alarm.acknowledged:
            return [entry.alarm]
        now = self._now()
        events = [self._update(kind, "acknowledged", acknowledged=True, acknowledged_ns=now)]
        if not entry.alarm.condition_active:
            events.append(self._update(kind, "cleared", cleared_ns=now))
        return events

    def active(self) -> list[VitalsAlarm]:
        """Every open alarm (raised and not cleared), oldest first."""
        return sorted((e.alarm for e in self.open.values()), key=lambda a: a.raised_ns)

    # ---------------------------------------------------------------------------------- conditions

    def _timed_conditions(self) -> list[VitalsAlarm]:
        s = self.settings
        now = self.now_ns
        if now is None:
            return []
        events: list[VitalsAlarm] = []
        # apnea: no breath since the clock started; a window of broken radar data holds the clock, and
        # a motion holds the raise (not the end: a breath seen ends it) until the chest has been
        # watched for a while after it
        watching = self._watched_from_ns is None or now >= self._watched_from_ns
        quiet = 0 if self._apnea_from_ns is None else now - self._apnea_from_ns
        holds = quiet >= round(s.apnea_s * _NS)
        if self._apnea_from_ns is not None and not self._apnea_paused and (watching or not holds):
            evidence = {"seconds_without_breath_s": quiet / _NS, "threshold_s": s.apnea_s}
            if self.breaths:
                evidence["last_breath_ns"] = float(self.breaths[-1])
            events += self._condition(
                AlarmKind.APNEA,
                holds,
                self._apnea_from_ns,
                f"no breath for {quiet / _NS:.0f} s (threshold {s.apnea_s:g} s)",
                evidence,
            )
        # signal lost: no valid HR or BR; before the first one, from when the first window could end
        reference = self._last_valid_ns
        if reference is None and self._first_frame_ns is not None:
            reference = self._first_frame_ns + round(s.window_s * _NS)
        if reference is not None:
            quiet = now - reference
            events += self._condition(
                AlarmKind.SIGNAL_LOST,
                quiet >= round(s.signal_lost_s * _NS),
                reference,
                f"no trusted HR or BR for {quiet / _NS:.0f} s",
                {"seconds_without_valid_s": quiet / _NS, "threshold_s": s.signal_lost_s, **self._last_values},
            )
        # subject lost: armed once any anchor came (a radar-only setup has no camera to lose)
        if self._anchor_seen:
            since = self._last_anchor_ns if self._last_anchor_ns is not None else self._first_frame_ns or now
            quiet = now - since
            events += self._condition(
                AlarmKind.SUBJECT_LOST,
                quiet >= round(s.subject_lost_s * _NS),
                since,
                f"no chest anchor for {quiet / _NS:.0f} s",
                {"seconds_without_anchor_s": quiet / _NS, "threshold_s": s.subject_lost_s},
            )
        return events

    def _range(
        self, kind: AlarmKind, outside: bool, end_ns: int, name: str, value: float
    ) -> list[VitalsAlarm]:
        s = self.settings
        if not outside:
            self._out_since[kind] = None
            return self._condition(kind, False, end_ns, "", {})
        since = self._out_since[kind]
        if since is None:
            since = self._out_since[kind] = end_ns
        duration = (end_ns - since) / _NS
        high = kind in (AlarmKind.HR_HIGH, AlarmKind.BR_HIGH)
        limit = {
            AlarmKind.HR_HIGH: s.hr_high_bpm,
            AlarmKind.HR_LOW: s.hr_low_bpm,
            AlarmKind.BR_HIGH: s.br_high_bpm,
            AlarmKind.BR_LOW: s.br_low_bpm,
        }[kind]
        unit = "bpm" if name == "HR" else "/min"
        return self._condition(
            kind,
            duration >= s.out_of_range_s,
            since,
            f"{name} {value:.0f} {unit} {'above' if high else 'below'} {limit:g} for {duration:.0f} s",
            {
                f"{name.lower()}_bpm": value,
                "limit_bpm": limit,
                "duration_s": duration,
                "threshold_s": s.out_of_range_s,
            },
        )

    def _sensor_fault(self, wall_ns: int | None = None) -> list[VitalsAlarm]:
        s = self.settings
        reasons = []
        evidence: dict[str, float] = {}
        if self._stalled >= s.stalled_frames:
            reasons.append(f"radar stamps stalled for {self._stalled} frames")
            evidence["stalled_frames"] = float(self._stalled)
        if len(self._indices) >= s.frames_missing_span // 2:
            first, _ = self._indices[0]
            last, last_count = self._indices[-1]
            span = last + last_count - first
            lost = 1.0 - sum(n for _, n in self._indices) / span if span > 0 else 0.0
            if lost >= s.frames_missing_fraction:
                reasons.append(f"{100 * lost:.0f}% of radar frames missing")
                evidence["frames_missing_fraction"] = lost
        if self._no_frames and self._last_frame_wall_ns is not None:
            waited = ((wall_ns or self._last_frame_wall_ns) - self._last_frame_wall_ns) / _NS
            reasons.append(f"no radar frame for {waited:.0f} s")
            evidence["seconds_without_frames_s"] = waited
        since = self._now()
        open_fault = self.open.get(AlarmKind.SENSOR_FAULT)
        if reasons and open_fault is not None:
            since = open_fault.alarm.started_ns
        return self._condition(AlarmKind.SENSOR_FAULT, bool(reasons), since, "; ".join(reasons), evidence)

    # ------------------------------------------------------------------------------------ breaths

    def _breaths_of(
        self, estimate: VitalsEstimate, waveform: VitalsWaveform | None, after_ns: int | None = None
    ) -> list[tuple[int, float]]:
        """(peak stamp, inhalation depth [mm]) of the window's breath peaks (those after ``after_ns``, and
        each depth measured after it, when given: a motion settled then); without a waveform the depth
        is unknown (inf) and every peak counts."""
        peaks = estimate.breath_peak_times_ns
        if after_ns is not None:
            peaks = [p for p in peaks if p > after_ns]
        if waveform is None or waveform.breath_mm.size < 3:
            return [(p, float("inf")) for p in peaks]
        wave = waveform.breath_mm.astype(np.float64)
        first = 0 if after_ns is None else self._index(waveform, after_ns, wave.size)
        indices = [self._index(waveform, p, wave.size) for p in peaks]
        longest = max(1, round(self.settings.max_inhalation_s * waveform.sample_rate_hz))
        out = []
        for k, i in enumerate(indices):
            # the inhalation's depth: the rise from the lowest point since the previous peak, within
            # an inhalation's length (a partial breath that ends in a hold rises only part of the way)
            lo = max(indices[k - 1] if k > 0 else min(first, i), i - longest)
            out.append((peaks[k], float(wave[i] - wave[lo : i + 1].min())))
        return out

    @staticmethod
    def _index(waveform: VitalsWaveform, stamp_ns: int, size: int) -> int:
        """The waveform sample nearest ``stamp_ns``, inside ``[0, size)``."""
        return min(
            max(round((stamp_ns - waveform.window_start_ns) * waveform.sample_rate_hz / _NS), 0), size - 1
        )

    def _breath_floor_mm(self, at_ns: int, fraction: float | None = None) -> float:
        s = self.settings
        recent = [e for t, e in self._excursions if t >= at_ns - 60 * _NS and np.isfinite(e)]
        floor = s.breath_min_mm
        if len(recent) >= s.breath_floor_breaths:
            share = s.breath_min_fraction if fraction is None else fraction
            floor = max(floor, share * float(np.median(recent)))
        return floor

    def _inhalation_after_last_peak(
        self, estimate: VitalsEstimate, waveform: VitalsWaveform | None, after_ns: int | None = None
    ) -> int | None:
        """[ns] the top of a breath-sized rise after the window's last peak, if there is one.

        The peak finder confirms a peak only once the chest has fallen after it; a breath held at
        the top of an inhalation is confirmed seconds late, or never. The apnea clock starts from the
        top of the last inhalation instead, which this finds before the peak is confirmed.
        """
        if waveform is None or waveform.breath_mm.size < 3:
            return None
        wave = waveform.breath_mm.astype(np.float64)
        fs = waveform.sample_rate_hz
        start = 0
        if estimate.breath_peak_times_ns:
            start = round((estimate.breath_peak_times_ns[-1] - waveform.window_start_ns) * fs / _NS) + 1
        if after_ns is not None:  # only the chest after a motion settled (``_breaths_of``)
            start = max(start, self._index(waveform, after_ns, wave.size))
        tail = wave[max(start, 0) :]
        if tail.size < 3:
            return None
        # the deepest point before the highest one, within an inhalation's length: the rise of an
        # inhalation
        longest = max(1, round(self.settings.max_inhalation_s * fs))
        padded = np.concatenate((np.full(longest, np.inf), tail))
        rise = tail - np.lib.stride_tricks.sliding_window_view(padded, longest + 1).min(axis=1)
        # a top in the window's last stretch is judged by a later window: there the band-pass filter's
        # edge makes a still chest seem to climb, while a held inhalation stays where it is
        judged = tail.size - round(self.settings.inhalation_edge_s * fs)
        if judged < 1:
            return None
        top = int(np.argmax(rise[:judged]))
        if rise[top] < self._breath_floor_mm(estimate.header.stamp_ns, self.settings.inhalation_min_fraction):
            return None
        return waveform.window_start_ns + round((max(start, 0) + top) * _NS / fs)

    def _add_breath(self, peak_ns: int, excursion_mm: float) -> None:
        s = self.settings
        merge = round(s.breath_merge_s * _NS)
        at = bisect.bisect_left(self.breaths, peak_ns)
        neighbours = self.breaths[max(at - 1, 0) : at + 1]
        if any(abs(n - peak_ns) < merge for n in neighbours):
            return
        if excursion_mm < self._breath_floor_mm(peak_ns):
            return
        self.breaths.insert(at, peak_ns)
        self._excursions.append((peak_ns, excursion_mm))
        while self._excursions and self._excursions[0][0] < peak_ns - 120 * _NS:
            self._excursions.popleft()
        if len(self.breaths) > 1024:
            del self.breaths[:512]
        if self._apnea_from_ns is None or peak_ns > self._apnea_from_ns:
            self._apnea_from_ns = peak_ns

    def new_breaths(self, since_ns: int | None) -> list[int]:
        """Breaths accepted with a peak after ``since_ns`` (all when None), oldest first."""
        if since_ns is None:
            return list(self.breaths)
        return self.breaths[bisect.bisect_right(self.breaths, since_ns) :]

    # ------------------------------------------------------------------------------------ life cycle

    def _now(self) -> int:
        return self.now_ns if self.now_ns is not None else 0

    def _condition(
        self, kind: AlarmKind, holds: bool, since_ns: int, message: str, evidence: dict[str, float]
    ) -> list[VitalsAlarm]:
        entry = self.open.get(kind)
        now = self._now()
        if holds:
            if entry is None:
                self._seq += 1
                alarm = VitalsAlarm(
                    header=Header(stamp_ns=now, seq=self._seq),
                    alarm_id=self._new_id(),
                    kind=kind,
                    severity=SEVERITY[kind],  # type: ignore[arg-type]
                    event="raised",
                    radar_id=self.radar_id,
                    message=message[:256],
                    started_ns=since_ns,
                    raised_ns=now,
                    condition_active=True,
                    evidence=evidence,
                )
                self.open[kind] = _Open(alarm)
                return [alarm]
            if not entry.alarm.condition_active:
                # the condition came back before anyone acknowledged: the same alarm is active again
                return [
                    self._update(
                        kind,
                        "raised",
                        condition_active=True,
                        ended_ns=None,
                        evidence=evidence,
                        message=message[:256],
                    )
                ]
            # still holding: keep the evidence fresh without an event
            entry.alarm = entry.alarm.model_copy(update={"evidence": evidence, "message": message[:256]})
            return []
        if entry is None or not entry.alarm.condition_active:
            return []
        events = [self._update(kind, "ended", condition_active=False, ended_ns=now)]
        if entry.alarm.acknowledged:
            events.append(self._update(kind, "cleared", cleared_ns=now))
        return events

    def _update(self, kind: AlarmKind, event: str, **changes) -> VitalsAlarm:
        entry = self.open[kind]
        self._seq += 1
        alarm = entry.alarm.model_copy(
            update={
                "header": Header(stamp_ns=self._now(), seq=self._seq),
                "event": event,
                "restored": False,
                **changes,
            }
        )
        alarm = VitalsAlarm.model_validate(alarm.model_dump())
        if event == "cleared":
            del self.open[kind]
        else:
            entry.alarm = alarm
        return alarm
