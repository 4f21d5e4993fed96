"""The alarm core on synthetic estimate streams: no bus, frames at 20 Hz, a window every 2 s.

The stream mimics the vitals pipeline: a window ending at T (on the 2 s grid) reports the breath
peaks in [T - 20 s, T) and a breathing waveform made of one bump per breath, so that a ripple during a
breath hold (a low peak the peak finder still reports) can be told from a breath by its excursion.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from activevital.common.messages import AlarmKind, Header, VitalsAlarm, VitalsEstimate, VitalsWaveform
from activevital.services.vitals.alarms import AlarmMonitor, AlarmSettings, UnknownAlarmError

NS = 1_000_000_000
FS = 20.0
HOP_NS = 2 * NS
WINDOW_NS = 20 * NS


def _window(
    end_ns,
    breaths_ns,
    ripples_ns=(),
    hr=72.0,
    br=12.0,
    valid=True,
    flags=(),
    depth_mm=5.0,
    movement_ns=None,
    motion_end_known=True,
    flagged_until_ns=None,
    drift=None,
    edge_rise_mm=0.0,
    held_top_ns=None,
):
    """One window's estimate and waveform. ``flagged_until_ns``: windows ending later hold the movement
    but are not flagged (the detector judges each window afresh). ``drift``: (from [s], to [s], mm),
    the still chest rising slowly and staying there. ``edge_rise_mm``: what the band-pass's edge makes
    of a still chest, a rise over each window's last 0.8 s. ``held_top_ns``: a breath held at the top
    of its inhalation from then on (5 mm, risen over 1.5 s; never a peak, the chest does not fall)."""
    start = end_ns - WINDOW_NS
    t = start + np.arange(int(20 * FS)) * (NS / FS)
    wave = np.zeros(t.size)
    peaks = []
    for p in breaths_ns:
        wave += depth_mm * np.exp(-(((t - p) / (0.9 * NS)) ** 2))
    for p in ripples_ns:
        wave += 0.05 * np.exp(-(((t - p) / (0.9 * NS)) ** 2))
    if drift is not None:
        begin, stop, mm = drift
        wave += mm * np.clip((t - begin * NS) / ((stop - begin) * NS), 0.0, 1.0)
    wave += edge_rise_mm * np.clip((t - (end_ns - 0.8 * NS)) / (0.8 * NS), 0.0, 1.0)
    if held_top_ns is not None:
        wave += depth_mm * np.clip((t - (held_top_ns - 1.5 * NS)) / (1.5 * NS), 0.0, 1.0)
    peaks = sorted(p for p in (*breaths_ns, *ripples_ns) if start <= p < end_ns)
    motion_end = None
    if movement_ns is not None and movement_ns[0] < end_ns and movement_ns[1] > start:
        # a posture change: the chest moves 8 mm and back, and the peak finder reports its top
        begin, stop = movement_ns
        wave += 8.0 * np.clip(1.0 - np.abs(t - (begin + stop) / 2) / ((stop - begin) / 2), 0.0, None)
        peaks = sorted({*peaks, (begin + stop) // 2})
        if flagged_until_ns is None or end_ns <= flagged_until_ns:
            flags, valid = (*flags, "motion"), False
            motion_end = min(stop, end_ns) if motion_end_known else None
    header = Header(stamp_ns=end_ns)
    estimate = VitalsEstimate(
        header=header,
        algorithm="synthetic",
        window_start_ns=start,
        window_end_ns=end_ns - NS // 20,
        hr_bpm=hr if valid else None,
        br_bpm=br if valid else None,
        hr_valid=valid,
        br_valid=valid,
        breath_peak_times_ns=peaks,
        range_bin=10,
        range_m=1.0,
        flags=list(flags),
        motion="motion" in flags,
        motion_end_ns=motion_end,
        frames=400,
    )
    waveform = VitalsWaveform(
        header=header,
        algorithm="synthetic",
        window_start_ns=start,
        sample_rate_hz=FS,
        breath_mm=wave.astype(np.float32),
        heart_mm=np.zeros(t.size, dtype=np.float32),
    )
    return estimate, waveform


class Stream:
    """Drives an AlarmMonitor with frames every 50 ms and a window every 2 s; collects its events."""

    def __init__(self, monitor: AlarmMonitor) -> None:
        self.monitor = monitor
        self.t_ns = 0
        self.index = 0
        self.events: list[VitalsAlarm] = []

    def run(self, until_s, breaths_s=(), ripples_s=(), anchors_valid=None, **window) -> None:
        breaths = [round(b * NS) for b in breaths_s]
        ripples = [round(r * NS) for r in ripples_s]
        while self.t_ns < round(until_s * NS):
            self.t_ns += NS // 20
            self.index += 1
            # as in the service: the frame that completes a window delivers the window first
            if self.t_ns % HOP_NS == 0 and self.t_ns >= WINDOW_NS:
                seen = [b for b in breaths if b <= self.t_ns - NS]  # a peak shows once it has passed
                self.events += self.monitor.on_window(*_window(self.t_ns, seen, ripples, **window))
            self.events += self.monitor.on_frame(self.t_ns, self.index, wall_ns=self.t_ns)
            if anchors_valid is not None and self.index % 4 == 0:
                self.events += self.monitor.on_anchor(self.t_ns, anchors_valid)

    def of(self, kind: AlarmKind, event: str | None = None) -> list[VitalsAlarm]:
        return [e for e in self.events if e.kind == kind and (event is None or e.event == event)]


def _breaths(start_s: float, stop_s: float, period_s: float = 5.0) -> list[float]:
    return list(np.arange(start_s, stop_s, period_s))


def test_steady_breathing_raises_nothing() -> None:
    stream = Stream(AlarmMonitor())
    stream.run(180.0, breaths_s=_breaths(1.0, 181.0), anchors_valid=True)
    assert stream.events == []
    assert stream.monitor.active() == []


@pytest.mark.parametrize("apnea_s", [20.0, 10.0])
def test_apnea_is_raised_on_the_first_frame_past_the_threshold_and_latches(apnea_s: float) -> None:
    stream = Stream(AlarmMonitor(AlarmSettings(apnea_s=apnea_s)))
    breaths = _breaths(1.0, 60.0)  # last breath at 56 s
    ripples = list(np.arange(58.0, 100.0, 1.7))  # what a peak finder reports on a flat chest
    stream.run(120.0, breaths_s=[*breaths, *_breaths(100.0, 121.0)], ripples_s=ripples)
    raised = stream.of(AlarmKind.APNEA, "raised")
    assert len(raised) == 1, stream.events
    alarm = raised[0]
    last_breath = round(56.0 * NS)
    assert alarm.started_ns == last_breath
    # raised within one frame period of the threshold, in sensor time
    assert 0 <= alarm.raised_ns - (last_breath + round(apnea_s * NS)) <= NS // 20
    assert alarm.severity == "high"
    assert alarm.evidence["seconds_without_breath_s"] >= apnea_s
    # breathing is back (first breath at 100 s, seen in the window ending at 102 s): ended, still open
    ended = stream.of(AlarmKind.APNEA, "ended")
    assert len(ended) == 1 and ended[0].ended_ns == 102 * NS
    assert [a.alarm_id for a in stream.monitor.active()] == [alarm.alarm_id]
    assert not stream.of(AlarmKind.APNEA, "cleared")
    events = stream.monitor.acknowledge(alarm.alarm_id)
    assert [e.event for e in events] == ["acknowledged", "cleared"]
    assert stream.monitor.active() == []


def _outsized_first_breath(monitor: AlarmMonitor, breaths: list[int]) -> list[VitalsAlarm]:
    """Breaths every 4 s rising 3 mm, the first 12 mm (an arm still settling as the window starts),
    through ``monitor`` for 90 s: a window every 2 s, frames at 20 Hz; its events."""
    events: list[VitalsAlarm] = []
    for end in range(WINDOW_NS, 90 * NS, HOP_NS):
        estimate, waveform = _window(end, [b for b in breaths if b <= end - NS], depth_mm=3.0)
        t = waveform.window_start_ns + np.arange(waveform.breath_mm.size) * (NS / FS)
        outsized = waveform.breath_mm + 9.0 * np.exp(-(((t - breaths[0]) / (0.9 * NS)) ** 2))
        events += monitor.on_window(
            estimate, waveform.model_copy(update={"breath_mm": outsized.astype(np.float32)})
        )
        for k in range(40):
            events += monitor.on_frame(end + k * NS // 20, k, wall_ns=end + k * NS // 20)
    return events


def test_one_outsized_first_breath_does_not_refuse_the_normal_ones_after_it() -> None:
    """With one breath in the last minute the relative floor (half its median) would refuse every
    later breath and raise a false apnea; it waits for three breaths."""
    breaths = [round(b * NS) for b in _breaths(2.0, 90.0, 4.0)]
    monitor = AlarmMonitor()
    events = _outsized_first_breath(monitor, breaths)
    assert [e for e in events if e.kind == AlarmKind.APNEA] == []
    assert len(monitor.new_breaths(None)) >= len([b for b in breaths if b <= 88 * NS]) - 1
    # with the relative floor from the first breath on, the same stream raised an apnea
    late = _outsized_first_breath(AlarmMonitor(AlarmSettings(breath_floor_breaths=1)), breaths)
    assert [e for e in late if e.kind == AlarmKind.APNEA and e.event == "raised"]


def test_a_shorter_pause_raises_no_apnea() -> None:
    stream = Stream(AlarmMonitor())
    breaths = [*_breaths(1.0, 60.0), *_breaths(56.0 + 19.0, 140.0)]  # a 19 s pause
    stream.run(140.0, breaths_s=breaths, ripples_s=[60.0, 65.0, 70.0])
    assert stream.of(AlarmKind.APNEA) == []


def test_apnea_acknowledged_while_it_holds_clears_when_breathing_returns() -> None:
    stream = Stream(AlarmMonitor())
    stream.run(90.0, breaths_s=_breaths(1.0, 60.0))
    (alarm,) = stream.of(AlarmKind.APNEA, "raised")
    (ack,) = stream.monitor.acknowledge(alarm.alarm_id)
    assert ack.acknowledged and ack.condition_active and ack.acknowledged_ns == 90 * NS
    assert stream.monitor.acknowledge(alarm.alarm_id)[0].event == "acknowledged"  # idempotent
    stream.run(120.0, breaths_s=[*_breaths(1.0, 60.0), *_breaths(95.0, 121.0)])
    assert [e.event for e in stream.of(AlarmKind.APNEA)] == ["raised", "ended", "cleared"]
    assert stream.monitor.active() == []


def test_a_broken_radar_window_holds_the_apnea_clock() -> None:
    stream = Stream(AlarmMonitor())
    stream.run(60.0, breaths_s=_breaths(1.0, 60.0))
    stream.run(100.0, flags=("zeros",), valid=False)
    assert stream.of(AlarmKind.APNEA) == []


def test_a_movement_late_in_a_breath_hold_does_not_hide_it() -> None:
    # Breaths every 5 s up to 56 s, then a 30 s hold with a 1 s posture change at 70 s: every window
    # holding the movement is flagged motion until 92 s, after the hold has ended. The chest shows
    # no breath once the movement has settled (73 s), watched 6 s more: apnea at 79 s, 23 s after the
    # last breath (a rule that waited for a window without motion raised none).
    movement = (70 * NS, 71 * NS)
    stream = Stream(AlarmMonitor())
    breaths = [*_breaths(1.0, 57.0), *_breaths(86.0, 121.0)]
    stream.run(120.0, breaths_s=breaths, movement_ns=movement)
    (raised,) = stream.of(AlarmKind.APNEA, "raised")
    assert raised.header.stamp_ns == 80 * NS  # the first window hop after 79 s: evidence comes per window
    assert [e.event for e in stream.of(AlarmKind.APNEA)][:2] == ["raised", "ended"]
    # the movement's own excursion was never taken for a breath
    assert all(abs(b - 70.5 * NS) > 2 * NS for b in stream.monitor.new_breaths(None))


def test_breaths_after_a_movement_count_while_it_is_still_in_the_window() -> None:
    # Steady breathing with a 2 s movement at 60 s (the breath at 61 s lost in it): the breaths from
    # 66 s on count although every window up to 82 s holds the movement, and no apnea is raised.
    stream = Stream(AlarmMonitor())
    breaths = [b for b in _breaths(1.0, 181.0) if not 59.0 <= b <= 63.0]
    stream.run(75.0, breaths_s=breaths, movement_ns=(60 * NS, 62 * NS))
    assert 66 * NS in stream.monitor.new_breaths(63 * NS)
    stream.run(180.0, breaths_s=breaths, movement_ns=(60 * NS, 62 * NS))
    assert stream.of(AlarmKind.APNEA) == []


def test_a_breath_after_a_movement_ends_an_apnea_at_once() -> None:
    # Apnea raised at 76 s; the subject moves at 90-91 s and breathes again from 95 s: the first
    # breath ends the alarm as soon as a window shows it (96 s), not once the chest has been watched
    # after the movement (100 s), which only holds back a raise.
    stream = Stream(AlarmMonitor())
    breaths = [*_breaths(1.0, 57.0), *_breaths(95.0, 141.0)]
    stream.run(140.0, breaths_s=breaths, movement_ns=(90 * NS, 91 * NS))
    raised, ended = stream.of(AlarmKind.APNEA, "raised"), stream.of(AlarmKind.APNEA, "ended")
    assert [e.header.stamp_ns for e in raised] == [76 * NS]
    assert [e.header.stamp_ns for e in ended] == [96 * NS]


def test_a_movement_of_unknown_end_holds_the_clock_for_the_whole_window() -> None:
    # A recording from before motion_end_ns: the motion is taken to last to each window's end, so the
    # hold above is not raised while the movement is in the window, and nothing is raised early.
    stream = Stream(AlarmMonitor())
    breaths = [*_breaths(1.0, 57.0), *_breaths(86.0, 121.0)]
    stream.run(120.0, breaths_s=breaths, movement_ns=(70 * NS, 71 * NS), motion_end_known=False)
    assert stream.of(AlarmKind.APNEA) == []


def test_a_movement_is_remembered_in_the_windows_that_no_longer_flag_it() -> None:
    # The hold with a posture change at 70 s above, but the detector flags only the windows ending up
    # to 76 s; the later ones still hold the movement's top (70.5 s, 8 mm) among their peaks. It is
    # not a breath: apnea at 80 s as before (a core that judged each window alone took it for one,
    # restarted the clock at 70.5 s and raised nothing before the breaths came back at 86 s).
    stream = Stream(AlarmMonitor())
    breaths = [*_breaths(1.0, 57.0), *_breaths(86.0, 121.0)]
    stream.run(120.0, breaths_s=breaths, movement_ns=(70 * NS, 71 * NS), flagged_until_ns=76 * NS)
    assert [e.header.stamp_ns for e in stream.of(AlarmKind.APNEA, "raised")] == [80 * NS]
    assert all(abs(b - 70.5 * NS) > 2 * NS for b in stream.monitor.new_breaths(None))


def test_a_slow_drift_of_the_still_chest_is_not_an_inhalation() -> None:
    # After the last breath (56 s) the still chest drifts up 4 mm over 12 s (sway, the band-pass
    # settling) and stays: more than the inhalation fraction of a 5 mm breath, but not within an
    # inhalation's length. Apnea at 76 s (a rise measured from the lowest point since the last peak,
    # however slow, restarted the clock at the drift's top and raised it 12 s late, at 88 s).
    stream = Stream(AlarmMonitor())
    stream.run(100.0, breaths_s=_breaths(1.0, 57.0), drift=(60.0, 72.0, 4.0))
    (raised,) = stream.of(AlarmKind.APNEA, "raised")
    assert raised.started_ns == 56 * NS and raised.header.stamp_ns <= 76 * NS + NS // 20


def test_a_rise_at_the_window_edge_waits_for_a_later_window() -> None:
    # Each window of a still chest ends in a 4 mm rise over its last 0.8 s (the band-pass's edge):
    # no later window shows it, and it never restarts the clock. Apnea at 76 s (taken at the edge it
    # restarted the clock every window and no apnea was ever raised).
    stream = Stream(AlarmMonitor())
    stream.run(100.0, breaths_s=_breaths(1.0, 57.0), edge_rise_mm=4.0)
    (raised,) = stream.of(AlarmKind.APNEA, "raised")
    assert raised.started_ns == 56 * NS


def test_a_breath_held_at_the_top_of_its_inhalation_starts_the_clock_there() -> None:
    # The last breath is never a peak (the chest rises to 61 s and stays up): the clock starts at its
    # top, 5 s after the last peak, once a window has watched the top for more than the edge's 1 s.
    stream = Stream(AlarmMonitor())
    stream.run(100.0, breaths_s=_breaths(1.0, 57.0), held_top_ns=61 * NS)
    (raised,) = stream.of(AlarmKind.APNEA, "raised")
    assert abs(raised.started_ns - 61 * NS) <= NS // 10
    assert 0 <= raised.header.stamp_ns - 81 * NS <= NS // 20


def test_hr_out_of_range_for_the_set_time() -> None:
    stream = Stream(AlarmMonitor(AlarmSettings(out_of_range_s=30.0)))
    breaths = _breaths(1.0, 200.0)
    stream.run(40.0, breaths_s=breaths, hr=72.0)
    stream.run(60.0, breaths_s=breaths, hr=150.0)  # 40 s .. 60 s high (22..60 windows)
    stream.run(62.0, breaths_s=breaths, hr=80.0)  # one in-range window resets the clock
    stream.run(80.0, breaths_s=breaths, hr=150.0)
    stream.run(90.0, breaths_s=breaths, valid=False)  # invalid windows neither count nor reset
    assert stream.of(AlarmKind.HR_HIGH) == []
    stream.run(120.0, breaths_s=breaths, hr=150.0)
    (alarm,) = stream.of(AlarmKind.HR_HIGH, "raised")
    assert alarm.started_ns == 64 * NS and alarm.raised_ns == 94 * NS
    assert alarm.evidence["hr_bpm"] == 150.0 and alarm.evidence["limit_bpm"] == 130.0
    assert stream.of(AlarmKind.HR_LOW) == []


def test_br_below_range() -> None:
    stream = Stream(AlarmMonitor())
    stream.run(100.0, breaths_s=_breaths(1.0, 101.0, 12.0), br=5.0)
    (alarm,) = stream.of(AlarmKind.BR_LOW, "raised")
    assert alarm.raised_ns - alarm.started_ns == 30 * NS
    assert "below" in alarm.message


def test_signal_lost_after_the_set_time_without_a_valid_window() -> None:
    stream = Stream(AlarmMonitor())
    breaths = _breaths(1.0, 200.0)
    stream.run(50.0, breaths_s=breaths)
    stream.run(90.0, breaths_s=breaths, valid=False)
    (alarm,) = stream.of(AlarmKind.SIGNAL_LOST, "raised")
    assert alarm.started_ns == 50 * NS and alarm.raised_ns == 80 * NS
    stream.run(100.0, breaths_s=breaths)
    assert [e.event for e in stream.of(AlarmKind.SIGNAL_LOST)] == ["raised", "ended"]


def test_subject_lost_needs_an_anchor_to_arm() -> None:
    radar_only = Stream(AlarmMonitor())
    radar_only.run(60.0, breaths_s=_breaths(1.0, 61.0))
    assert radar_only.of(AlarmKind.SUBJECT_LOST) == []
    stream = Stream(AlarmMonitor())
    stream.run(30.0, breaths_s=_breaths(1.0, 61.0), anchors_valid=True)
    stream.run(60.0, breaths_s=_breaths(1.0, 61.0), anchors_valid=False)
    (alarm,) = stream.of(AlarmKind.SUBJECT_LOST, "raised")
    assert alarm.raised_ns - alarm.started_ns == 15 * NS and alarm.severity == "low"


def test_sensor_fault_on_stalled_stamps_missing_frames_and_silence() -> None:
    monitor = AlarmMonitor()
    events = []
    for i in range(1, 50):
        events += monitor.on_frame(i * NS // 20, i, wall_ns=i * NS // 20)
    for i in range(50, 60):  # stamps stop advancing
        events += monitor.on_frame(49 * NS // 20, i, wall_ns=i * NS // 20)
    (fault,) = [e for e in events if e.kind == AlarmKind.SENSOR_FAULT]
    assert "stalled" in fault.message and fault.evidence["stalled_frames"] == 10
    events = monitor.on_frame(60 * NS // 20, 60, wall_ns=60 * NS // 20)
    assert [e.event for e in events] == ["ended"]

    lossy = AlarmMonitor()
    events = []
    for k, i in enumerate(range(1, 400, 3)):  # two of every three frames lost
        events += lossy.on_frame(i * NS // 20, i, wall_ns=k)
    (fault,) = [e for e in events if e.event == "raised"]
    assert fault.kind == AlarmKind.SENSOR_FAULT and "missing" in fault.message
    assert fault.evidence["frames_missing_fraction"] > 0.6

    silent = AlarmMonitor(AlarmSettings(no_frames_wall_s=5.0))
    silent.on_frame(NS, 1, wall_ns=100 * NS)
    assert silent.on_wall_clock(104 * NS) == []
    (fault,) = silent.on_wall_clock(105 * NS)
    assert "no radar frame for 5 s" in fault.message
    assert [e.event for e in silent.on_frame(NS + NS // 20, 2, wall_ns=106 * NS)] == ["ended"]


def test_acknowledging_an_unknown_id_is_refused() -> None:
    monitor = AlarmMonitor()
    with pytest.raises(UnknownAlarmError, match="no open alarm with id 'nope'"):
        monitor.acknowledge("nope")


def test_restored_alarms_are_re_raised_and_stay_active() -> None:
    first = Stream(AlarmMonitor())
    first.run(90.0, breaths_s=_breaths(1.0, 60.0))
    (alarm,) = first.of(AlarmKind.APNEA, "raised")
    # a new process: the store hands back the open alarm and the last breath
    second = AlarmMonitor()
    (again,) = second.restore(
        [alarm, alarm.model_copy(update={"kind": AlarmKind.HR_LOW, "cleared_ns": 1})], 56 * NS
    )
    assert again.alarm_id == alarm.alarm_id and again.restored and again.condition_active
    assert [a.alarm_id for a in second.active()] == [alarm.alarm_id]
    stream = Stream(second)
    stream.t_ns, stream.index = 90 * NS, 1800
    stream.run(95.0)  # still no breath: the same alarm holds, nothing new is raised
    assert stream.of(AlarmKind.APNEA) == []
    assert [e.event for e in second.acknowledge(alarm.alarm_id)] == ["acknowledged"]


def test_settings_refuse_an_apnea_threshold_below_10_s() -> None:
    with pytest.raises(ValidationError):
        AlarmSettings(apnea_s=9.0)
    with pytest.raises(ValidationError):
        AlarmSettings(hr_low_bpm=100.0, hr_high_bpm=90.0)
