"""RealSense depth filters, presets and JSON settings, and playback of a recording through the driver.

Two layers: the stand-in SDK of ``test_vision_cameras`` (extended here with the filter, option,
advanced-mode and playback calls the driver makes) checks what the driver asks of librealsense; the
real pyrealsense2, where installed, records a software device to a rosbag2 file and plays it back
through the same driver, filters included.
"""

from __future__ import annotations

import json
import sys
import time
import types
from pathlib import Path

import numpy as np
import pytest

from activevital.common.errors import ConfigError, DriverError
from activevital.services.vision.cameras.realsense import RealSenseCamera, RealSenseSettings

from .test_vision_cameras import fake_realsense

# The pipeline repeats a frame set per stream: (colour, depth) timestamps in ms.
_SETS = ((100.0, 100.0), (100.0, 100.0), (133.3, 133.3), (166.6, 166.6))


def _stand_in(
    width: int = 64, height: int = 48, advanced_enabled: bool = True, sets=_SETS
) -> types.ModuleType:
    rs = fake_realsense(width, height)
    calls: list[tuple] = []
    rs.calls = calls
    rs.option = types.SimpleNamespace(visual_preset="visual_preset", holes_fill="holes_fill")
    rs.rs400_visual_preset = types.SimpleNamespace(high_accuracy=3, high_density=4, hand=2, default=1)
    rs.format.rgb8 = "rgb8"

    class _Filter:
        def __init__(self, name: str, *args) -> None:
            self.name = (name, *args)
            calls.append(("new", *self.name))

        def set_option(self, option, value) -> None:
            calls.append(("option", self.name[0], option, value))

        def process(self, frame):
            calls.append(("process", *self.name))
            if self.name[0] == "hole_filling":
                pixels = frame.pixels.copy()
                pixels[pixels == 0] = 1  # the stand-in's idea of a filled hole
                return type(frame)(pixels, frame.timestamp_ms)
            return frame

    rs.disparity_transform = lambda to_disparity: _Filter("disparity", to_disparity)
    rs.spatial_filter = lambda: _Filter("spatial")
    rs.temporal_filter = lambda: _Filter("temporal")
    rs.hole_filling_filter = lambda: _Filter("hole_filling")

    class _Advanced:
        def __init__(self, device) -> None:
            pass

        def is_enabled(self) -> bool:
            return advanced_enabled

        def load_json(self, text: str) -> None:
            calls.append(("load_json", json.loads(text)))

    rs.rs400_advanced_mode = _Advanced
    # Depth with a hole, so that hole filling shows in the result.
    depth = np.full((height, width), 950, np.uint16)
    depth[5:9, 5:9] = 0
    stamps = iter(sets)

    def frames():
        pair = next(stamps, None)
        if pair is None:
            return None
        color = np.full((height, width, 3), 7, np.uint8)
        return types.SimpleNamespace(
            get_color_frame=lambda: realsense_frame(color, pair[0]),
            get_depth_frame=lambda: realsense_frame(depth, pair[1]),
        )

    from .test_vision_cameras import _Frame as realsense_frame

    sensor = types.SimpleNamespace(
        get_depth_scale=lambda: 0.001,
        supports=lambda option: True,
        set_option=lambda option, value: calls.append(("sensor_option", option, value)),
    )
    playback = types.SimpleNamespace(set_real_time=lambda on: calls.append(("real_time", on)))
    device = types.SimpleNamespace(first_depth_sensor=lambda: sensor, as_playback=lambda: playback)
    intrinsics = types.SimpleNamespace(
        width=width, height=height, fx=50.0, fy=51.0, ppx=31.5, ppy=23.5, coeffs=[0.0] * 5
    )
    profile = types.SimpleNamespace(
        get_device=lambda: device,
        get_stream=lambda stream: types.SimpleNamespace(
            as_video_stream_profile=lambda: types.SimpleNamespace(
                get_intrinsics=lambda: intrinsics, fps=lambda: 30
            )
        ),
    )

    class Pipeline:
        def start(self, config):
            return profile

        def wait_for_frames(self, timeout_ms):
            f = frames()
            if f is None:
                raise RuntimeError("Frame didn't arrive within 2000")
            return f

        def try_wait_for_frames(self, timeout_ms):
            f = frames()
            return (f is not None), f

        def stop(self):
            calls.append(("stop",))

    class Config:
        def enable_stream(self, *args):
            calls.append(("enable_stream", *args))

        def enable_device(self, serial):
            calls.append(("device", serial))

        def enable_device_from_file(self, path, repeat_playback=True):
            calls.append(("from_file", path, repeat_playback))

    rs.pipeline, rs.config = Pipeline, Config
    return rs


def test_filters_run_in_librealsense_order_on_the_aligned_depth(monkeypatch) -> None:
    rs = _stand_in()
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    options = RealSenseSettings(
        filters=["hole_filling", "temporal", "spatial"], hole_filling_mode="nearest_from_around"
    )
    with RealSenseCamera(64, 48, fps=30, options=options) as camera:
        first = camera.read()
        second = camera.read()
    assert [c[1:] for c in rs.calls if c[0] == "new"] == [
        ("disparity", True), ("spatial",), ("temporal",), ("disparity", False), ("hole_filling",)
    ]  # fmt: skip
    assert ("option", "hole_filling", "holes_fill", 2.0) in rs.calls
    # The repeated frame set of the first colour frame is not sent twice.
    assert (first.stamp_ns, second.stamp_ns) == (100_000_000, 133_300_000)
    assert first.depth_u16[6, 6] == 1 and first.depth_u16[0, 0] == 950
    processed = [c[1] for c in rs.calls if c[0] == "process"]
    assert processed == ["disparity", "spatial", "temporal", "disparity", "hole_filling"] * 2


def test_no_filters_leave_the_depth_as_aligned(monkeypatch) -> None:
    rs = _stand_in()
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    with RealSenseCamera(64, 48, fps=30) as camera:
        assert camera.read().depth_u16[6, 6] == 0
    assert not [c for c in rs.calls if c[0] in ("new", "process")]


def test_preset_and_json_settings_reach_a_live_camera(monkeypatch, tmp_path: Path) -> None:
    rs = _stand_in()
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    settings = tmp_path / "high-accuracy.json"
    settings.write_text(json.dumps({"param-disparityshift": "0", "controls-laserpower": "150"}))
    with RealSenseCamera(
        64, 48, fps=30, options=RealSenseSettings(preset="high_accuracy", settings_json=settings)
    ):
        pass
    assert ("sensor_option", "visual_preset", 3.0) in rs.calls
    assert ("load_json", {"param-disparityshift": "0", "controls-laserpower": "150"}) in rs.calls
    rs_off = _stand_in(advanced_enabled=False)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs_off)
    with pytest.raises(DriverError, match="advanced mode is off"):
        RealSenseCamera(64, 48, fps=30, options=RealSenseSettings(settings_json=settings)).open()
    assert ("stop",) in rs_off.calls  # a refused start releases the pipeline


def test_bad_settings_and_recordings_are_config_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="settings file not found"):
        RealSenseCamera(options=RealSenseSettings(settings_json=tmp_path / "none.json"))
    broken = tmp_path / "broken.json"
    broken.write_text("[1, 2")
    with pytest.raises(ConfigError, match=r"broken\.json: not a RealSense advanced-mode JSON"):
        RealSenseCamera(options=RealSenseSettings(settings_json=broken))
    with pytest.raises(ConfigError, match="recording not found"):
        RealSenseCamera(options=RealSenseSettings(playback=tmp_path / "none.bag"))
    with pytest.raises(ConfigError, match=r"ends in \.bag or \.db3"):
        RealSenseCamera(options=RealSenseSettings(playback=broken))
    bag = tmp_path / "r.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    with pytest.raises(ConfigError, match="apply to a live camera"):
        RealSenseCamera(options=RealSenseSettings(playback=bag, preset="high_density"))
    with pytest.raises(ValueError):
        RealSenseSettings(filters=["decimation"])


def test_playback_goes_through_the_same_pipeline_and_ends(monkeypatch, tmp_path: Path) -> None:
    rs = _stand_in()
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    bag = tmp_path / "session.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    options = RealSenseSettings(playback=bag, real_time=False, filters=["hole_filling"])
    with RealSenseCamera(options=options) as camera:
        captures = []
        while (capture := camera.read()) is not None:
            captures.append(capture)
    assert ("from_file", str(bag), False) in rs.calls and ("real_time", False) in rs.calls
    assert not [c for c in rs.calls if c[0] in ("enable_stream", "sensor_option")]
    assert [c.stamp_ns for c in captures] == [100_000_000, 133_300_000, 166_600_000]
    assert all(c.depth_u16[6, 6] == 1 for c in captures)


def test_colour_waits_for_the_depth_of_its_own_moment(monkeypatch, tmp_path: Path) -> None:
    """A frame set filled with the other stream's last frame is not a pair (half a period apart)."""
    sets = ((100.0, 100.0), (133.3, 100.0), (133.3, 133.3), (166.6, 199.9), (199.9, 199.9))
    rs = _stand_in(sets=sets)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    bag = tmp_path / "session.bag"
    bag.write_bytes(b"#ROSBAG V2.0\n")
    with RealSenseCamera(options=RealSenseSettings(playback=bag, real_time=False)) as camera:
        captures = []
        while (capture := camera.read()) is not None:
            captures.append(capture)
    # 133.3 waits for its own depth; 166.6 never gets one and is dropped.
    assert [c.stamp_ns for c in captures] == [100_000_000, 133_300_000, 199_900_000]


def test_a_live_camera_whose_streams_never_pair_is_an_error(monkeypatch) -> None:
    sets = [(100.0 + 33.3 * i, 80.0 + 33.3 * i) for i in range(100)]  # depth always 20 ms early
    rs = _stand_in(sets=sets)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    with RealSenseCamera() as camera, pytest.raises(DriverError, match="not synchronised"):
        camera.read()


# ---------------------------------------------------------------------------------------------
# The real SDK: a software device recorded to rosbag2 and played back through the driver.


def _record(rs, path: Path, frames: int = 8, width: int = 64, height: int = 48) -> None:
    device = rs.software_device()
    depth_sensor, color_sensor = device.add_sensor("Depth"), device.add_sensor("Color")
    intr = rs.intrinsics()
    intr.width, intr.height, intr.fx, intr.fy, intr.ppx, intr.ppy = width, height, 50.0, 51.0, 31.5, 23.5
    intr.model, intr.coeffs = rs.distortion.brown_conrady, [0.0] * 5

    def stream(kind, uid, bpp, fmt):
        s = rs.video_stream()
        s.type, s.index, s.uid, s.width, s.height, s.fps, s.bpp, s.fmt = (
            kind,
            0,
            uid,
            width,
            height,
            30,
            bpp,
            fmt,
        )
        s.intrinsics = intr
        return s

    depth_profile = depth_sensor.add_video_stream(stream(rs.stream.depth, 0, 2, rs.format.z16))
    color_profile = color_sensor.add_video_stream(stream(rs.stream.color, 1, 3, rs.format.bgr8))
    depth_sensor.add_read_only_option(rs.option.depth_units, 0.001)
    identity = rs.extrinsics()
    identity.rotation, identity.translation = [1, 0, 0, 0, 1, 0, 0, 0, 1], [0, 0, 0]
    depth_profile.register_extrinsics_to(color_profile, identity)
    recorder = rs.recorder(str(path), device)
    queues = rs.frame_queue(16), rs.frame_queue(16)
    depth_sensor.open(depth_profile)
    color_sensor.open(color_profile)
    depth_sensor.start(queues[0])
    color_sensor.start(queues[1])
    for i in range(frames):
        depth = np.full((height, width), 1000 + 10 * i, np.uint16)
        depth[20:24, 30:34] = 0  # a hole
        color = np.full((height, width, 3), 20 * i, np.uint8)
        for sensor, profile, pixels, bpp in (
            (depth_sensor, depth_profile, depth, 2),
            (color_sensor, color_profile, color, 3),
        ):
            f = rs.software_video_frame()
            f.pixels, f.stride, f.bpp = pixels, width * bpp, bpp
            f.timestamp, f.domain, f.frame_number = 1000.0 + 33.3 * i, rs.timestamp_domain.global_time, i
            f.profile = profile.as_video_stream_profile()
            sensor.on_video_frame(f)
        time.sleep(0.035)
    for sensor in (depth_sensor, color_sensor):
        sensor.stop()
        sensor.close()
    del recorder  # closes the file


def test_a_real_recording_plays_back_with_filters(tmp_path: Path) -> None:
    rs = pytest.importorskip("pyrealsense2")
    recording = tmp_path / "session.db3"  # librealsense 2.56+ records rosbag2
    _record(rs, recording)
    assert recording.is_file()

    def play(filters: list[str]) -> tuple[list, object]:
        with RealSenseCamera(
            options=RealSenseSettings(playback=recording, real_time=False, filters=filters)
        ) as cam:
            info = cam.info()
            out = []
            while (capture := cam.read()) is not None:
                out.append(capture)
        return out, info

    raw, info = play([])
    assert (info.width, info.height, info.fx, info.fy, info.cx, info.cy) == (64, 48, 50.0, 51.0, 31.5, 23.5)
    assert info.depth_scale_m == pytest.approx(0.001)
    assert len(raw) >= 5 and len({c.stamp_ns for c in raw}) == len(raw)
    stamps = [c.stamp_ns for c in raw]
    assert stamps == sorted(stamps) and all(s % 1000 == 0 for s in stamps)
    for c in raw:
        k = round((c.stamp_ns / 1e6 - 1000.0) / 33.3)
        assert c.color_bgr[0, 0, 0] == 20 * k  # colour and its own depth frame, paired
        assert c.depth_u16[0, 0] == 1000 + 10 * k and c.depth_u16[21, 31] == 0
    filled, _ = play(["spatial", "temporal", "hole_filling"])
    # librealsense may drop the very first frame set of a playback, so the counts can differ by one.
    assert len(filled) >= 5 and {c.stamp_ns for c in filled} <= {
        round((1000.0 + 33.3 * k) * 1e6) for k in range(8)
    }
    assert all(c.depth_u16[21, 31] > 900 for c in filled)  # the hole is filled from its neighbours
    assert all(c.depth_u16[0, 0] > 0 for c in filled)


def test_camera_service_publishes_a_played_back_recording(router_endpoint: str, tmp_path: Path) -> None:
    """``activevital camera --driver realsense --realsense.playback FILE`` as a process, onto the bus."""
    rs = pytest.importorskip("pyrealsense2")
    from activevital.common import messages as m
    from activevital.common.bus import BusSettings, session, subscribe
    from activevital.services.vision.imaging import decode_image

    from .conftest import cli_env, start_cli, stop_process, wait_for

    recording = tmp_path / "session.db3"
    _record(rs, recording)
    robot = "rsplay"
    bus = BusSettings(robot_id=robot, connect=[router_endpoint])
    depths: list[m.Image] = []
    infos: list[m.CameraInfo] = []
    args = ["camera", "--driver", "realsense", "--realsense.playback", str(recording), "--realsense.loop",
            "--realsense.filters", '["hole_filling"]']  # fmt: skip
    proc = start_cli(args, cli_env(router_endpoint, robot), tmp_path / "camera.log")
    try:
        with session(bus) as s:
            subs = [
                subscribe(s, bus.key("camera/depth"), m.Image, lambda k, msg: depths.append(msg)),
                subscribe(s, bus.key("camera/info"), m.CameraInfo, lambda k, msg: infos.append(msg)),
            ]
            wait_for(lambda: len(depths) >= 10 and infos, 60.0, "depth images from the played recording")
            for sub in subs:
                sub.undeclare()
        assert stop_process(proc) < 2.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert (infos[-1].width, infos[-1].height, infos[-1].fx) == (64, 48, 50.0)
    for image in depths:
        depth = decode_image(image)
        assert depth.shape == (48, 64) and depth[21, 31] > 900  # the hole, filled by the driver
        assert (int(depth[0, 0]) - 1000) % 10 == 0 and 1000 <= depth[0, 0] < 1080
