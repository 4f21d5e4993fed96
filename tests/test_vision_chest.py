"""The chest anchor core against hand-derived pixels and a rendered tilted plane."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common.messages import CameraInfo, ChestAnchor, Header
from activevital.services.vision import chest

INFO = CameraInfo(header=Header(stamp_ns=0), width=640, height=480, fx=500.0, fy=500.0, cx=319.5, cy=239.5)


def torso_keypoints(ls, rs, lh, rh, score=0.9) -> tuple[np.ndarray, np.ndarray]:
    points = np.full((17, 2), 5.0, dtype=np.float32)
    points[chest.LEFT_SHOULDER], points[chest.RIGHT_SHOULDER] = ls, rs
    points[chest.LEFT_HIP], points[chest.RIGHT_HIP] = lh, rh
    return points, np.full(17, score, dtype=np.float32)


def project(point: np.ndarray, info: CameraInfo = INFO) -> np.ndarray:
    return np.array([info.fx * point[0] / point[2] + info.cx, info.fy * point[1] / point[2] + info.cy])


def render_plane(normal: np.ndarray, point: np.ndarray, info: CameraInfo = INFO) -> np.ndarray:
    """uint16 mm depth of the plane through ``point`` with ``normal`` (ray-plane intersection per pixel)."""
    uu, vv = np.meshgrid(np.arange(info.width), np.arange(info.height))
    rays_dot = normal[0] * (uu - info.cx) / info.fx + normal[1] * (vv - info.cy) / info.fy + normal[2]
    z = (normal @ point) / rays_dot
    return np.round(z / info.depth_scale_m).astype(np.uint16)


def test_paper_y_flips_rows_and_is_its_own_inverse():
    assert chest.to_paper_y(0, 480) == 479.0
    assert chest.to_paper_y(479, 480) == 0.0
    assert chest.to_paper_y(100.25, 480) == pytest.approx(378.75)
    assert chest.from_paper_y(chest.to_paper_y(123.5, 480), 480) == pytest.approx(123.5)
    with pytest.raises(ValueError):
        chest.to_paper_y(0, 0)


def test_anchor_pixel_follows_the_paper_equations():
    # Facing the camera: the subject's left shoulder is on the image's right.
    points, scores = torso_keypoints(ls=(400, 100), rs=(240, 100), lh=(380, 300), rh=(260, 300))
    anchor = chest.anchor_pixel(points, scores)
    # x_sc = 320, W = 160, x_ref = 320 + 0.1 * 160; v_ref = 0.75 * 100 + 0.25 * 300.
    assert anchor.u == pytest.approx(336.0)
    assert anchor.v == pytest.approx(150.0)
    assert anchor.shoulder_width_px == pytest.approx(160.0)
    assert anchor.flags == ()
    # The same row from the paper's y-up equations: y_ref = 0.75 * 379 + 0.25 * 179 = 329 -> v = 150.
    y_ref = 0.75 * chest.to_paper_y(100, 480) + 0.25 * chest.to_paper_y(300, 480)
    assert chest.from_paper_y(y_ref, 480) == pytest.approx(anchor.v)


def test_anchor_pixel_flags_back_view_low_score_and_missing_keypoints():
    points, scores = torso_keypoints(ls=(240, 100), rs=(400, 100), lh=(260, 300), rh=(380, 300))
    back = chest.anchor_pixel(points, scores)
    assert back.flags == (chest.FLAG_BACK_VIEW,)
    assert back.u == pytest.approx(336.0)  # +beta W still goes image-right: toward the subject's right

    scores[chest.RIGHT_HIP] = 0.1
    assert chest.FLAG_LOW_SCORE in chest.anchor_pixel(points, scores).flags

    points[chest.LEFT_SHOULDER] = np.nan
    missing = chest.anchor_pixel(points, scores)
    assert missing.flags == (chest.FLAG_KEYPOINT_MISSING,)
    assert missing.u is None and missing.v is None

    with pytest.raises(ValueError):
        chest.anchor_pixel(points[:13], scores)
    with pytest.raises(ValueError):
        chest.anchor_pixel(*torso_keypoints((1, 1), (0, 1), (1, 2), (0, 2)), alpha=1.0)


def test_median_depth_ignores_invalid_pixels_and_clips_at_the_border():
    depth = np.full((480, 640), 1000, dtype=np.uint16)
    depth[100:106, 200:211] = 0  # the top half of the 11x11 window around (205, 105): no return
    depth[110, 200:203] = 9000  # three outliers
    assert chest.median_depth(depth, 205.2, 104.7, 0.001) == pytest.approx(1.0)
    # Float depth with NaN holes behaves the same.
    as_float = depth.astype(np.float32)
    as_float[as_float == 0] = np.nan
    assert chest.median_depth(as_float, 205, 105, 0.001) == pytest.approx(1.0)
    # At a corner the window is clipped to 6x6 pixels.
    depth[:6, :6] = np.arange(36).reshape(6, 6) + 100
    assert chest.median_depth(depth, 0, 0, 0.001) == pytest.approx(0.1175)


def test_median_depth_gives_none_without_enough_valid_pixels():
    depth = np.zeros((480, 640), dtype=np.uint16)
    assert chest.median_depth(depth, 320, 240, 0.001) is None
    depth[240, 320] = 1000  # one pixel of 121 is below a quarter
    assert chest.median_depth(depth, 320, 240, 0.001) is None
    assert chest.median_depth(np.full((480, 640), 1000, np.uint16), 700, 240, 0.001) is None
    with pytest.raises(ValueError):
        chest.median_depth(depth, 320, 240, 0.001, size=10)


def test_back_project_is_the_pinhole_inverse():
    point = chest.back_project(419.5, 139.5, 2.0, INFO)
    np.testing.assert_allclose(point, [0.4, -0.4, 2.0])
    np.testing.assert_allclose(project(point), [419.5, 139.5])


def tilted_normal(yaw_deg: float, pitch_deg: float) -> np.ndarray:
    """A surface normal toward the camera, turned by yaw about the optical y axis and pitch about x."""
    yaw, pitch = math.radians(yaw_deg), math.radians(pitch_deg)
    normal = np.array([math.sin(yaw) * math.cos(pitch), math.sin(pitch), -math.cos(yaw) * math.cos(pitch)])
    return normal / np.linalg.norm(normal)


def plane_torso(normal: np.ndarray, centre: np.ndarray) -> dict[int, np.ndarray]:
    """3-D torso keypoints on the plane: shoulders 0.36 m apart, hips 0.5 m below."""
    image_right = np.cross(normal, [0.0, 1.0, 0.0])
    image_right /= np.linalg.norm(image_right)
    down = np.cross(image_right, normal)  # in the plane, pointing roughly +y (down in the image)
    # Facing the camera, the subject's left is on the image's right.
    return {
        chest.LEFT_SHOULDER: centre + 0.18 * image_right,
        chest.RIGHT_SHOULDER: centre - 0.18 * image_right,
        chest.LEFT_HIP: centre + 0.15 * image_right + 0.5 * down,
        chest.RIGHT_HIP: centre - 0.15 * image_right + 0.5 * down,
    }


def test_chest_normal_of_a_tilted_plane_with_background_outliers():
    normal = tilted_normal(25.0, -10.0)
    centre = np.array([0.05, -0.15, 1.0])
    depth = render_plane(normal, centre)
    torso3d = plane_torso(normal, centre)
    points = np.full((17, 2), np.nan)
    for k, p in torso3d.items():
        points[k] = project(p)
    # A fifth of the torso pixels see the chair 0.4 m behind, and some have no return at all.
    rng = np.random.default_rng(3)
    behind = rng.random(depth.shape) < 0.2
    depth[behind] = depth[behind] + 400
    depth[rng.random(depth.shape) < 0.05] = 0
    estimate = chest.chest_normal(depth, points, INFO)
    assert estimate is not None
    assert np.linalg.norm(estimate) == pytest.approx(1.0)
    assert math.degrees(math.acos(min(1.0, estimate @ normal))) < 1.0


def test_chest_normal_is_none_without_depth_in_the_torso():
    points, _ = torso_keypoints(ls=(400, 100), rs=(240, 100), lh=(380, 300), rh=(260, 300))
    assert chest.chest_normal(np.zeros((480, 640), np.uint16), points, INFO) is None


def test_chest_anchor_on_a_plane_hits_the_ray_plane_intersection():
    normal = tilted_normal(-15.0, 5.0)
    centre = np.array([0.0, -0.1, 1.0])
    depth = render_plane(normal, centre)
    points = np.full((17, 2), 20.0, dtype=np.float32)
    for k, p in plane_torso(normal, centre).items():
        points[k] = project(p)
    scores = np.full(17, 0.8, dtype=np.float32)
    anchor = chest.chest_anchor(points, scores, depth, INFO, Header(stamp_ns=123, seq=7))
    assert isinstance(anchor, ChestAnchor)
    assert anchor.valid and anchor.flags == []
    assert anchor.header.stamp_ns == 123 and anchor.header.seq == 7
    assert anchor.header.frame_id == "camera_optical"
    pixel = chest.anchor_pixel(points, scores)
    assert (anchor.u_px, anchor.v_px) == (pixel.u, pixel.v)
    # The true surface point on the anchor's ray.
    ray = np.array([(pixel.u - INFO.cx) / INFO.fx, (pixel.v - INFO.cy) / INFO.fy, 1.0])
    truth = ray * (normal @ centre) / (normal @ ray)
    np.testing.assert_allclose(anchor.point_m, truth, atol=2e-3)
    assert math.degrees(math.acos(min(1.0, np.dot(anchor.normal, normal)))) < 1.0


def test_chest_anchor_flags_invalid_depth_and_missing_keypoints():
    points, scores = torso_keypoints(ls=(400, 100), rs=(240, 100), lh=(380, 300), rh=(260, 300))
    no_depth = chest.chest_anchor(points, scores, np.zeros((480, 640), np.uint16), INFO, Header(stamp_ns=1))
    assert not no_depth.valid
    assert no_depth.depth_m is None and no_depth.point_m is None and no_depth.normal is None
    assert set(no_depth.flags) == {chest.FLAG_DEPTH_INVALID, chest.FLAG_NORMAL_INVALID}

    outside = points.copy()
    outside[chest.RIGHT_HIP] = (260, 700)
    off_image = chest.chest_anchor(
        outside, scores, np.full((480, 640), 900, np.uint16), INFO, Header(stamp_ns=1)
    )
    assert not off_image.valid and chest.FLAG_KEYPOINT_MISSING in off_image.flags

    points[chest.LEFT_HIP] = np.nan
    missing = chest.chest_anchor(
        points, scores, np.full((480, 640), 900, np.uint16), INFO, Header(stamp_ns=1)
    )
    assert not missing.valid and missing.flags == [chest.FLAG_KEYPOINT_MISSING]

    with pytest.raises(ValueError):
        chest.chest_anchor(points, scores, np.zeros((240, 320), np.uint16), INFO, Header(stamp_ns=1))


def test_ransac_plane_rejects_a_second_surface():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.2, 0.2, size=(600, 2))
    on_plane = np.column_stack([xy, 1.0 + 0.3 * xy[:, 0]])
    behind = np.column_stack([xy[:200], np.full(200, 1.4)])
    fit = chest.fit_plane_ransac(np.vstack([on_plane, behind]), inlier_m=0.01)
    assert fit is not None
    _, normal, inliers = fit
    expected = np.array([0.3, 0.0, -1.0]) / math.hypot(0.3, 1.0)
    assert abs(normal @ expected) == pytest.approx(1.0, abs=1e-9)
    assert inliers[:600].all() and not inliers[600:].any()
