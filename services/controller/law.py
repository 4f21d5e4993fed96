"""The paper's alignment law and the mount geometry it needs.

The law as written [P] (paper, section "Chest-Centric Observation Construction"):

- pixel error ``E = (e_x, e_y) = (x_ref - L_x, y_ref - L_y)`` in the paper's image axes
  (x right, y **up**), with ``L`` the image centre ``(W/2, H/2)``;
- a dead band per axis and sign commands ``a = sign(e)`` outside it, 0 inside;
- a metric step ``dL = a_h |e_x| D / f_x`` (rightward), ``dH = a_v |e_y| D / f_y`` (upward);
- depth regulation ``dD = D_t - D_ref`` (forward).

Beyond the paper [A]: ``L`` may be the calibrated pixel of the radar boresight at the chest depth
(:func:`boresight_pixel`), which removes the camera-to-radar parallax ``f b / D``.

Frames (see :mod:`activevital.common.messages`): the radar *mount* frame has x along the boresight,
y left, z up. The mount pose in the base frame is a position plus yaw (about base +z) then pitch
(positive tilts the boresight down): ``R = Rz(yaw) @ Ry(pitch)``. The camera rides on the mount with
its optical axis parallel to the boresight; its optical frame is (right, down, forward) =
(-y, -z, +x) of the mount.
"""

from __future__ import annotations

import math

import numpy as np

from activevital.common.messages import CameraInfo, Vec3

MIN_DEAD_BAND_PX = 5.0
"""[px] floor of the default dead band [A] (shared/design/dsp-and-sim.md 1.2)."""

DEAD_BAND_METRIC_M = 0.01
"""[m] metric width the default dead band stands for at the chest depth [A] (dsp-and-sim.md 1.2)."""

# Rows: mount axes; columns: optical axes. p_mount = OPTICAL_TO_MOUNT @ p_optical.
OPTICAL_TO_MOUNT = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])


def paper_y(v_px: float, image_height: int) -> float:
    """[px] the paper's upward image coordinate ``y = H - 1 - v`` of an OpenCV row ``v`` [P]."""
    if image_height <= 0:
        raise ValueError(f"image_height must be positive, got {image_height}")
    return float(image_height - 1) - v_px


def image_centre(image_width: int, image_height: int) -> tuple[float, float]:
    """[px] the paper's reference point ``L = (W/2, H/2)`` in its own (x right, y up) axes [P]."""
    if image_width <= 0 or image_height <= 0:
        raise ValueError(f"image size must be positive, got {image_width}x{image_height}")
    return image_width / 2.0, image_height / 2.0


def pixel_error(
    u_px: float, v_px: float, reference_xy: tuple[float, float], image_height: int
) -> tuple[float, float]:
    """The paper's pixel error ``E = (x - L_x, y - L_y)`` [P].

    Parameters
    ----------
    u_px, v_px
        [px] chest anchor in OpenCV pixel coordinates (v down).
    reference_xy
        [px] the reference ``L`` in the paper's axes (x right, y up), e.g. :func:`image_centre`.
    image_height
        [px] image height, to turn v into the paper's upward y.

    Returns
    -------
    (e_x, e_y)
        [px] positive e_x: the anchor is right of L; positive e_y: the anchor is above L.
    """
    return u_px - reference_xy[0], paper_y(v_px, image_height) - reference_xy[1]


def default_dead_band_px(focal_px: float, depth_m: float) -> float:
    """[px] ``max(5 px, f * 1 cm / D)``: the dead band that stands for 1 cm at the chest [A]."""
    if focal_px <= 0 or depth_m <= 0:
        raise ValueError(f"focal length and depth must be positive, got {focal_px}, {depth_m}")
    return max(MIN_DEAD_BAND_PX, focal_px * DEAD_BAND_METRIC_M / depth_m)


def sign_command(error: float, dead_band: float) -> int:
    """The paper's sign command: 1 above ``+dead_band``, -1 below ``-dead_band``, else 0 [P]."""
    if dead_band < 0:
        raise ValueError(f"dead band must be non-negative, got {dead_band}")
    if error > dead_band:
        return 1
    if error < -dead_band:
        return -1
    return 0


def metric_step(command: int, error_px: float, depth_m: float, focal_px: float) -> float:
    """[m] the paper's metric displacement ``a |e| D / f`` for one image axis [P]."""
    if focal_px <= 0:
        raise ValueError(f"focal length must be positive, got {focal_px}")
    return command * abs(error_px) * depth_m / focal_px


def paper_step(
    error_px: tuple[float, float],
    dead_band_px: tuple[float, float],
    depth_m: float,
    d_ref_m: float,
    focal_px: tuple[float, float],
    depth_dead_band_m: float,
) -> tuple[float, float, float]:
    """The paper's command ``u = (dL, dH, dD)`` [P], with a dead band on depth as well [A].

    Parameters
    ----------
    error_px
        [px] (e_x, e_y) from :func:`pixel_error`.
    dead_band_px
        [px] (delta_x, delta_y).
    depth_m
        [m] D_t, the chest depth along the boresight.
    d_ref_m
        [m] D_ref, the desired sensing distance.
    focal_px
        [px] (f_x, f_y).
    depth_dead_band_m
        [m] |D_t - D_ref| at or below which depth is not regulated [A].

    Returns
    -------
    (dL, dH, dD)
        [m] rightward, upward and forward sensor motion.
    """
    a_h = sign_command(error_px[0], dead_band_px[0])
    a_v = sign_command(error_px[1], dead_band_px[1])
    d_l = metric_step(a_h, error_px[0], depth_m, focal_px[0])
    d_h = metric_step(a_v, error_px[1], depth_m, focal_px[1])
    d_d = depth_m - d_ref_m
    if abs(d_d) <= depth_dead_band_m:
        d_d = 0.0
    return d_l, d_h, d_d


def mount_vector_from_paper(d_l: float, d_h: float, d_d: float) -> np.ndarray:
    """[m] (3,) the paper's (rightward, upward, forward) step as a mount-frame (x fwd, y left, z up) vector."""
    return np.array([d_d, -d_l, d_h])


def mount_rotation(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """(3, 3) rotation taking mount-frame vectors to the base frame: ``Rz(yaw) @ Ry(pitch)``."""
    cy, sy = math.cos(yaw_rad), math.sin(yaw_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    # A positive rotation about +y takes +x toward -z: positive pitch tilts the boresight down.
    ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return rz @ ry


def boresight(yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """(3,) unit boresight in the base frame for a mount yaw and pitch."""
    return mount_rotation(yaw_rad, pitch_rad)[:, 0]


def yaw_pitch_of(direction: np.ndarray) -> tuple[float, float]:
    """[rad] (yaw, pitch) that point the boresight along ``direction`` (3,), base frame."""
    d = np.asarray(direction, dtype=float)
    norm = float(np.linalg.norm(d))
    if norm == 0.0:
        raise ValueError("direction must be non-zero")
    d = d / norm
    return math.atan2(d[1], d[0]), -math.asin(max(-1.0, min(1.0, d[2])))


def optical_to_mount(point_optical: np.ndarray, camera_offset_m: Vec3) -> np.ndarray:
    """[m] a point of the camera optical frame in the mount frame.

    ``camera_offset_m`` is the camera's optical centre relative to the radar, in the mount frame.
    """
    return OPTICAL_TO_MOUNT @ np.asarray(point_optical, dtype=float) + np.asarray(
        camera_offset_m, dtype=float
    )


def back_project(camera: CameraInfo, u_px: float, v_px: float, depth_m: float) -> np.ndarray:
    """[m] (3,) the camera optical-frame point at pixel (u, v) and depth (optical z) ``depth_m``."""
    return np.array(
        [(u_px - camera.cx) * depth_m / camera.fx, (v_px - camera.cy) * depth_m / camera.fy, depth_m]
    )


def boresight_pixel(
    camera: CameraInfo,
    depth_m: float,
    boresight_px: tuple[float, float] | None,
    camera_offset_m: Vec3,
) -> tuple[float, float]:
    """[px] OpenCV (u, v) where the radar boresight meets the plane at camera depth ``depth_m`` [A].

    Parameters
    ----------
    camera
        Intrinsics of the colour camera.
    depth_m
        [m] optical-z depth of the plane (the chest depth).
    boresight_px
        [px] OpenCV (u, v) of the boresight *direction* (its vanishing point, measured with a far
        corner reflector); None means the boresight is parallel to the optical axis.
    camera_offset_m
        [m] camera optical centre relative to the radar, mount frame.

    Returns
    -------
    (u, v)
        [px] the pixel the chest anchor must sit on for the boresight to hit it.
    """
    if depth_m <= 0:
        raise ValueError(f"depth must be positive, got {depth_m}")
    # The radar's origin in the optical frame is the negated offset, rotated into optical axes.
    radar_origin = -(OPTICAL_TO_MOUNT.T @ np.asarray(camera_offset_m, dtype=float))
    if boresight_px is None:
        direction = np.array([0.0, 0.0, 1.0])
    else:
        direction = np.array(
            [(boresight_px[0] - camera.cx) / camera.fx, (boresight_px[1] - camera.cy) / camera.fy, 1.0]
        )
    along = (depth_m - radar_origin[2]) / direction[2]
    point = radar_origin + along * direction
    return camera.cx + camera.fx * point[0] / point[2], camera.cy + camera.fy * point[1] / point[2]


def angle_between_deg(a: np.ndarray, b: np.ndarray) -> float:
    """[deg] angle between two non-zero 3-vectors, 0..180."""
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    cosine = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, cosine))))
