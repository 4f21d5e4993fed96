"""The person box that top-down ViTPose needs: the whole frame, or OpenCV's HOG people detector.

The paper's subject sits alone in front of the robot, so the whole frame is the default box [A];
ViTPose pads the box to its aspect ratio and finds the keypoints inside it. The HOG detector
(Dalal-Triggs, OpenCV's built-in people SVM) helps when the subject fills only part of a wide view.

Boxes are ``(u0, v0, u1, v1)`` in OpenCV pixel coordinates (origin at the top-left pixel centre), so the
whole frame is ``(-0.5, -0.5, W - 0.5, H - 0.5)``: the outer edges of the border pixels.
"""

from __future__ import annotations

from typing import Literal

import cv2
import numpy as np

from activevital.common.errors import DriverError

Box = tuple[float, float, float, float]


def full_frame_box(width: int, height: int) -> Box:
    """[px] the box whose edges are the image's outer pixel edges."""
    if width <= 0 or height <= 0:
        raise ValueError(f"image size must be positive, got {width}x{height}")
    return (-0.5, -0.5, width - 0.5, height - 0.5)


def _hog_detector():
    if not hasattr(cv2, "HOGDescriptor"):
        # OpenCV 5 moved HOG out of the main modules; 4.x wheels still ship it.
        raise DriverError(
            f"OpenCV {cv2.__version__} has no HOGDescriptor; install opencv-python-headless<5 "
            "for the 'hog' person detector, or use method='full'"
        )
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())
    return hog


def person_box(bgr: np.ndarray, method: Literal["full", "hog"] = "full", min_weight: float = 0.3) -> Box:
    """The box of the one person to estimate keypoints for.

    Parameters
    ----------
    bgr : ndarray, shape (H, W, 3), uint8
        colour image.
    method : {"full", "hog"}
        ``full``: the whole frame. ``hog``: the highest-scoring HOG detection, falling back to the whole
        frame when nothing scores at least ``min_weight``.
    min_weight : float
        [-] smallest HOG SVM score accepted [A].

    Returns
    -------
    tuple of 4 floats
        [px] (u0, v0, u1, v1).
    """
    if not isinstance(bgr, np.ndarray) or bgr.ndim != 3 or bgr.shape[2] != 3 or bgr.dtype != np.uint8:
        raise ValueError(f"expected a BGR uint8 image (H, W, 3), got {getattr(bgr, 'shape', None)}")
    height, width = bgr.shape[:2]
    if method == "full":
        return full_frame_box(width, height)
    if method != "hog":
        raise ValueError(f"unknown person-box method {method!r}; expected 'full' or 'hog'")
    hog = _hog_detector()
    # The people SVM was trained on 64x128 windows: upscale small frames so a seated person fits.
    scale = max(1.0, 160.0 / min(height, width))
    image = cv2.resize(bgr, None, fx=scale, fy=scale) if scale > 1.0 else bgr
    rects, weights = hog.detectMultiScale(image, winStride=(8, 8), padding=(8, 8), scale=1.05)
    if len(rects) == 0:
        return full_frame_box(width, height)
    weights = np.asarray(weights, dtype=np.float64).reshape(-1)
    best = int(np.argmax(weights))
    if weights[best] < min_weight:
        return full_frame_box(width, height)
    x, y, w, h = (float(c) / scale for c in rects[best])
    u0, v0 = max(x - 0.5, -0.5), max(y - 0.5, -0.5)
    u1, v1 = min(x + w - 0.5, width - 0.5), min(y + h - 0.5, height - 0.5)
    return (u0, v0, u1, v1)
