"""Shared fixtures: one sample of every message type, free loopback ports, a real router, process helpers."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from activevital.common import messages as m

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


def shared_or_skip(relative: str) -> Path:
    """A path under ../shared, or a skip with the reason (a user's clone has no ../shared; CI does)."""
    path = SHARED / relative
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{path} is missing in CI, where ../shared must be present")
        pytest.skip(f"{path} is not here (a clone without ../shared); these tests need the shared recordings")
    return path


def header(stamp_ns: int = 1_000_000_000, frame_id: str = "", seq: int = 3) -> m.Header:
    return m.Header(stamp_ns=stamp_ns, frame_id=frame_id, seq=seq)


def sample_messages() -> list[m.Message]:
    """One valid, non-trivial instance of every message type."""
    rng = np.random.default_rng(0)
    config = m.RadarConfig(
        header=header(frame_id="radar"),
        start_frequency_hz=57.5e9,
        slope_hz_per_s=91.5e12,
        sample_rate_hz=2e6,
        samples_per_chirp=128,
        chirps_per_frame=32,
        chirp_repetition_s=71.8e-6,
        frame_period_s=0.05,
        num_rx=3,
    )
    return [
        config,
        m.RadarFrame(
            header=header(frame_id="radar"),
            config_id=config.config_id(),
            frame_index=7,
            adc=rng.integers(-2000, 2000, (3, 32, 128)).astype(np.int16),
        ),
        m.CameraInfo(
            header=header(frame_id="camera_optical"),
            width=640,
            height=480,
            fx=600.0,
            fy=600.0,
            cx=319.5,
            cy=239.5,
        ),
        m.Image(
            header=header(),
            encoding="mono16",
            width=4,
            height=3,
            data=np.arange(12, dtype=np.uint16).reshape(3, 4),
        ),
        m.Keypoints2D(
            header=header(),
            image_width=640,
            image_height=480,
            points_px=rng.uniform(0, 480, (17, 2)).astype(np.float32),
            scores=np.full(17, 0.9, np.float32),
            box_px=(0.0, 0.0, 640.0, 480.0),
        ),
        m.ChestAnchor(
            header=header(),
            valid=True,
            u_px=330.2,
            v_px=200.5,
            depth_m=0.81,
            point_m=(0.01, -0.05, 0.81),
            normal=(0.0, 0.0, -1.0),
            shoulder_width_px=180.0,
            image_width=640,
            image_height=480,
        ),
        m.ArmCommand(
            header=header(frame_id="base"), position_m=(0.1, 0.2, 0.95), yaw_rad=0.1, pitch_rad=-0.05
        ),
        m.ArmState(
            header=header(frame_id="base"),
            position_m=(0.1, 0.2, 0.95),
            yaw_rad=0.1,
            pitch_rad=0.0,
            speed_m_s=0.02,
            moving=True,
        ),
        m.EStop(header=header(), engaged=True, reason="test"),
        m.ControllerStatus(
            header=header(),
            state=m.ControllerState.HOLD,
            paradigm="active",
            error_px=(1.0, -2.0),
            lateral_error_m=0.002,
            vertical_error_m=-0.001,
            depth_error_m=0.01,
            incidence_deg=3.0,
            aligned=True,
        ),
        m.VitalsEstimate(
            header=header(),
            algorithm="activevital",
            window_start_ns=0,
            window_end_ns=20_000_000_000,
            hr_bpm=71.8,
            br_bpm=12.1,
            breath_peak_times_ns=[1_000_000_000, 6_000_000_000],
            breath_intervals_s=[5.0],
            range_bin=33,
            range_m=0.84,
            hr_valid=True,
            br_valid=True,
            frames=400,
        ),
        m.VitalsWaveform(
            header=header(),
            algorithm="activevital",
            window_start_ns=0,
            sample_rate_hz=20.0,
            breath_mm=rng.normal(size=400).astype(np.float32),
            heart_mm=rng.normal(size=400).astype(np.float32),
        ),
        m.SimTruth(
            header=header(frame_id="base"),
            scenario="aligned",
            seed=1,
            br_bpm=12.0,
            hr_bpm=72.0,
            breath_peak_times_ns=[5],
            beat_times_ns=[7, 9],
            chest_point_m=(1.0, 0.0, 1.05),
            chest_normal=(-1.0, 0.0, 0.0),
            radar_position_m=(0.2, 0.0, 1.05),
            range_m=0.8,
            incidence_deg=2.0,
        ),
        m.SimClock(
            header=header(),
            epoch_wall_ns=time.time_ns(),
            speed=4.0,
            duration_s=40.0,
            scenario="aligned",
            scenario_json="{}",
        ),
        m.Status(header=header(), service="vitals", state="running", uptime_s=1.5, counters={"frames": 10}),
    ]


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(condition: Callable[[], bool], timeout_s: float, what: str, interval_s: float = 0.05) -> None:
    """Wait until ``condition()`` holds; fail with ``what`` after ``timeout_s`` (no fixed sleeps)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(interval_s)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


@pytest.fixture
def router_endpoint() -> Iterator[str]:
    """A real Zenoh router (a Python session in router mode) on a free loopback port."""
    from activevital.common.bus import BusSettings, open_session

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    router = open_session(BusSettings(mode="router", connect=[], listen=[endpoint]))
    try:
        yield endpoint
    finally:
        router.close()


def cli_env(endpoint: str, robot_id: str = "test") -> dict[str, str]:
    env = dict(os.environ)
    env.update({"ACTIVEVITAL_CONNECT": endpoint, "ACTIVEVITAL_ROBOT_ID": robot_id, "PYTHONUNBUFFERED": "1"})
    return env


def start_cli(args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    """Start ``activevital ARGS`` as a real process in its own session, output to ``log``."""
    out = open(log, "wb")  # noqa: SIM115
    try:
        return subprocess.Popen(
            [sys.executable, "-m", "activevital.cli", *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
        )
    finally:
        out.close()


def stop_process(proc: subprocess.Popen, timeout_s: float = 5.0) -> float:
    """SIGTERM ``proc``; returns the seconds it took to exit (kills it and fails past the timeout)."""
    started = time.monotonic()
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        raise AssertionError(f"process {proc.args} ignored SIGTERM for {timeout_s} s") from None
    return time.monotonic() - started
