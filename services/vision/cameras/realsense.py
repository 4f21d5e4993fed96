"""An Intel RealSense D4xx camera through pyrealsense2: colour plus depth aligned to colour.

pyrealsense2 is optional (``pip install 'activevital[realsense]'``) and imported in :meth:`open`.
Intrinsics come from the colour stream and the depth scale from the depth sensor, so the published
``CameraInfo`` describes the very images sent. Depth is aligned to colour by librealsense
(``rs.align``), which makes every colour pixel's depth a z-depth in depth units (0 = no return).

Stamps: the colour frame's timestamp in milliseconds, as the device reports it, times 1e6. In the
``global_time`` domain (the default of current D4xx firmware) it is the hardware clock mapped onto the
host's clock, so it compares with other sensors' stamps; ``timestamp_domain`` says which domain the
last frame used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from activevital.common.errors import DriverError
from activevital.common.messages import CameraInfo, Header
from activevital.services.vision.imaging import CameraCapture

_INSTALL_HINT = "pip install 'activevital[realsense]' (pyrealsense2)"


def _import_realsense() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise DriverError(f"the realsense camera needs pyrealsense2: {_INSTALL_HINT}") from exc
    return rs


def timestamp_ms_to_ns(timestamp_ms: float) -> int:
    """[ns] integer stamp of a librealsense frame timestamp in [ms]."""
    if not timestamp_ms >= 0:
        raise DriverError(f"RealSense frame timestamp {timestamp_ms} ms is negative or not a number")
    return round(timestamp_ms * 1e6)


class RealSenseCamera:
    """A RealSense colour + depth stream pair, depth aligned to colour.

    Parameters
    ----------
    width, height : int
        [px] colour (and depth) resolution; the pair must be a mode the device offers.
    fps : float
        [Hz] frame rate; librealsense takes whole numbers (6, 15, 30, 60, 90).
    serial : str or None
        device serial number; None takes the first device found.
    timeout_s : float
        [s] longest wait for a frame before :meth:`read` raises.
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        fps: float = 30.0,
        serial: str | None = None,
        timeout_s: float = 2.0,
    ) -> None:
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if fps <= 0 or round(fps) != fps:
            raise ValueError(f"librealsense needs a whole positive frame rate, got {fps}")
        self.width, self.height, self.fps = width, height, int(fps)
        self.serial = serial
        self.timeout_s = timeout_s
        self.timestamp_domain = ""
        self._rs: Any = None
        self._pipeline: Any = None
        self._align: Any = None
        self._info: CameraInfo | None = None

    def open(self) -> None:
        """Start both streams and read intrinsics and depth scale from the device."""
        if self._pipeline is not None:
            return
        rs = _import_realsense()
        config = rs.config()
        if self.serial:
            config.enable_device(self.serial)
        config.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8, self.fps)
        config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            device = f"RealSense {self.serial}" if self.serial else "a RealSense camera"
            raise DriverError(
                f"cannot start {device} at {self.width}x{self.height} px, {self.fps} Hz: {exc}"
            ) from exc
        try:
            depth_scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
            intrinsics = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
            self._info = CameraInfo(
                header=Header(stamp_ns=0, frame_id="camera_optical"),
                width=int(intrinsics.width),
                height=int(intrinsics.height),
                fx=float(intrinsics.fx),
                fy=float(intrinsics.fy),
                cx=float(intrinsics.ppx),
                cy=float(intrinsics.ppy),
                depth_scale_m=depth_scale,
                distortion=[float(c) for c in intrinsics.coeffs],
            )
        except RuntimeError as exc:
            pipeline.stop()
            raise DriverError(f"cannot read RealSense intrinsics: {exc}") from exc
        self._rs = rs
        self._pipeline = pipeline
        self._align = rs.align(rs.stream.color)

    def info(self) -> CameraInfo:
        """Intrinsics of the colour stream and the depth scale of the depth sensor."""
        if self._info is None:
            raise DriverError("camera is not open")
        return self._info

    def read(self) -> CameraCapture:
        """The next colour frame with its aligned depth."""
        if self._pipeline is None:
            raise DriverError("camera is not open")
        try:
            frames = self._pipeline.wait_for_frames(round(self.timeout_s * 1000))
            aligned = self._align.process(frames)
        except RuntimeError as exc:
            raise DriverError(f"RealSense delivered no frame within {self.timeout_s} s: {exc}") from exc
        color = aligned.get_color_frame()
        depth = aligned.get_depth_frame()
        if not color or not depth:
            raise DriverError("RealSense frame set lacks colour or depth")
        self.timestamp_domain = str(color.get_frame_timestamp_domain())
        # Copies: librealsense reuses the frame buffers once the frame objects are released.
        color_bgr = np.array(color.get_data(), dtype=np.uint8, copy=True)
        depth_u16 = np.array(depth.get_data(), dtype=np.uint16, copy=True)
        info = self.info()
        if color_bgr.shape != (info.height, info.width, 3) or depth_u16.shape != (info.height, info.width):
            raise DriverError(
                f"RealSense frames {color_bgr.shape} / {depth_u16.shape} disagree with the intrinsics "
                f"{info.width}x{info.height}"
            )
        return CameraCapture(
            stamp_ns=timestamp_ms_to_ns(float(color.get_timestamp())),
            color_bgr=color_bgr,
            depth_u16=depth_u16,
        )

    def close(self) -> None:
        """Stop the streams; safe to call twice."""
        if self._pipeline is not None:
            pipeline, self._pipeline = self._pipeline, None
            pipeline.stop()

    def __enter__(self) -> RealSenseCamera:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
