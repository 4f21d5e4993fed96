"""The person box: the whole frame by default, OpenCV's HOG people detector on request."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from activevital.common.errors import DriverError
from activevital.services.vision import person


def test_full_frame_box_spans_the_outer_pixel_edges():
    bgr = np.zeros((240, 424, 3), dtype=np.uint8)
    assert person.person_box(bgr) == (-0.5, -0.5, 423.5, 239.5)
    u0, v0, u1, v1 = person.person_box(bgr, "full")
    # Its centre is the centre pixel of the image in OpenCV coordinates.
    assert ((u0 + u1) / 2, (v0 + v1) / 2) == ((424 - 1) / 2, (240 - 1) / 2)
    with pytest.raises(ValueError):
        person.person_box(bgr, "yolo")
    with pytest.raises(ValueError):
        person.person_box(bgr[..., 0])


@pytest.mark.skipif(hasattr(cv2, "HOGDescriptor"), reason="this OpenCV has HOG")
def test_hog_without_opencv_hog_is_a_driver_error():
    with pytest.raises(DriverError, match="HOGDescriptor"):
        person.person_box(np.zeros((240, 424, 3), dtype=np.uint8), "hog")


@pytest.mark.skipif(not hasattr(cv2, "HOGDescriptor"), reason="OpenCV 5 ships no HOGDescriptor")
def test_hog_on_an_empty_frame_falls_back_to_the_whole_frame():
    bgr = np.full((240, 424, 3), 128, dtype=np.uint8)
    assert person.person_box(bgr, "hog") == (-0.5, -0.5, 423.5, 239.5)
