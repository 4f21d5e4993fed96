"""The recorder for days: size and duration splits named by start time, no sample lost across a split,
configuration repeated in every file, CDR from a ROS 2 bridge kept with its ros2msg schema, and
``activevital info``. Real router, real recorder process, files read by the official MCAP readers."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import zenoh
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.bus import BusSettings, get, session
from activevital.common.errors import ConfigError
from activevital.common.keys import key, status_key
from activevital.common.recording import read_recording, summary
from activevital.services.controller.arms.ros2_bridge import PoseStamped, pose_stamped_to_cdr
from activevital.services.recorder.record import parse_duration, parse_size, split_path

from .conftest import REPO, cli_env, sample_messages, start_cli, stop_process, wait_for

ROBOT = "days"
RMW_KEY = "0/arm/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_" + "0" * 64
NAME = re.compile(r"^rec-\d{8}T\d{6}\.\d{3}Z\.mcap$")


def test_sizes_durations_and_file_names() -> None:
    assert parse_size("500M") == 500 * 2**20
    assert parse_size("1.5GiB") == int(1.5 * 2**30)
    assert parse_size("4096") == 4096
    assert parse_duration("10m") == 600.0
    assert parse_duration("2h") == 7200.0
    assert parse_duration("15") == 15.0
    for bad in ("ten", "5X", "-1M"):
        with pytest.raises(ConfigError):
            parse_size(bad)
    with pytest.raises(ConfigError):
        parse_duration("soon")
    # 2026-01-02 03:04:05.678 UTC
    assert split_path(Path("/d/rec.mcap"), 1767323045_678_900_000) == Path("/d/rec-20260102T030405.678Z.mcap")


def test_the_recorder_knows_the_ros2_bridge_keys_and_types() -> None:
    from activevital.services.controller.arms import ros2_bridge as bridge
    from activevital.services.recorder import foreign

    assert foreign.ROS2_STREAM_TYPES == {
        bridge.TARGET_POSE_STREAM: bridge.POSE_STAMPED_TYPE,
        bridge.ARM_POSE_STREAM: bridge.POSE_STAMPED_TYPE,
        bridge.ARM_TWIST_STREAM: bridge.TWIST_STAMPED_TYPE,
    }
    assert foreign.is_cdr(pose_stamped_to_cdr(PoseStamped(1, "base", (0, 0, 0), (0, 0, 0, 1))))
    assert foreign.ros2_type_of("x", RMW_KEY) == "geometry_msgs/msg/PoseStamped"
    assert foreign.ros2_type_of("x", "0/odom/nav_msgs::msg::dds_::Odometry_/TypeHashNotSupported") == (
        "nav_msgs/msg/Odometry"
    )
    assert (
        foreign.foreign_schema("x", "0/odom/nav_msgs::msg::dds_::Odometry_/h") is None
    )  # no definition here
    assert foreign.ros2_type_of("x", "activevital/r/ros2/other") is None
    assert not foreign.is_cdr(b"AVM1....") and not foreign.is_cdr(b"\x00\x01\x00\x00")


def _config_and_frame() -> tuple[m.RadarConfig, m.RadarFrame]:
    samples = sample_messages()
    config = next(x for x in samples if isinstance(x, m.RadarConfig))
    frame = next(x for x in samples if isinstance(x, m.RadarFrame))
    return config, frame


def test_recording_splits_by_duration_without_losing_a_sample(router_endpoint: str, tmp_path: Path) -> None:
    base = tmp_path / "rec.mcap"
    recorder = start_cli(
        ["record", "-o", str(base), "--max-duration", "1.5s", "--also-keys", "0/**"],
        cli_env(router_endpoint, ROBOT),
        tmp_path / "recorder.log",
    )
    config, frame = _config_and_frame()
    n_frames = 0
    poses = 0
    try:
        with session(BusSettings(robot_id=ROBOT, connect=[router_endpoint])) as s:

            def status() -> m.Status | None:
                replies = get(s, status_key(ROBOT, "recorder"), m.Status, timeout_s=1.0)
                return replies[0] if replies else None

            def counters() -> dict[str, int]:
                st = status()
                return st.counters if st is not None else {}

            wait_for(
                lambda: (st := status()) is not None and st.detail.get("ready") == "true",
                60.0,
                "the recorder to subscribe",
            )
            # blocking publishers, like the services': a dropped sample here would be the test's own loss
            pubs = {
                stream: s.declare_publisher(
                    key(ROBOT, stream), congestion_control=zenoh.CongestionControl.BLOCK
                )
                for stream in ("radar/frames", "radar/config", "ros2/arm/pose", "ros2/arm/twist", "arm/state")
            }
            frames_pub, pose_pub = pubs["radar/frames"], pubs["ros2/arm/pose"]
            pubs["radar/config"].put(codec.encode(config))
            # a CDR payload on an architecture stream is a bad sample, not a foreign one
            pubs["arm/state"].put(pose_stamped_to_cdr(PoseStamped(1, "base", (0, 0, 0), (0, 0, 0, 1))))
            pubs["ros2/arm/twist"].put(b"not cdr at all")
            # rmw_zenoh's own key of a ROS 2 topic, outside the robot prefix (recorded by --also-keys)
            rmw_pose = PoseStamped(7, "base", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))
            s.declare_publisher(RMW_KEY, congestion_control=zenoh.CongestionControl.BLOCK).put(
                pose_stamped_to_cdr(rmw_pose)
            )
            started = time.monotonic()
            while time.monotonic() - started < 5.0:  # about 3 splits
                stamp = 1_000_000_000 + n_frames * 50_000_000
                msg = frame.model_copy(
                    update={"header": m.Header(stamp_ns=stamp, seq=n_frames), "frame_index": n_frames}
                )
                frames_pub.put(codec.encode(msg))
                if n_frames % 4 == 0:
                    pose = PoseStamped(stamp, "base", (0.1 * poses, 0.2, 0.3), (0.0, 0.0, 0.0, 1.0))
                    pose_pub.put(pose_stamped_to_cdr(pose))
                    poses += 1
                n_frames += 1
                time.sleep(0.01)
            total = n_frames + poses + 2
            wait_for(lambda: counters().get("recorded", 0) >= total, 30.0, f"{total} samples recorded")
            final = counters()
    finally:
        stop_process(recorder)
    assert recorder.returncode in (0, -15), (tmp_path / "recorder.log").read_text()
    assert final["recorded_foreign"] == poses + 1
    assert final["rejected"] == 2  # the CDR on arm/state and the junk on ros2/arm/twist

    files = sorted(tmp_path.glob("rec-*.mcap"))
    assert len(files) >= 3, [f.name for f in files]
    assert all(NAME.match(f.name) for f in files), [f.name for f in files]
    assert not base.exists()
    seen: list[int] = []
    decoded_poses: list[float] = []
    for f in files:
        info = summary(f)  # the official indexed reader: every file has its summary and index
        assert f"activevital/{ROBOT}/radar/config" in info["channels"], f"{f.name} lacks the radar config"
        frames = [r.decode() for r in read_recording(f, "**/radar/frames")]
        seen += [x.frame_index for x in frames]
        with open(f, "rb") as fh:
            reader = make_reader(fh, decoder_factories=[DecoderFactory()])
            for schema, channel, _message, ros_msg in reader.iter_decoded_messages(
                topics=[key(ROBOT, "ros2/arm/pose")]
            ):
                assert channel.message_encoding == "cdr"
                assert (schema.name, schema.encoding) == ("geometry_msgs/msg/PoseStamped", "ros2msg")
                assert ros_msg.header.frame_id == "base"
                decoded_poses.append(ros_msg.pose.position.x)
    assert seen == list(range(n_frames)), "frames lost or duplicated across the splits"
    rmw = []
    for f in files:
        with open(f, "rb") as fh:
            for schema, _c, _m, ros_msg in make_reader(
                fh, decoder_factories=[DecoderFactory()]
            ).iter_decoded_messages(topics=[RMW_KEY]):
                assert schema.name == "geometry_msgs/msg/PoseStamped"
                rmw.append((ros_msg.header.stamp.nanosec, ros_msg.pose.position.z))
    assert rmw == [(7, 3.0)]
    assert np.allclose(decoded_poses, [0.1 * i for i in range(poses)])

    out = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "info", "--json", *map(str, files)],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    )
    stats = [json.loads(line) for line in out.stdout.splitlines()]
    assert sum(s["keys"][key(ROBOT, "radar/frames")]["messages"] for s in stats) == n_frames
    first = stats[0]["keys"]
    assert first[key(ROBOT, "ros2/arm/pose")]["message_encoding"] == "cdr"
    assert first[key(ROBOT, "radar/frames")]["schema"] == "activevital.RadarFrame"
    assert first[key(ROBOT, "radar/frames")]["payload_bytes"] > 24_000 * 10
    table = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "info", str(files[0])],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,
    ).stdout
    assert "geometry_msgs/msg/PoseStamped" in table and "radar/frames" in table


def test_info_counts_rates_and_sizes_per_key(tmp_path: Path) -> None:
    from activevital.common.recording import RecordingWriter, key_statistics

    config, frame = _config_and_frame()
    path = tmp_path / "known.mcap"
    with RecordingWriter(path) as writer:
        writer.write_message(key("r", "radar/config"), config, log_time_ns=0)
        for i in range(41):  # 20 Hz for 2 s
            writer.write_message(key("r", "radar/frames"), frame, log_time_ns=i * 50_000_000)
        writer.write_raw(key("r", "ros2/arm/pose"), b"\x00\x01\x00\x00abcd", 10, "cdr", None)
    stats = key_statistics(path)
    frames = stats["keys"][key("r", "radar/frames")]
    assert frames["messages"] == 41 and frames["rate_hz"] == 20.0
    assert frames["payload_bytes"] == 41 * len(codec.encode(frame))
    assert frames["payload_bytes_per_s"] == round(frames["payload_bytes"] / 2.0, 1)
    assert stats["keys"][key("r", "radar/config")]["rate_hz"] is None  # one message has no rate
    assert stats["keys"][key("r", "ros2/arm/pose")]["message_encoding"] == "cdr"
    assert stats["duration_s"] == 2.0 and stats["messages"] == 43
    assert stats["file_bytes"] == path.stat().st_size


def test_info_tells_recorded_time_from_sensor_time(tmp_path: Path) -> None:
    """A lock-step demo records 25 s of sensor time in fewer seconds of wall clock: info says both."""
    from activevital.common.recording import RecordingWriter, key_statistics

    _, frame = _config_and_frame()
    path = tmp_path / "fast.mcap"
    with RecordingWriter(path) as writer:
        for i in range(41):  # 20 Hz in sensor time for 2 s, recorded in 1 s
            stamped = frame.model_copy(
                update={
                    "header": frame.header.model_copy(update={"stamp_ns": 3_000_000_000 + i * 50_000_000})
                }
            )
            writer.write_message(key("r", "radar/frames"), stamped, log_time_ns=i * 25_000_000)
    stats = key_statistics(path)
    frames = stats["keys"][key("r", "radar/frames")]
    assert frames["rate_hz"] == 40.0 and frames["sensor_rate_hz"] == 20.0
    assert stats["duration_s"] == 1.0 and stats["sensor_duration_s"] == 2.0
    assert stats["sensor_start_ns"] == 3_000_000_000 and stats["sensor_end_ns"] == 5_000_000_000
    table = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "info", str(path)], capture_output=True, text=True, cwd=REPO
    ).stdout
    assert "1.000 s recorded; sensor time 3.000 .. 5.000 s (2.000 s)" in table
    assert "40.00 Hz  20.00 Hz" in table


def test_info_on_a_bad_file_is_one_error_line(tmp_path: Path) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap file")
    out = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "info", str(bad)], capture_output=True, text=True, cwd=REPO
    )
    assert out.returncode == 2
    assert out.stderr.strip().startswith("activevital: error:") and str(bad) in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
