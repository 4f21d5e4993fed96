"""Camera drivers: OpenCV on a written video file with depth frames, RealSense through a stand-in SDK."""

from __future__ import annotations

import json
import math
import sys
import types

import cv2
import numpy as np
import pytest

from activevital.common.errors import ConfigError, DriverError
from activevital.services.vision.cameras import opencv as cv_camera
from activevital.services.vision.cameras import realsense

WIDTH, HEIGHT, FRAMES = 64, 48, 4


@pytest.fixture
def video_file(tmp_path):
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 10.0, (WIDTH, HEIGHT))
    if not writer.isOpened():
        pytest.skip("this OpenCV build cannot write MJPG video")
    for k in range(FRAMES):
        writer.write(np.full((HEIGHT, WIDTH, 3), 40 * k + 20, dtype=np.uint8))
    writer.release()
    return path


def write_depth_frames(folder, count: int, kinds=("png", "npy")) -> list[np.ndarray]:
    folder.mkdir()
    frames = []
    for k in range(count):
        depth = np.full((HEIGHT, WIDTH), 1000 + k, dtype=np.uint16)
        kind = kinds[k % len(kinds)]
        if kind == "png":
            cv2.imwrite(str(folder / f"frame_{k:03d}.png"), depth)
        else:
            np.save(folder / f"frame_{k:03d}.npy", depth)
        frames.append(depth)
    (folder / "notes.txt").write_text("not a frame")
    return frames


def test_default_intrinsics_come_from_the_field_of_view():
    info = cv_camera.default_camera_info(640, 480, hfov_deg=90.0)
    assert info.fx == pytest.approx(320.0) and info.fy == pytest.approx(320.0)
    assert (info.cx, info.cy) == (319.5, 239.5)
    # A ray through the image edge makes half the field of view with the axis.
    assert math.degrees(math.atan((639.5 - info.cx) / info.fx)) == pytest.approx(45.0, abs=0.1)


def test_video_file_with_depth_frames_in_name_order(video_file, tmp_path):
    depths = write_depth_frames(tmp_path / "depth", FRAMES)
    with cv_camera.OpenCvCamera(str(video_file), depth_dir=tmp_path / "depth", start_ns=1_000) as camera:
        info = camera.info()
        assert (info.width, info.height) == (WIDTH, HEIGHT)
        captures = []
        while (capture := camera.read()) is not None:
            captures.append(capture)
    assert len(captures) == FRAMES
    # Stamps from the file's 10 Hz rate: deterministic across runs.
    assert [c.stamp_ns for c in captures] == [1_000 + k * 100_000_000 for k in range(FRAMES)]
    for k, capture in enumerate(captures):
        assert capture.color_bgr.shape == (HEIGHT, WIDTH, 3) and capture.color_bgr.dtype == np.uint8
        assert abs(int(capture.color_bgr.mean()) - (40 * k + 20)) <= 3
        np.testing.assert_array_equal(capture.depth_u16, depths[k])


def test_fewer_depth_frames_end_the_stream_and_a_size_mismatch_is_refused(video_file, tmp_path):
    write_depth_frames(tmp_path / "depth", 2)
    with cv_camera.OpenCvCamera(video_file, depth_dir=tmp_path / "depth") as camera:
        assert camera.read() is not None and camera.read() is not None
        assert camera.read() is None
    (tmp_path / "small").mkdir()
    np.save(tmp_path / "small" / "a.npy", np.zeros((10, 10), np.uint16))
    with (
        cv_camera.OpenCvCamera(video_file, depth_dir=tmp_path / "small") as camera,
        pytest.raises(DriverError, match="registered"),
    ):
        camera.read()


def test_intrinsics_file_is_used_and_checked_against_the_frame_size(video_file, tmp_path):
    path = tmp_path / "info.json"
    path.write_text(
        json.dumps({"width": WIDTH, "height": HEIGHT, "fx": 50.0, "fy": 51.0, "cx": 31.0, "cy": 23.0})
    )
    with cv_camera.OpenCvCamera(video_file, intrinsics=path) as camera:
        assert (camera.info().fx, camera.info().fy) == (50.0, 51.0)
        assert camera.read().depth_u16 is None
    path.write_text(json.dumps({"width": 640, "height": 480, "fx": 50.0, "fy": 51.0, "cx": 31.0, "cy": 23.0}))
    with pytest.raises(ConfigError, match="640x480"):
        cv_camera.OpenCvCamera(video_file, intrinsics=path).open()
    path.write_text(json.dumps({"width": WIDTH}))
    with pytest.raises(ConfigError, match="not a valid CameraInfo"):
        cv_camera.OpenCvCamera(video_file, intrinsics=path)


def test_missing_sources_are_driver_or_config_errors(tmp_path):
    with pytest.raises(DriverError, match="does not exist"):
        cv_camera.OpenCvCamera(tmp_path / "none.avi").open()
    with pytest.raises(ConfigError):
        cv_camera.OpenCvCamera(0, depth_dir=tmp_path / "absent")
    assert cv_camera.OpenCvCamera("3").is_device


def test_realsense_without_the_sdk_says_what_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)
    with pytest.raises(DriverError, match="pyrealsense2"):
        realsense.RealSenseCamera().open()


class _Frame:
    def __init__(self, pixels: np.ndarray, timestamp_ms: float) -> None:
        self.pixels, self.timestamp_ms = pixels, timestamp_ms

    def __bool__(self) -> bool:
        return True

    def get_data(self) -> np.ndarray:
        return self.pixels

    def get_timestamp(self) -> float:
        return self.timestamp_ms

    def get_frame_timestamp_domain(self) -> str:
        return "timestamp_domain.global_time"


def fake_realsense(width: int, height: int) -> types.ModuleType:
    """The slice of the pyrealsense2 API the driver uses, with D435-like values."""
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.format = types.SimpleNamespace(bgr8="bgr8", z16="z16")
    enabled: list[tuple] = []
    intrinsics = types.SimpleNamespace(
        width=width, height=height, fx=615.2, fy=615.9, ppx=322.1, ppy=241.7, coeffs=[0.0] * 5
    )
    profile = types.SimpleNamespace(
        get_device=lambda: types.SimpleNamespace(
            first_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.0010000000474974513)
        ),
        get_stream=lambda stream: types.SimpleNamespace(
            as_video_stream_profile=lambda: types.SimpleNamespace(
                get_intrinsics=lambda: intrinsics, fps=lambda: 30
            )
        ),
    )
    frames = types.SimpleNamespace(
        get_color_frame=lambda: _Frame(np.full((height, width, 3), 7, np.uint8), 1_702_000_000_123.456),
        get_depth_frame=lambda: _Frame(np.full((height, width), 950, np.uint16), 1_702_000_000_123.456),
    )
    state = {"stopped": 0}

    class Pipeline:
        def start(self, config):
            return profile

        def wait_for_frames(self, timeout_ms):
            return frames

        def stop(self):
            state["stopped"] += 1

    class Config:
        def enable_stream(self, *args):
            enabled.append(args)

        def enable_device(self, serial):
            enabled.append(("device", serial))

    rs.pipeline, rs.config = Pipeline, Config
    rs.align = lambda stream: types.SimpleNamespace(process=lambda f: f)
    rs.enabled, rs.state = enabled, state
    return rs


def test_realsense_maps_intrinsics_depth_scale_and_hardware_stamps(monkeypatch):
    rs = fake_realsense(640, 480)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    with realsense.RealSenseCamera(640, 480, fps=30, serial="123") as camera:
        info = camera.info()
        capture = camera.read()
    assert ("device", "123") in rs.enabled
    assert ("color", 640, 480, "bgr8", 30) in rs.enabled and ("depth", 640, 480, "z16", 30) in rs.enabled
    assert (info.fx, info.fy, info.cx, info.cy) == (615.2, 615.9, 322.1, 241.7)
    assert info.depth_scale_m == pytest.approx(0.001)
    assert capture.stamp_ns == 1_702_000_000_123_456_000
    assert capture.depth_u16.dtype == np.uint16 and capture.depth_u16.shape == (480, 640)
    assert capture.color_bgr.shape == (480, 640, 3)
    assert camera.timestamp_domain.endswith("global_time")
    assert rs.state["stopped"] == 1
    with pytest.raises(ValueError):
        realsense.RealSenseCamera(fps=29.97)
