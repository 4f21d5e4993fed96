"""A colour camera through OpenCV: a V4L2 device or a video file, with depth from a folder of frames.

Depth, when given, is a folder of 16-bit PNG or ``.npy`` (uint16, H x W) frames registered to the colour
image, taken in name order, one per colour frame. Intrinsics come from a ``CameraInfo`` JSON file or,
without one, from the image size and a horizontal field of view [A: 69 deg, a RealSense D4xx colour
camera; square pixels, principal point at the image centre].

Stamps: a video file gets ``start_ns + index / fps`` (the file's nominal rate), so replaying a file gives
the same stamps every run; a live device gets the host's ``time.time_ns()`` when the frame is read,
the closest OpenCV's V4L2 backend comes to a sensor time.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import cv2
import numpy as np
from pydantic import ValidationError

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import CameraInfo, Header
from activevital.services.vision.imaging import CameraCapture

DEFAULT_HFOV_DEG = 69.0


def default_camera_info(width: int, height: int, hfov_deg: float = DEFAULT_HFOV_DEG) -> CameraInfo:
    """Pinhole intrinsics from the image size and a horizontal field of view.

    ``fx = fy = (W / 2) / tan(hfov / 2)``, principal point at the centre pixel ``((W-1)/2, (H-1)/2)`` [A].
    """
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    if not 0.0 < hfov_deg < 180.0:
        raise ValueError(f"hfov_deg must lie in (0, 180), got {hfov_deg}")
    focal = 0.5 * width / math.tan(math.radians(hfov_deg) / 2.0)
    return CameraInfo(
        header=Header(stamp_ns=0, frame_id="camera_optical"),
        width=width,
        height=height,
        fx=focal,
        fy=focal,
        cx=(width - 1) / 2.0,
        cy=(height - 1) / 2.0,
    )


def load_camera_info(path: str | Path) -> CameraInfo:
    """A ``CameraInfo`` from a JSON file; the ``header`` may be left out."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigError(f"cannot read camera intrinsics {path}: {exc}") from exc
    if not isinstance(data, dict):
        raise ConfigError(f"camera intrinsics {path} must hold a JSON object")
    data.setdefault("header", {"stamp_ns": 0, "frame_id": "camera_optical"})
    try:
        return CameraInfo.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"camera intrinsics {path} are not a valid CameraInfo: {exc}") from exc


def depth_frame_paths(depth_dir: str | Path) -> list[Path]:
    """The depth frames of a folder (``*.png`` and ``*.npy``), sorted by name."""
    folder = Path(depth_dir)
    if not folder.is_dir():
        raise ConfigError(f"depth folder {folder} does not exist")
    paths = sorted(p for p in folder.iterdir() if p.suffix.lower() in (".png", ".npy"))
    if not paths:
        raise ConfigError(f"depth folder {folder} holds no .png or .npy frames")
    return paths


def read_depth_frame(path: Path) -> np.ndarray:
    """One uint16 (H, W) depth frame from a 16-bit PNG or a ``.npy`` file."""
    if path.suffix.lower() == ".npy":
        try:
            depth = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise DriverError(f"cannot read depth frame {path}: {exc}") from exc
    else:
        depth = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        if depth is None:
            raise DriverError(f"cannot read depth frame {path}")
    if depth.dtype != np.uint16 or depth.ndim != 2:
        raise DriverError(f"depth frame {path} must be uint16 (H, W), got {depth.dtype.name} {depth.shape}")
    return depth


class OpenCvCamera:
    """A V4L2 device or video file as a camera, optionally with depth frames from a folder.

    Parameters
    ----------
    source : int or str
        V4L2 device index (an int, or a string of digits such as ``"0"``), or a video file path.
    depth_dir : path or None
        folder of depth frames registered to the colour frames.
    intrinsics : path or None
        ``CameraInfo`` JSON; without it, :func:`default_camera_info` from the first frame's size.
    width, height : int or None
        [px] requested device resolution (ignored for files).
    fps : float or None
        [Hz] requested device frame rate; for files, overrides the file's rate in the stamps.
    hfov_deg : float
        [deg] horizontal field of view for the default intrinsics.
    start_ns : int
        [ns] stamp of a file's first frame.
    """

    def __init__(
        self,
        source: int | str,
        depth_dir: str | Path | None = None,
        intrinsics: str | Path | None = None,
        width: int | None = None,
        height: int | None = None,
        fps: float | None = None,
        hfov_deg: float = DEFAULT_HFOV_DEG,
        start_ns: int = 0,
    ) -> None:
        if isinstance(source, str) and source.strip().isdigit():
            source = int(source)
        self.source = source
        self.is_device = isinstance(source, int)
        self.depth_paths = depth_frame_paths(depth_dir) if depth_dir is not None else None
        self._info_file = load_camera_info(intrinsics) if intrinsics is not None else None
        self.width, self.height, self.fps = width, height, fps
        self.hfov_deg = hfov_deg
        self.start_ns = start_ns
        self._capture: cv2.VideoCapture | None = None
        self._info: CameraInfo | None = None
        self._first: np.ndarray | None = None
        self._index = 0
        self._file_fps = 0.0

    def open(self) -> None:
        """Open the device or file and read the first frame to learn the image size."""
        if self._capture is not None:
            return
        if not self.is_device and not Path(str(self.source)).is_file():
            raise DriverError(f"video file {self.source} does not exist")
        capture = cv2.VideoCapture(self.source)
        if not capture.isOpened():
            raise DriverError(
                f"OpenCV cannot open {'device' if self.is_device else 'video file'} {self.source}"
            )
        if self.is_device:
            if self.width:
                capture.set(cv2.CAP_PROP_FRAME_WIDTH, self.width)
            if self.height:
                capture.set(cv2.CAP_PROP_FRAME_HEIGHT, self.height)
            if self.fps:
                capture.set(cv2.CAP_PROP_FPS, self.fps)
        self._file_fps = float(capture.get(cv2.CAP_PROP_FPS) or 0.0)
        ok, frame = capture.read()
        if not ok or frame is None:
            capture.release()
            raise DriverError(f"{self.source} delivers no frame")
        self._capture = capture
        self._first = frame
        self._index = 0
        height, width = frame.shape[:2]
        info = self._info_file or default_camera_info(width, height, self.hfov_deg)
        if (info.width, info.height) != (width, height):
            self.close()
            raise ConfigError(
                f"intrinsics are for {info.width}x{info.height} px but {self.source} delivers {width}x{height}"
            )
        self._info = info

    def info(self) -> CameraInfo:
        """Intrinsics of the colour frames (depth is registered to them)."""
        if self._info is None:
            raise DriverError("camera is not open")
        return self._info

    def _stamp_ns(self, index: int) -> int:
        if self.is_device:
            return time.time_ns()
        rate = self.fps or self._file_fps
        if not rate > 0:
            raise DriverError(f"video file {self.source} states no frame rate; pass fps")
        return self.start_ns + round(index * 1e9 / rate)

    def read(self) -> CameraCapture | None:
        """The next capture; None at the end of a video file or of the depth frames."""
        if self._capture is None:
            raise DriverError("camera is not open")
        if self._first is not None:
            frame, self._first = self._first, None
        else:
            ok, frame = self._capture.read()
            if not ok or frame is None:
                if self.is_device:
                    raise DriverError(f"device {self.source} stopped delivering frames")
                return None
        index = self._index
        depth = None
        if self.depth_paths is not None:
            if index >= len(self.depth_paths):
                return None
            depth = read_depth_frame(self.depth_paths[index])
            if depth.shape != frame.shape[:2]:
                raise DriverError(
                    f"depth frame {self.depth_paths[index].name} is {depth.shape[1]}x{depth.shape[0]} px, "
                    f"colour is {frame.shape[1]}x{frame.shape[0]}: depth must be registered to colour"
                )
        self._index += 1
        if frame.ndim == 2:
            frame = cv2.cvtColor(frame, cv2.COLOR_GRAY2BGR)
        return CameraCapture(stamp_ns=self._stamp_ns(index), color_bgr=frame, depth_u16=depth)

    def close(self) -> None:
        """Release the device or file; safe to call twice."""
        if self._capture is not None:
            self._capture.release()
            self._capture = None

    def __enter__(self) -> OpenCvCamera:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()
