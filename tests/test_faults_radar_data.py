"""Radar data that is physically wrong, and stamps that jump: windows are invalid, never numbers.

A point target at 1 m breathing at 15/min with a 72 bpm heart (the synthetic cube of
test_vitals_pipeline) gives valid estimates; one defective frame (all zeros, saturated, a stuck
receiver) or a frame rate that changes without a new RadarConfig must make every window holding it
invalid (hr_bpm and br_bpm None), and only those. Stamps that go backwards, repeat, or jump far
ahead reset the window (never built across the jump), are counted and flagged, and estimates resume.
The last test runs the same through the vitals service as a real process.
"""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

from activevital.common import codec
from activevital.common.bus import BusSettings, session
from activevital.common.keys import key
from activevital.common.messages import Header, RadarFrame, VitalsEstimate
from activevital.services.vitals.pipeline import VitalsPipeline

from .conftest import cli_env, start_cli, stop_process, wait_for
from .test_vitals_pipeline import FRAME_S, frames_of, make_config, synth_cube

PERIOD_NS = round(FRAME_S * 1e9)


@pytest.fixture(scope="module")
def stream():
    config = make_config()
    adc, stamps = synth_cube(config, 44.0)
    return config, adc, stamps


def _run(config, frames):
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    out = []
    for frame in frames:
        out += [e for e, _ in pipeline.push_frame(frame)]
    return pipeline, out


def _holds(estimate: VitalsEstimate, stamp_ns: int) -> bool:
    return estimate.window_start_ns <= stamp_ns <= estimate.window_end_ns


def _defective(adc: np.ndarray, kind: str) -> np.ndarray:
    bad = adc.copy()
    if kind == "zeros":
        bad[:] = 0
    elif kind == "saturated":
        bad[0, 0, :4] = 32767  # a few samples at the top rail clip the echo
    elif kind == "stuck_rx":
        bad[1] = 1234
    return bad


@pytest.mark.parametrize("kind", ["zeros", "saturated", "stuck_rx"])
def test_one_defective_frame_invalidates_exactly_the_windows_holding_it(stream, kind: str) -> None:
    config, adc, stamps = stream
    at = 500  # the frame at 25 s: in windows ending 26..44 s, not in those ending 20..24 s
    adc = adc.copy()
    adc[at] = _defective(adc[at], kind)
    pipeline, out = _run(config, frames_of(config, adc, stamps))
    assert pipeline.counters["defective_frames"] == 1
    assert out
    for e in out:
        if _holds(e, int(stamps[at])):
            assert not e.hr_valid and not e.br_valid and e.hr_bpm is None and e.br_bpm is None
            assert kind in e.flags
        else:
            assert e.hr_valid and e.br_valid and abs(e.hr_bpm - 72.0) < 2.0, e.flags
    assert any(_holds(e, int(stamps[at])) for e in out) and any(not _holds(e, int(stamps[at])) for e in out)


@pytest.mark.parametrize(
    ("new_period", "name"), [(0.025, "twice as fast"), (0.075, "1.5x slower"), (0.1, "half rate")]
)
def test_a_frame_rate_that_changes_mid_stream_makes_its_windows_invalid(stream, new_period, name) -> None:
    config, adc, stamps = stream
    switch = 500  # from 25 s the source runs at another rate, with the same RadarConfig
    new_stamps = stamps.copy()
    new_stamps[switch:] = stamps[switch - 1] + np.round(
        (np.arange(len(stamps) - switch) + 1) * new_period * 1e9
    )
    pipeline, out = _run(config, frames_of(config, adc, new_stamps))
    assert pipeline.counters["time_jumps"] == 0
    changed = [e for e in out if e.window_end_ns >= new_stamps[switch]]
    before = [e for e in out if e.window_end_ns < new_stamps[switch]]
    assert changed and before
    for e in changed:
        assert not e.hr_valid and not e.br_valid and e.hr_bpm is None and e.br_bpm is None, (name, e.flags)
        assert "frame_rate" in e.flags
    for e in before:
        assert e.hr_valid and e.br_valid


def test_duplicated_backwards_and_far_future_stamps_reset_are_counted_and_do_not_poison(stream) -> None:
    config, adc, stamps = stream
    frames = frames_of(config, adc, stamps)

    def restamped(frame: RadarFrame, stamp_ns: int) -> RadarFrame:
        return frame.model_copy(update={"header": Header(stamp_ns=stamp_ns, seq=frame.header.seq)})

    far = 2**63 - 1  # the largest stamp a message may carry
    sequence = [
        *frames[:420],  # 21 s: one window at 20 s
        frames[419],  # a duplicate
        restamped(frames[420], far),  # one frame from the far future
        restamped(frames[421], 0),  # one stamped zero
        *frames[422:],  # the clock carries on where it was
    ]
    pipeline, out = _run(config, sequence)
    assert pipeline.counters["time_jumps"] == 4  # duplicate, far ahead, back to zero, back to 21.1 s
    jump_at = int(stamps[419])
    for e in out:  # no window spans a jump: each lies wholly before, or wholly after the last one
        assert e.window_end_ns < jump_at or e.window_start_ns >= int(stamps[422])
        assert e.window_end_ns - e.window_start_ns < 20e9
    after = [e for e in out if e.window_start_ns >= int(stamps[422])]
    assert after, "estimates must resume once the stamps are sane again"
    assert "time_jump" in after[0].flags and all("time_jump" not in e.flags for e in after[1:])
    assert all(e.hr_valid and abs(e.hr_bpm - 72.0) < 2.0 for e in after)


def test_vitals_service_marks_defective_windows_invalid_and_counts_jumps(
    router_endpoint: str, tmp_path: Path
) -> None:
    robot = "faulty_radar"
    config, adc, stamps = make_config(), *synth_cube(make_config(), 28.0)
    adc = adc.copy()
    adc[470] = 0  # an all-zero frame at 23.5 s
    frames = frames_of(config, adc, stamps)
    # then the stream repeats from the start: the stamps go back by 28 s (a looped replay)
    frames += frames_of(config, adc, stamps)[:50]
    proc = start_cli(["vitals"], cli_env(router_endpoint, robot), tmp_path / "vitals.log")
    bus = BusSettings(robot_id=robot, connect=[router_endpoint])
    got: list[VitalsEstimate] = []
    lock = threading.Lock()
    try:
        with session(bus) as s:
            from activevital.common.bus import get
            from activevital.common.keys import status_key
            from activevital.common.messages import Status

            def status() -> Status | None:
                replies = get(s, status_key(robot, "vitals"), Status, timeout_s=1.0)
                return replies[0] if replies else None

            def on_estimate(sample) -> None:
                with lock:
                    got.append(codec.decode(sample.payload.to_bytes(), VitalsEstimate))

            sub = s.declare_subscriber(key(robot, "vitals/estimate"), on_estimate)
            config_pub = s.declare_publisher(key(robot, "radar/config"))

            def configured() -> bool:
                config_pub.put(codec.encode(config))
                st = status()
                return st is not None and st.counters.get("streams", 0) == 1

            wait_for(configured, 60.0, "vitals to take the radar config", interval_s=0.3)
            import zenoh

            frames_pub = s.declare_publisher(
                key(robot, "radar/frames"), congestion_control=zenoh.CongestionControl.BLOCK
            )
            for frame in frames:
                frames_pub.put(codec.encode(frame))
            wait_for(
                lambda: (st := status()) is not None and st.counters.get("pipeline_frames", 0) == len(frames),
                30.0,
                "vitals to take every frame",
            )
            st = status()
            sub.undeclare()
        assert st.counters["pipeline_time_jumps"] == 1 and st.counters["pipeline_defective_frames"] == 1
        with lock:
            estimates = list(got)
        assert [e.header.stamp_ns / 1e9 for e in estimates] == [20.0, 22.0, 24.0, 26.0]
        for e in estimates:
            if _holds(e, int(stamps[470])):
                assert e.hr_bpm is None and e.br_bpm is None and "zeros" in e.flags
            else:
                assert e.hr_valid and abs(e.hr_bpm - 72.0) < 2.0
        stop_process(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert "Traceback" not in (tmp_path / "vitals.log").read_text()
