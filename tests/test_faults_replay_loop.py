"""Stamps that go back on the bus: a recording replayed with ``activevital replay --loop`` into vitals.

Every loop restarts the stamps at the recording's start. The vitals service must count each jump
(``pipeline_time_jumps``), flag the first window after it ``time_jump``, and never build a window
across it: every window lies inside one pass of the recording.
"""

from __future__ import annotations

import threading
from pathlib import Path

import zenoh

from activevital.common import codec
from activevital.common.bus import BusSettings, get, session
from activevital.common.keys import key, status_key
from activevital.common.messages import Status, VitalsEstimate
from activevital.common.recording import RecordingWriter

from .conftest import cli_env, start_cli, stop_process, wait_for
from .test_vitals_pipeline import frames_of, make_config, synth_cube

ROBOT = "looped"


def test_looped_replay_never_builds_a_window_across_the_jump(router_endpoint: str, tmp_path: Path) -> None:
    config = make_config()
    adc, stamps = synth_cube(config, 24.5)  # windows end at 20, 22 and 24 s in every pass
    recording = tmp_path / "pass.mcap"
    with RecordingWriter(recording) as writer:
        writer.write_message(key("rec", "radar/config"), config, 1)
        for frame in frames_of(config, adc, stamps):
            writer.write_message(key("rec", "radar/frames"), frame, frame.header.stamp_ns + 2)
    env = cli_env(router_endpoint, ROBOT)
    vitals = start_cli(["vitals"], env, tmp_path / "vitals.log")
    replay = None
    got: list[VitalsEstimate] = []
    lock = threading.Lock()
    bus = BusSettings(robot_id=ROBOT, connect=[router_endpoint])
    try:
        with session(bus) as s:

            def status() -> Status | None:
                replies = get(s, status_key(ROBOT, "vitals"), Status, timeout_s=1.0)
                return replies[0] if replies else None

            def on_estimate(sample) -> None:
                with lock:
                    got.append(codec.decode(sample.payload.to_bytes(), VitalsEstimate))

            sub = s.declare_subscriber(key(ROBOT, "vitals/estimate"), on_estimate)
            wait_for(
                lambda: (st := status()) is not None and st.detail.get("ready") == "true",
                60.0,
                "vitals to be subscribed (ready)",
            )
            replay = start_cli(
                ["replay", str(recording), "--loop", "--rate", "8"], env, tmp_path / "replay.log"
            )

            def two_jumps_and_their_windows() -> bool:
                st = status()
                with lock:
                    n = len(got)
                return st is not None and st.counters.get("pipeline_time_jumps", 0) >= 2 and n >= 7

            wait_for(
                two_jumps_and_their_windows, 90.0, "two loops of the replay through vitals", interval_s=0.3
            )
            stop_process(replay)
            sub.undeclare()
        with lock:
            estimates = list(got)
        ends = [e.header.stamp_ns / 1e9 for e in estimates]
        assert ends[:7] == [20.0, 22.0, 24.0, 20.0, 22.0, 24.0, 20.0], ends
        for e in estimates:
            assert e.window_start_ns >= 0 and e.window_end_ns <= int(stamps[-1])
            assert e.window_end_ns - e.window_start_ns < 20e9
            assert ("time_jump" in e.flags) == (e.header.stamp_ns == 20e9 and e is not estimates[0])
            assert e.hr_valid and abs(e.hr_bpm - 72.0) < 2.0
        stop_process(vitals)
    finally:
        for proc in (replay, vitals):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()


def test_frames_that_overtake_their_config_are_held_and_run_not_lost(
    router_endpoint: str, tmp_path: Path
) -> None:
    # Config and frames travel on different keys, so the first frames of a radar can reach vitals
    # before its config (the replay above lost its first window that way one run in three).
    robot = "early"
    config = make_config()
    adc, stamps = synth_cube(config, 20.5)
    frames = frames_of(config, adc, stamps)
    env = cli_env(router_endpoint, robot)
    vitals = start_cli(["vitals"], env, tmp_path / "vitals.log")
    got: list[VitalsEstimate] = []
    lock = threading.Lock()
    try:
        with session(BusSettings(robot_id=robot, connect=[router_endpoint])) as s:

            def status() -> Status | None:
                replies = get(s, status_key(robot, "vitals"), Status, timeout_s=1.0)
                return replies[0] if replies else None

            def on_estimate(sample) -> None:
                with lock:
                    got.append(codec.decode(sample.payload.to_bytes(), VitalsEstimate))

            sub = s.declare_subscriber(key(robot, "vitals/estimate"), on_estimate)
            wait_for(
                lambda: (st := status()) is not None and st.detail.get("ready") == "true",
                60.0,
                "vitals to be subscribed (ready)",
            )
            # Blocking, not dropping, when the link is busy: this test is about order, not loss (a
            # burst of 40 frames on a busy machine may otherwise lose some on the way).
            block = zenoh.CongestionControl.BLOCK
            frames_pub = s.declare_publisher(key(robot, "radar/frames"), congestion_control=block)
            config_pub = s.declare_publisher(key(robot, "radar/config"), congestion_control=block)
            for frame in frames[:40]:
                frames_pub.put(codec.encode(frame))
            held: dict[str, int] = {}

            def forty_held() -> bool:
                st = status()
                if st is not None:
                    held.update(st.counters)
                return held.get("frames_before_config") == 40

            try:
                wait_for(forty_held, 30.0, "40 frames held before the config")
            except AssertionError as exc:
                raise AssertionError(f"{exc}; vitals counted {held}") from None
            config_pub.put(codec.encode(config))
            # The rest only once the config has arrived: on a loaded machine the frames published
            # after it could overtake it too, and past the hold's 64 frames the oldest are dropped
            # (frames_before_config_dropped), leaving less than one window (a fresh-clone run).
            wait_for(
                lambda: (st := status()) is not None and st.counters.get("pipeline_frames", 0) >= 40,
                30.0,
                "the 40 held frames to run once the config arrived",
            )
            for frame in frames[40:]:
                frames_pub.put(codec.encode(frame))
            try:
                wait_for(lambda: len(got) >= 1, 60.0, "the first window's estimate")
            except AssertionError as exc:
                # It timed out here once in a fresh-clone run, after the 40 held frames were counted.
                st = status()
                raise AssertionError(f"{exc}; vitals counted {st.counters if st else 'nothing'}") from None
            st = status()
            assert st is not None
            assert st.counters.get("pipeline_frames") == len(frames), st.counters
            assert "frames_before_config_dropped" not in st.counters, st.counters
            with lock:
                first = got[0]
            assert first.header.stamp_ns == 20_000_000_000 and first.window_start_ns == 0
            assert first.hr_valid and abs(first.hr_bpm - 72.0) < 2.0
            for publisher in (frames_pub, config_pub, sub):
                publisher.undeclare()
        stop_process(vitals)
    finally:
        if vitals.poll() is None:
            vitals.kill()
            vitals.wait()
