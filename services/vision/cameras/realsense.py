"""An Intel RealSense D4xx camera through pyrealsense2: colour plus depth aligned to colour.

pyrealsense2 is optional (``pip install 'activevital[realsense]'``) and imported in :meth:`open`.
Intrinsics come from the colour stream and the depth scale from the depth sensor, so the published
``CameraInfo`` describes the very images sent. Depth is aligned to colour by librealsense
(``rs.align``), which makes every colour pixel's depth a z-depth in depth units (0 = no return).

Beyond alignment (:class:`RealSenseSettings`):

- post-processing filters on the aligned depth, in librealsense's recommended order: to disparity,
  ``spatial`` (edge-preserving smoothing), ``temporal`` (smoothing over frames), back to depth, then
  ``hole_filling`` [S: librealsense "Depth Post-Processing for Intel RealSense D400" white paper];
- a D4xx visual preset (``high_accuracy``, ``high_density``, ...) or an advanced-mode JSON file as the
  RealSense Viewer exports it, applied to a live camera;
- playback of a recording instead of a live camera: a ``.bag`` (rosbag, librealsense before 2.56 and
  the RealSense Viewer) or ``.db3`` (rosbag2, what librealsense 2.56 and later record) through the same
  pipeline, alignment and filters, ending (or looping) at the end of the file.

Stamps: the colour frame's timestamp in milliseconds, as the device reports it, times 1e6. In the
``global_time`` domain (the default of current D4xx firmware) it is the hardware clock mapped onto the
host's clock, so it compares with other sensors' stamps; ``timestamp_domain`` says which domain the
last frame used.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import CameraInfo, Header
from activevital.services.vision.imaging import CameraCapture

_INSTALL_HINT = "pip install 'activevital[realsense]' (pyrealsense2)"


def _import_realsense() -> Any:
    try:
        import pyrealsense2 as rs
    except ImportError as exc:
        raise DriverError(f"the realsense camera needs pyrealsense2: {_INSTALL_HINT}") from exc
    return rs


Filter = Literal["spatial", "temporal", "hole_filling"]
Preset = Literal["none", "default", "hand", "high_accuracy", "high_density", "medium_density"]
HOLE_FILLING_MODES = {"fill_from_left": 0, "farthest_from_around": 1, "nearest_from_around": 2}
RECORDING_SUFFIXES = (".bag", ".db3")
# A live camera whose colour and depth never meet is misconfigured: two seconds of unpaired sets at 30 Hz.
UNPAIRED_LIMIT = 60


class RealSenseSettings(BaseModel):
    """Depth post-processing, presets and playback of the RealSense driver."""

    model_config = ConfigDict(extra="forbid")

    filters: list[Filter] = Field(
        default_factory=list, description="[-] depth filters: spatial, temporal, hole_filling (any subset)"
    )
    hole_filling_mode: Literal["fill_from_left", "farthest_from_around", "nearest_from_around"] = Field(
        default="farthest_from_around", description="[enum] which neighbour fills a hole"
    )
    preset: Preset = Field(default="none", description="[enum] D4xx visual preset of a live camera")
    settings_json: Path | None = Field(
        default=None, description="[-] advanced-mode JSON of a live camera (RealSense Viewer export)"
    )
    playback: Path | None = Field(
        default=None, description="[-] a .bag or .db3 recording played instead of a live camera"
    )
    loop: bool = Field(default=False, description="[-] playback: start over at the end of the recording")
    real_time: bool = Field(
        default=True, description="[-] playback: at the recorded rate (off: as fast as it is read)"
    )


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
    options : RealSenseSettings or None
        filters, preset or JSON settings, playback; None means none of them.

    Raises
    ------
    ConfigError
        a playback or JSON file that does not exist or is not what it should be, or a preset or JSON
        settings asked of a recording.
    """

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        fps: float = 30.0,
        serial: str | None = None,
        timeout_s: float = 2.0,
        options: RealSenseSettings | None = None,
    ) -> None:
        if width <= 0 or height <= 0:
            raise ValueError(f"image size must be positive, got {width}x{height}")
        if fps <= 0 or round(fps) != fps:
            raise ValueError(f"librealsense needs a whole positive frame rate, got {fps}")
        self.width, self.height, self.fps = width, height, int(fps)
        self.serial = serial
        self.timeout_s = timeout_s
        self.options = options or RealSenseSettings()
        self.timestamp_domain = ""
        self._rs: Any = None
        self._pipeline: Any = None
        self._align: Any = None
        self._filters: list[Any] = []
        self._info: CameraInfo | None = None
        self._last_color_stamp: float | None = None
        self._unpaired = 0
        self._pair_tolerance_ms = 0.0
        self._json_text = self._check_files()

    def _check_files(self) -> str | None:
        o = self.options
        if o.playback is not None:
            path = Path(o.playback)
            if path.suffix.lower() not in RECORDING_SUFFIXES:
                raise ConfigError(f"{path}: a RealSense recording ends in .bag or .db3")
            if not path.is_file():
                raise ConfigError(f"{path}: RealSense recording not found")
            if o.preset != "none" or o.settings_json is not None:
                raise ConfigError(
                    f"{path}: a preset or JSON settings apply to a live camera, not a recording"
                )
        if o.settings_json is None:
            return None
        path = Path(o.settings_json)
        if not path.is_file():
            raise ConfigError(f"{path}: RealSense settings file not found")
        try:
            text = path.read_text()
            if not isinstance(json.loads(text), dict):
                raise ValueError("not a JSON object")
        except (OSError, UnicodeDecodeError, ValueError) as exc:
            raise ConfigError(f"{path}: not a RealSense advanced-mode JSON file: {exc}") from None
        return text

    @property
    def is_playback(self) -> bool:
        """True when frames come from a recording."""
        return self.options.playback is not None

    def open(self) -> None:
        """Start both streams and read intrinsics and depth scale from the device."""
        if self._pipeline is not None:
            return
        rs = _import_realsense()
        config = rs.config()
        o = self.options
        if o.playback is not None:
            # Every stream of the recording plays; resolution and rate are the recorded ones.
            config.enable_device_from_file(str(o.playback), repeat_playback=o.loop)
        else:
            if self.serial:
                config.enable_device(self.serial)
            config.enable_stream(rs.stream.color, self.width, self.height, rs.format.bgr8, self.fps)
            config.enable_stream(rs.stream.depth, self.width, self.height, rs.format.z16, self.fps)
        pipeline = rs.pipeline()
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            if o.playback is not None:
                raise DriverError(f"{o.playback}: cannot play this RealSense recording: {exc}") from exc
            device = f"RealSense {self.serial}" if self.serial else "a RealSense camera"
            raise DriverError(
                f"cannot start {device} at {self.width}x{self.height} px, {self.fps} Hz: {exc}"
            ) from exc
        try:
            device = profile.get_device()
            if o.playback is not None:
                device.as_playback().set_real_time(o.real_time)
            depth_sensor = device.first_depth_sensor()
            self._apply_settings(rs, device, depth_sensor)
            depth_scale = float(depth_sensor.get_depth_scale())
            color_profile = profile.get_stream(rs.stream.color).as_video_stream_profile()
            intrinsics = color_profile.get_intrinsics()
            # librealsense's syncer calls two frames one moment when their timestamps differ by less
            # than half the slower stream's period; the driver holds its pairs to the same rule.
            self._pair_tolerance_ms = 500.0 / float(color_profile.fps())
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
        except (RuntimeError, DriverError) as exc:
            pipeline.stop()
            if isinstance(exc, DriverError):
                raise
            raise DriverError(f"cannot read RealSense intrinsics: {exc}") from exc
        self._rs = rs
        self._pipeline = pipeline
        self._align = rs.align(rs.stream.color)
        self._filters = self._make_filters(rs)
        self._last_color_stamp = None
        self._unpaired = 0

    def _apply_settings(self, rs: Any, device: Any, depth_sensor: Any) -> None:
        o = self.options
        if o.preset != "none":
            if not depth_sensor.supports(rs.option.visual_preset):
                raise DriverError(f"this RealSense has no visual presets (asked for {o.preset!r})")
            depth_sensor.set_option(rs.option.visual_preset, float(getattr(rs.rs400_visual_preset, o.preset)))
        if self._json_text is not None:
            advanced = rs.rs400_advanced_mode(device)
            if not advanced.is_enabled():
                raise DriverError(
                    f"{o.settings_json}: the camera's advanced mode is off; enable it once "
                    "(RealSense Viewer, or rs400_advanced_mode.toggle_advanced_mode) and restart"
                )
            try:
                advanced.load_json(self._json_text)
            except RuntimeError as exc:
                raise DriverError(f"{o.settings_json}: the camera refused these settings: {exc}") from exc

    def _make_filters(self, rs: Any) -> list[Any]:
        chosen = set(self.options.filters)
        chain: list[Any] = []
        if chosen & {"spatial", "temporal"}:
            # Spatial and temporal filtering work best on disparity (1/depth) [S: the white paper].
            chain.append(rs.disparity_transform(True))
            if "spatial" in chosen:
                chain.append(rs.spatial_filter())
            if "temporal" in chosen:
                chain.append(rs.temporal_filter())
            chain.append(rs.disparity_transform(False))
        if "hole_filling" in chosen:
            hole = rs.hole_filling_filter()
            hole.set_option(rs.option.holes_fill, float(HOLE_FILLING_MODES[self.options.hole_filling_mode]))
            chain.append(hole)
        return chain

    def info(self) -> CameraInfo:
        """Intrinsics of the colour stream and the depth scale of the depth sensor."""
        if self._info is None:
            raise DriverError("camera is not open")
        return self._info

    def read(self) -> CameraCapture | None:
        """The next colour frame with its aligned (and filtered) depth; None at the end of a recording."""
        if self._pipeline is None:
            raise DriverError("camera is not open")
        while True:
            if self.is_playback:
                ok, frames = self._pipeline.try_wait_for_frames(round(self.timeout_s * 1000))
                if not ok:
                    return None  # the recording ended (a loop never ends)
            else:
                try:
                    frames = self._pipeline.wait_for_frames(round(self.timeout_s * 1000))
                except RuntimeError as exc:
                    raise DriverError(
                        f"RealSense delivered no frame within {self.timeout_s} s: {exc}"
                    ) from exc
            aligned = self._align.process(frames)
            color = aligned.get_color_frame()
            depth = aligned.get_depth_frame()
            if not color or not depth:
                if self.is_playback:
                    continue  # a recording may start with one stream before the other
                raise DriverError("RealSense frame set lacks colour or depth")
            stamp = float(color.get_timestamp())
            # The pipeline hands out a frame set whenever either stream has a new frame, filling the
            # other stream with its last frame: a colour frame already sent is not sent again, and
            # one beside the depth of another moment waits for its own (or is dropped).
            if stamp == self._last_color_stamp:
                continue
            if abs(float(depth.get_timestamp()) - stamp) >= self._pair_tolerance_ms:
                self._unpaired += 1
                if not self.is_playback and self._unpaired > UNPAIRED_LIMIT:
                    raise DriverError(
                        f"RealSense delivered {self._unpaired} frame sets in a row whose colour and depth "
                        f"are more than {self._pair_tolerance_ms:.1f} ms apart: the streams are not "
                        "synchronised (same rate for both, global time on, or inter-camera sync)"
                    )
                continue
            self._unpaired = 0
            self._last_color_stamp = stamp
            break
        for f in self._filters:
            depth = f.process(depth)
        self.timestamp_domain = str(color.get_frame_timestamp_domain())
        # Copies: librealsense reuses the frame buffers once the frame objects are released.
        color_bgr = np.array(color.get_data(), dtype=np.uint8, copy=True)
        if _is_rgb(self._rs, color):
            color_bgr = np.ascontiguousarray(color_bgr[..., ::-1])  # the Viewer records rgb8
        depth_u16 = np.array(depth.get_data(), dtype=np.uint16, copy=True)
        info = self.info()
        if color_bgr.shape != (info.height, info.width, 3) or depth_u16.shape != (info.height, info.width):
            raise DriverError(
                f"RealSense frames {color_bgr.shape} / {depth_u16.shape} disagree with the intrinsics "
                f"{info.width}x{info.height}"
            )
        return CameraCapture(stamp_ns=timestamp_ms_to_ns(stamp), color_bgr=color_bgr, depth_u16=depth_u16)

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


def _is_rgb(rs: Any, frame: Any) -> bool:
    profile = getattr(frame, "get_profile", None)
    return profile is not None and profile().format() == rs.format.rgb8
