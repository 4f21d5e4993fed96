"""``activevital camera``: an RGB-D camera onto ``camera/info``, ``camera/color`` and ``camera/depth``.

Runs where the camera is plugged in. Capture runs on its own thread into a drop-oldest queue; the
publisher thread encodes (JPEG colour, lossless JPEG XL, 16-bit PNG or zstd depth) and publishes, so a slow
network or subscriber never stalls capture: the oldest frame is dropped and counted instead. Depth goes
out with every ``depth_every``-th frame (default 2), with its colour frame's stamp and seq.
Drivers: ``sim`` (rendered from the simulated world at the arm's pose), ``realsense``, ``opencv``
(a V4L2 device or a video file, depth from a folder of frames) and ``replay`` (camera keys of a recording).
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings
from activevital.common.imaging import DepthCodec
from activevital.common.keys import Stream
from activevital.common.messages import ArmState, CameraInfo, Header, Image, vec3
from activevital.common.service import ServiceContext, run_service
from activevital.services.vision.cameras.realsense import RealSenseSettings
from activevital.services.vision.imaging import CameraCapture as Capture
from activevital.services.vision.imaging import DropOldestQueue, encode_color, encode_depth


class CameraSettings(BaseModel):
    """Settings of the camera publisher."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    driver: Literal["sim", "realsense", "opencv", "replay"] = Field(
        default="sim", description="[enum] camera source"
    )
    fps: float = Field(default=15.0, gt=0, le=120, description="[Hz] frame rate (sensor time for sim)")
    width: int = Field(default=640, gt=0, description="[px] requested width (realsense, opencv)")
    height: int = Field(default=480, gt=0, description="[px] requested height (realsense, opencv)")
    jpeg_quality: int = Field(default=85, ge=1, le=100, description="[-] JPEG quality of camera/color")
    depth_codec: DepthCodec = Field(
        default="jxl",
        description="[enum] lossless depth codec (JPEG XL: the smallest on stereo depth, "
        "`activevital bench images`)",
    )
    depth_every: int = Field(
        default=2,
        ge=1,
        le=120,
        description="[-] camera/depth goes out with every n-th frame only (1 = every frame; colour keeps "
        "the full rate): the vision service uses depth only with the frame its keypoint model takes "
        "(2.8 Hz for ViTPose-B on one CPU core) and lossless depth is most of the camera's bitrate; "
        "replay publishes what was recorded",
    )
    device: str = Field(
        default="0", description="[-] opencv: V4L2 index or video file; realsense: serial ('' = first)"
    )
    depth_dir: Path | None = Field(
        default=None, description="[-] opencv: folder of 16-bit PNG or .npy depth frames"
    )
    intrinsics: Path | None = Field(default=None, description="[-] opencv: CameraInfo JSON file")
    recording: Path | None = Field(default=None, description="[-] replay: MCAP recording")
    queue_frames: int = Field(
        default=2, ge=1, le=64, description="[-] frames buffered between capture and publish"
    )
    realsense: RealSenseSettings = Field(default_factory=RealSenseSettings)


def main(settings: CameraSettings) -> int:
    """Run the camera publisher until SIGINT/SIGTERM."""

    def body(ctx: ServiceContext) -> None:
        info_pub = ctx.publisher(Stream.CAMERA_INFO, CameraInfo)
        color_pub = ctx.publisher(Stream.CAMERA_COLOR, Image, drop_when_congested=True)
        depth_pub = ctx.publisher(Stream.CAMERA_DEPTH, Image, drop_when_congested=True)
        frames: DropOldestQueue = DropOldestQueue(settings.queue_frames)
        info_box: list[CameraInfo] = []
        published_info: CameraInfo | None = None
        seq = 0

        def publish(item: Capture, pubs: tuple = (color_pub, depth_pub)) -> None:
            nonlocal published_info, seq
            info = info_box[-1]
            # Again every `fps` frames (1 s), not only on change: a vision or controller process that
            # restarts (as systemd would) gets the intrinsics without the camera restarting too.
            if published_info is None or info != published_info or seq % max(1, round(settings.fps)) == 0:
                info_pub.put(
                    info.model_copy(
                        update={"header": Header(stamp_ns=item.stamp_ns, frame_id="camera_optical")}
                    )
                )
                published_info = info
            header = Header(stamp_ns=item.stamp_ns, frame_id="camera_optical", seq=seq)
            color_encoding, data = encode_color(item.color_bgr, settings.jpeg_quality)
            h, w = item.color_bgr.shape[:2]
            pubs[0].put(Image(header=header, encoding=color_encoding, width=w, height=h, data=data))
            # Depth is throttled by frame count, so that a depth frame always shares its colour frame's
            # stamp (the vision service pairs them by stamp).
            throttled = settings.driver != "replay" and seq % settings.depth_every != 0
            if item.depth_u16 is not None and not throttled:
                depth_encoding, data = encode_depth(item.depth_u16, settings.depth_codec)
                pubs[1].put(Image(header=header, encoding=depth_encoding, width=w, height=h, data=data))
            seq += 1
            ctx.count("published")
            ctx.counters["dropped"] = frames.dropped

        # Joined by run_service at stop, before the session closes.
        ctx.thread(lambda: _capture_loop(ctx, settings, frames, info_box, publish), "capture")
        while not ctx.stop.is_set():
            item = frames.get(timeout=0.1)
            if item is not None:
                publish(item)

    return run_service("camera", settings.bus, body)


def _capture_loop(
    ctx: ServiceContext, settings: CameraSettings, frames: DropOldestQueue, info_box: list, publish=None
) -> None:
    try:
        if settings.driver == "sim":
            _capture_sim(ctx, settings, frames, info_box, publish)
        else:
            _capture_device(ctx, settings, frames, info_box)
    except Exception as exc:  # a dead camera must be visible in status, and end the service
        ctx.last_error = f"capture: {exc}"
        ctx.state = "error"
        ctx.stop.set()


def _capture_sim(
    ctx: ServiceContext, settings: CameraSettings, frames: DropOldestQueue, info_box: list, publish=None
) -> None:
    from activevital.common.simclock import sensor_time_s, wait_for_clock, wall_time_ns
    from activevital.sim.camera import CameraSimulator
    from activevital.sim.geometry import Pose
    from activevital.sim.scenario import Scenario

    # Subscribed before the clock exists, so that no arm state is missed (lock-step counts them).
    ctx.subscribe(Stream.ARM_STATE, ArmState)
    clock = wait_for_clock(ctx)
    if clock is None:
        return
    scenario = Scenario.model_validate_json(clock.scenario_json)
    camera = CameraSimulator(scenario)
    info_box.append(camera.camera_info())
    start = scenario.arm.start_position_m
    pose = Pose(vec3(start), yaw_rad=np.radians(scenario.arm.start_yaw_deg))
    period = 1.0 / settings.fps
    if clock.lockstep_step_s is not None and publish is not None:
        _lockstep_sim(ctx, clock, camera, pose, period, publish)
        return
    k = max(0, int(np.ceil(sensor_time_s(clock) / period)))
    while not ctx.stop.is_set() and k * period <= clock.duration_s:
        t = k * period
        delay = (wall_time_ns(clock, t) - _now_ns()) / 1e9
        if delay > 0 and ctx.stop.wait(delay):
            return
        behind = int((sensor_time_s(clock) - t) / period)
        if behind >= 1:
            # A real camera delivers the present, not a backlog: skip the frames we had no time for.
            k += behind
            t = k * period
            ctx.count("frames_skipped", behind)
        states = ctx.poll(0.0)  # the arm where it last reported itself
        if states:
            s: ArmState = states[-1][2]  # type: ignore[assignment]
            pose = Pose(vec3(s.position_m), yaw_rad=s.yaw_rad, pitch_rad=s.pitch_rad)
        frame = camera.render(t, pose)
        frames.put(Capture(round(t * 1e9), frame.color_bgr, frame.depth))
        k += 1


def _lockstep_sim(ctx: ServiceContext, clock, camera, pose, period: float, publish) -> None:
    """Lock-step: in each released step, every frame of its sensor time, rendered at the arm pose
    stamped at or before it and published (blocking, never dropped) before the step is acknowledged."""
    from activevital.sim.geometry import Pose

    blocking = (ctx.publisher(Stream.CAMERA_COLOR, Image), ctx.publisher(Stream.CAMERA_DEPTH, Image))
    poses: list[tuple[int, Pose]] = [(-1, pose)]
    k = 0
    while not ctx.stop.is_set():  # after the last frame, still acknowledge every step
        step = ctx.lockstep.next_step(0.5)
        if step is None:
            continue
        for _, _, message in step.messages:
            s: ArmState = message  # type: ignore[assignment]
            poses.append(
                (s.header.stamp_ns, Pose(vec3(s.position_m), yaw_rad=s.yaw_rad, pitch_rad=s.pitch_rad))
            )
        while round(k * period * 1e9) <= step.end_ns and k * period <= clock.duration_s:
            stamp = round(k * period * 1e9)
            frame = camera.render(k * period, [p for t, p in poses if t <= stamp][-1])
            publish(Capture(stamp, frame.color_bgr, frame.depth), blocking)
            k += 1
        del poses[: max(0, len(poses) - 64)]


def _capture_device(
    ctx: ServiceContext, settings: CameraSettings, frames: DropOldestQueue, info_box: list
) -> None:
    device: Any
    if settings.driver == "realsense":
        from activevital.services.vision.cameras.realsense import RealSenseCamera

        device = RealSenseCamera(
            width=settings.width,
            height=settings.height,
            fps=settings.fps,
            serial=settings.device or None,
            options=settings.realsense,
        )
    elif settings.driver == "opencv":
        from activevital.services.vision.cameras.opencv import OpenCvCamera

        # A V4L2 index ("0", "2") or a video file path.
        source: int | str = int(settings.device) if settings.device.isdigit() else settings.device
        device = OpenCvCamera(
            source,
            depth_dir=settings.depth_dir,
            intrinsics=settings.intrinsics,
            width=settings.width,
            height=settings.height,
            fps=settings.fps,
        )
    else:
        _capture_replay(ctx, settings, frames, info_box)
        return
    # A video file is played at its frame rate, as the camera that recorded it delivered it.
    paced = settings.driver == "opencv" and not getattr(device, "is_device", True)
    with device:
        info_box.append(device.info())
        wall0: float | None = None
        stamp0 = 0
        while not ctx.stop.is_set():
            captured = device.read()
            if captured is None:
                break
            if paced:
                if wall0 is None:
                    wall0, stamp0 = time.monotonic(), captured.stamp_ns
                delay = wall0 + (captured.stamp_ns - stamp0) / 1e9 - time.monotonic()
                if delay > 0 and ctx.stop.wait(delay):
                    break
            frames.put(captured)


def _capture_replay(
    ctx: ServiceContext, settings: CameraSettings, frames: DropOldestQueue, info_box: list
) -> None:
    import time

    from activevital.common.errors import ConfigError
    from activevital.common.recording import read_recording
    from activevital.services.vision.imaging import decode_image

    if settings.recording is None:
        raise ConfigError("camera --driver replay needs --recording FILE.mcap")
    pending: dict[int, np.ndarray] = {}
    early_depth: dict[int, np.ndarray] = {}
    wall0: float | None = None
    log0 = 0
    for recorded in read_recording(
        settings.recording, ["**/camera/info", "**/camera/color", "**/camera/depth"]
    ):
        if ctx.stop.is_set():
            return
        if wall0 is None:
            wall0, log0 = time.monotonic(), recorded.log_time_ns
        delay = wall0 + (recorded.log_time_ns - log0) / 1e9 - time.monotonic()
        if delay > 0 and ctx.stop.wait(delay):
            return
        message = recorded.decode()
        if isinstance(message, CameraInfo):
            info_box.append(message)
        elif isinstance(message, Image) and info_box:
            pixels = decode_image(message)
            stamp = message.header.stamp_ns
            if recorded.key.endswith("camera/color"):
                # A colour frame recorded without depth (depth_every > 1, or a colour-only camera) goes
                # out alone once the next colour frame shows that no depth follows it.
                for older in [s for s in pending if s < stamp]:
                    frames.put(Capture(older, pending.pop(older), None))
                if stamp in early_depth:
                    frames.put(Capture(stamp, pixels, early_depth.pop(stamp)))
                else:
                    pending[stamp] = pixels
            elif stamp in pending:
                frames.put(Capture(stamp, pending.pop(stamp), pixels))
            else:
                # Depth logged before its colour frame (a recorder's subscriptions deliver the two keys
                # on different threads): held until the colour frame comes, a few at most.
                early_depth[stamp] = pixels
                for oldest in sorted(early_depth)[:-4]:
                    del early_depth[oldest]
    for stamp in sorted(pending):  # the file's last colour frames had no depth
        frames.put(Capture(stamp, pending.pop(stamp), None))


def _now_ns() -> int:
    import time

    return time.time_ns()
