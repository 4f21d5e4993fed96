"""The chest anchor: the paper's torso-keypoint reference pixel, its depth, 3-D point and surface normal.

Pure numpy on keypoints and a registered depth image; no transport, no model. The pipeline of
:func:`chest_anchor` is

1. :func:`anchor_pixel` -- the paper's reference pixel ``P_ref`` from the COCO shoulders (5, 6) and hips
   (11, 12) [P];
2. :func:`median_depth` -- the median depth in an 11 x 11 neighbourhood of ``P_ref``, ignoring invalid
   pixels [P: ``D_t = median{D(u, v) : (u, v) in N(P_ref)}``; A: the size];
3. :func:`back_project` -- the 3-D anchor in the camera optical frame (pinhole model);
4. :func:`chest_normal` -- the chest surface normal from a robust plane fit to the depth points inside
   the torso quadrilateral (beyond the paper) [A].

Conventions: pixels are OpenCV's (``u`` right, ``v`` down, origin at the top-left pixel centre); the
paper's image ``y`` points up, see :func:`to_paper_y`. 3-D results are in ``camera_optical``
(x right, y down, z forward). Depth is the z coordinate (range along the optical axis), as RGB-D cameras
report it, registered to the colour image.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from activevital.common.messages import CameraInfo, ChestAnchor, Header, vec3

LEFT_SHOULDER = 5
RIGHT_SHOULDER = 6
LEFT_HIP = 11
RIGHT_HIP = 12
NUM_COCO_KEYPOINTS = 17
TORSO_KEYPOINTS = (LEFT_SHOULDER, RIGHT_SHOULDER, LEFT_HIP, RIGHT_HIP)

FLAG_KEYPOINT_MISSING = "keypoint_missing"
FLAG_LOW_SCORE = "low_score"
FLAG_BACK_VIEW = "back_view"
FLAG_DEPTH_INVALID = "depth_invalid"
FLAG_NORMAL_INVALID = "normal_invalid"

CAMERA_OPTICAL_FRAME = "camera_optical"


def to_paper_y(v_px: float, image_height: int) -> float:
    """The paper's upward image coordinate ``y`` of an OpenCV row ``v``: ``y = H - 1 - v``.

    The map is its own inverse, so :func:`from_paper_y` is the same formula; both exist so that call
    sites say which way they convert.

    Parameters
    ----------
    v_px : float
        [px] OpenCV row (down from the top pixel centre).
    image_height : int
        [px] image height ``H``.

    Returns
    -------
    float
        [px] the paper's ``y`` (up from the bottom pixel centre).
    """
    if image_height <= 0:
        raise ValueError(f"image_height must be positive, got {image_height}")
    return float(image_height - 1 - v_px)


def from_paper_y(y_px: float, image_height: int) -> float:
    """The OpenCV row ``v`` of the paper's upward coordinate ``y``: ``v = H - 1 - y``."""
    return to_paper_y(y_px, image_height)


@dataclass(frozen=True)
class AnchorPixel:
    """The paper's chest reference pixel ``P_ref`` in OpenCV pixels, with the keypoint quality flags.

    Attributes
    ----------
    u, v : float or None
        [px] anchor column and row; None when a torso keypoint is missing.
    shoulder_width_px : float
        [px] ``W_shoulder = |x_ls - x_rs|``; 0 when a shoulder is missing.
    flags : tuple of str
        ``keypoint_missing`` (a torso keypoint is not finite), ``low_score`` (a torso keypoint scores
        below ``min_score``), ``back_view`` (``x_ls < x_rs``: the subject is seen from the back, so
        ``+beta W`` shifts toward the subject's right, away from the heart).
    """

    u: float | None
    v: float | None
    shoulder_width_px: float
    flags: tuple[str, ...]


def _check_keypoints(points_px: np.ndarray, scores: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    points = np.asarray(points_px, dtype=np.float64)
    conf = np.asarray(scores, dtype=np.float64)
    if points.shape != (NUM_COCO_KEYPOINTS, 2):
        raise ValueError(f"points_px must have shape (17, 2) in COCO order, got {points.shape}")
    if conf.shape != (NUM_COCO_KEYPOINTS,):
        raise ValueError(f"scores must have shape (17,), got {conf.shape}")
    return points, conf


def anchor_pixel(
    points_px: np.ndarray,
    scores: np.ndarray,
    alpha: float = 0.75,
    beta: float = 0.1,
    min_score: float = 0.3,
) -> AnchorPixel:
    """The chest reference pixel ``P_ref`` of the paper from the four COCO torso keypoints.

    In the paper's axes (x right, y up) [P]::

        P_sc = (P_ls + P_rs) / 2,   P_hc = (P_lh + P_rh) / 2
        y_ref = alpha * y_sc + (1 - alpha) * y_hc
        x_ref = x_sc + beta * |x_ls - x_rs|

    ``y_ref`` is a convex combination, so it lands on the same pixel in the paper's y-up axis and in
    OpenCV's v-down axis (:func:`to_paper_y`); the row is computed directly in ``v``.

    Parameters
    ----------
    points_px : ndarray, shape (17, 2)
        [px] COCO keypoints (u, v) in OpenCV pixels; NaN marks a missing keypoint.
    scores : ndarray, shape (17,)
        [-] keypoint confidences 0..1.
    alpha : float
        [-] shoulder weight, in (0, 1); 0.75 biases the anchor toward the upper chest [P].
    beta : float
        [-] lateral offset as a fraction of the shoulder width; 0.1 shifts toward the heart [P].
    min_score : float
        [-] a torso keypoint below this score raises ``low_score`` [A].

    Returns
    -------
    AnchorPixel
    """
    points, conf = _check_keypoints(points_px, scores)
    if not 0.0 < alpha < 1.0:
        raise ValueError(f"alpha must lie in (0, 1), got {alpha}")
    if not math.isfinite(beta):
        raise ValueError(f"beta must be finite, got {beta}")

    torso = points[list(TORSO_KEYPOINTS)]
    if not np.isfinite(torso).all():
        return AnchorPixel(u=None, v=None, shoulder_width_px=0.0, flags=(FLAG_KEYPOINT_MISSING,))

    flags: list[str] = []
    if (conf[list(TORSO_KEYPOINTS)] < min_score).any():
        flags.append(FLAG_LOW_SCORE)

    x_ls, x_rs = points[LEFT_SHOULDER, 0], points[RIGHT_SHOULDER, 0]
    x_sc = 0.5 * (x_ls + x_rs)
    v_sc = 0.5 * (points[LEFT_SHOULDER, 1] + points[RIGHT_SHOULDER, 1])
    v_hc = 0.5 * (points[LEFT_HIP, 1] + points[RIGHT_HIP, 1])
    shoulder_width = abs(x_ls - x_rs)
    x_ref = x_sc + beta * shoulder_width
    # y_ref = alpha y_sc + (1 - alpha) y_hc is affine with weights summing to one, so it commutes with
    # y = H - 1 - v: the same weights on the rows give the anchor row without knowing H.
    v_ref = alpha * v_sc + (1.0 - alpha) * v_hc
    # COCO "left" is the subject's left: facing the camera it appears on the image's right.
    if x_ls < x_rs:
        flags.append(FLAG_BACK_VIEW)
    return AnchorPixel(
        u=float(x_ref),
        v=float(v_ref),
        shoulder_width_px=float(shoulder_width),
        flags=tuple(flags),
    )


def _valid_depth_mask(depth: np.ndarray) -> np.ndarray:
    if depth.dtype.kind == "f":
        return np.isfinite(depth) & (depth > 0)
    return depth > 0


def median_depth(
    depth: np.ndarray,
    u: float,
    v: float,
    depth_scale_m: float,
    size: int = 11,
    min_valid_fraction: float = 0.25,
) -> float | None:
    """The median depth of the valid pixels in a ``size x size`` window centred on pixel (u, v).

    Zero (no return, the RGB-D convention) and, for float images, non-finite pixels are ignored
    [P: ``D_t = median{D(u, v) : (u, v) in N(P_ref)}``; A: 11 x 11, at least a quarter valid].

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        [depth units] depth image registered to colour, uint16 or float.
    u, v : float
        [px] window centre; rounded to the nearest pixel. The window is clipped at the image border.
    depth_scale_m : float
        [m] metres per depth unit.
    size : int
        [px] odd window side.
    min_valid_fraction : float
        [-] fewer valid pixels than this fraction of the (clipped) window gives None.

    Returns
    -------
    float or None
        [m] median depth, or None when (u, v) lies outside the image or too few pixels are valid.
    """
    if depth.ndim != 2:
        raise ValueError(f"depth must be 2-D (H, W), got shape {depth.shape}")
    if size < 1 or size % 2 == 0:
        raise ValueError(f"size must be a positive odd number, got {size}")
    if not depth_scale_m > 0:
        raise ValueError(f"depth_scale_m must be positive, got {depth_scale_m}")
    if not (math.isfinite(u) and math.isfinite(v)):
        return None
    height, width = depth.shape
    col, row = round(u), round(v)
    if not (0 <= col < width and 0 <= row < height):
        return None
    half = size // 2
    window = depth[max(row - half, 0) : row + half + 1, max(col - half, 0) : col + half + 1]
    valid = window[_valid_depth_mask(window)]
    if valid.size == 0 or valid.size < min_valid_fraction * window.size:
        return None
    return float(np.median(valid.astype(np.float64))) * depth_scale_m


def back_project(u: float, v: float, depth_m: float, info: CameraInfo) -> np.ndarray:
    """The 3-D point seen at pixel (u, v) with z-depth ``depth_m``, in the camera optical frame.

    Pinhole model ``X = (u - cx) z / fx``, ``Y = (v - cy) z / fy``, ``Z = z``. Lens distortion is
    ignored [A]: RGB-D colour streams are close to distortion-free and the anchor sits near the centre.

    Parameters
    ----------
    u, v : float
        [px] OpenCV pixel.
    depth_m : float
        [m] depth along the optical axis.
    info : CameraInfo
        intrinsics of the image the pixel refers to.

    Returns
    -------
    ndarray, shape (3,)
        [m] (x right, y down, z forward).
    """
    if not depth_m >= 0:
        raise ValueError(f"depth_m must be non-negative and finite, got {depth_m}")
    x = (u - info.cx) * depth_m / info.fx
    y = (v - info.cy) * depth_m / info.fy
    return np.array([x, y, depth_m], dtype=np.float64)


def _inside_polygon(us: np.ndarray, vs: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd rule: True where the point (us, vs) lies inside the closed polygon (N, 2)."""
    inside = np.zeros(us.shape, dtype=bool)
    count = len(polygon)
    for i in range(count):
        u1, v1 = polygon[i]
        u2, v2 = polygon[(i + 1) % count]
        if v1 == v2:
            continue
        crosses = (v1 > vs) != (v2 > vs)
        u_cross = u1 + (vs - v1) * (u2 - u1) / (v2 - v1)
        inside ^= crosses & (us < u_cross)
    return inside


def torso_points(
    depth: np.ndarray,
    points_px: np.ndarray,
    info: CameraInfo,
    shrink: float = 0.8,
    max_points: int = 1500,
) -> np.ndarray:
    """The back-projected valid depth pixels inside the torso quadrilateral (shoulders to hips).

    The quadrilateral ``ls, rs, rh, lh`` is shrunk toward its centroid by ``shrink`` [A] so that pixels
    at the silhouette, where depth mixes the body with the background, and the arms stay out.
    The pixels are subsampled on a regular grid to at most about ``max_points``.

    Returns
    -------
    ndarray, shape (N, 3)
        [m] points in the camera optical frame.
    """
    points = np.asarray(points_px, dtype=np.float64)
    if points.shape != (NUM_COCO_KEYPOINTS, 2):
        raise ValueError(f"points_px must have shape (17, 2) in COCO order, got {points.shape}")
    if depth.shape != (info.height, info.width):
        raise ValueError(f"depth shape {depth.shape} disagrees with CameraInfo ({info.height}, {info.width})")
    if not 0.0 < shrink <= 1.0:
        raise ValueError(f"shrink must lie in (0, 1], got {shrink}")
    quad = points[[LEFT_SHOULDER, RIGHT_SHOULDER, RIGHT_HIP, LEFT_HIP]]
    if not np.isfinite(quad).all():
        return np.empty((0, 3))
    centroid = quad.mean(axis=0)
    quad = centroid + shrink * (quad - centroid)

    u0 = max(math.floor(quad[:, 0].min()), 0)
    u1 = min(math.ceil(quad[:, 0].max()), info.width - 1)
    v0 = max(math.floor(quad[:, 1].min()), 0)
    v1 = min(math.ceil(quad[:, 1].max()), info.height - 1)
    if u1 < u0 or v1 < v0:
        return np.empty((0, 3))
    box_area = (u1 - u0 + 1) * (v1 - v0 + 1)
    step = max(1, math.ceil(math.sqrt(box_area / max_points)))
    cols = np.arange(u0, u1 + 1, step)
    rows = np.arange(v0, v1 + 1, step)
    uu, vv = np.meshgrid(cols, rows)
    samples = depth[vv, uu]
    keep = _inside_polygon(uu.astype(np.float64), vv.astype(np.float64), quad) & _valid_depth_mask(samples)
    z = samples[keep].astype(np.float64) * info.depth_scale_m
    x = (uu[keep] - info.cx) * z / info.fx
    y = (vv[keep] - info.cy) * z / info.fy
    return np.column_stack([x, y, z])


def _plane_through_centred(centred: np.ndarray, centroid: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """(centroid, unit normal) from centred (and possibly weighted) (N, 3) points; None when degenerate."""
    _, singular, vt = np.linalg.svd(centred, full_matrices=False)
    # Collinear points leave the second singular value at (numerically) zero: no plane.
    if singular.size < 3 or singular[1] <= 1e-9 * max(singular[0], 1e-300):
        return None
    return centroid, vt[2]


def _plane_through(points: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares plane (centroid, unit normal) of (N, 3) points; None when degenerate."""
    centroid = points.mean(axis=0)
    return _plane_through_centred(points - centroid, centroid)


def fit_plane_ransac(
    points_m: np.ndarray,
    inlier_m: float = 0.03,
    iterations: int = 100,
    min_inliers: int = 30,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """A robust plane fit: RANSAC on point triples, then least squares on the inliers, refined twice.

    The threshold is generous [A: 3 cm] because the torso is curved (a 16 cm half-width ellipse
    sags several centimetres across the shoulders); it only has to reject the background and the arms,
    which lie tens of centimetres off the chest plane. A fixed seed keeps results reproducible.

    Parameters
    ----------
    points_m : ndarray, shape (N, 3)
        [m] points.
    inlier_m : float
        [m] largest point-to-plane distance of an inlier.
    iterations : int
        [-] RANSAC hypotheses.
    min_inliers : int
        [-] fewer inliers than this gives None.
    seed : int
        [-] seed of the hypothesis sampler.

    Returns
    -------
    (centroid, normal, inlier_mask) or None
        [m] a point on the plane, [-] its unit normal (sign arbitrary), [-] (N,) bool inliers.
    """
    pts = np.asarray(points_m, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points_m must have shape (N, 3), got {pts.shape}")
    if not inlier_m > 0:
        raise ValueError(f"inlier_m must be positive, got {inlier_m}")
    if len(pts) < max(min_inliers, 3):
        return None
    rng = np.random.default_rng(seed)
    triples = rng.integers(0, len(pts), size=(iterations, 3))
    a, b, c = pts[triples[:, 0]], pts[triples[:, 1]], pts[triples[:, 2]]
    normals = np.cross(b - a, c - a)
    norms = np.linalg.norm(normals, axis=1)
    usable = norms > 1e-12
    if not usable.any():
        return None
    normals = normals[usable] / norms[usable, None]
    offsets = np.einsum("ij,ij->i", normals, a[usable])
    distances = np.abs(pts @ normals.T - offsets)  # (N, hypotheses)
    best = int(np.argmax((distances <= inlier_m).sum(axis=0)))
    inliers = distances[:, best] <= inlier_m

    plane = None
    for _ in range(3):
        if inliers.sum() < min_inliers:
            return None
        plane = _plane_through(pts[inliers])
        if plane is None:
            return None
        centroid, normal = plane
        inliers = np.abs((pts - centroid) @ normal) <= inlier_m
    if plane is None or inliers.sum() < min_inliers:
        return None
    centroid, normal = plane
    return centroid, normal, inliers


def _weighted_plane(points: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Weighted least-squares plane (centroid, unit normal); None when degenerate."""
    centroid = (weights[:, None] * points).sum(axis=0) / weights.sum()
    return _plane_through_centred((points - centroid) * np.sqrt(weights)[:, None], centroid)


def chest_normal(
    depth: np.ndarray,
    points_px: np.ndarray,
    info: CameraInfo,
    anchor_m: np.ndarray | None = None,
    support_m: float = 0.08,
    shrink: float = 0.8,
    inlier_m: float = 0.03,
    min_inliers: int = 30,
) -> np.ndarray | None:
    """The chest surface normal: a robust plane fit to the depth points inside the torso quadrilateral.

    Beyond the paper [A]: the paper aligns only the image position and depth; the ``active`` paradigm
    here also turns the radar to this normal. RANSAC over the whole torso quadrilateral rejects the
    background and the arms. Given the 3-D anchor, the final fit weights the inliers by a Gaussian of
    their distance to it (``support_m``) [A], so that the plane is the tangent plane *at the anchor*
    rather than the torso's mean plane: the chest curves back toward the shoulders and the hips, and
    the anchor sits off the torso's midline by ``beta W``. On the simulator at 1 m this brings the
    error from about 3 degrees (mean plane) to under 2.5 degrees for torso yaw up to 35 degrees.

    Parameters
    ----------
    depth : ndarray, shape (H, W)
        [depth units] depth registered to colour.
    points_px : ndarray, shape (17, 2)
        [px] COCO keypoints.
    info : CameraInfo
        intrinsics and depth scale.
    anchor_m : ndarray, shape (3,), or None
        [m] the 3-D chest anchor, camera optical frame; None fits the torso's mean plane.
    support_m : float
        [m] standard deviation of the Gaussian weight around the anchor.
    shrink, inlier_m, min_inliers
        see :func:`torso_points` and :func:`fit_plane_ransac`.

    Returns
    -------
    ndarray, shape (3,) or None
        [-] unit normal in the camera optical frame pointing toward the camera, or None when too few
        valid points lie inside the torso.
    """
    if not support_m > 0:
        raise ValueError(f"support_m must be positive, got {support_m}")
    pts = torso_points(depth, points_px, info, shrink=shrink)
    fit = fit_plane_ransac(pts, inlier_m=inlier_m, min_inliers=min_inliers)
    if fit is None:
        return None
    centroid, normal, inliers = fit
    if anchor_m is not None:
        near = pts[inliers]
        weights = np.exp(-0.5 * np.sum((near - np.asarray(anchor_m, float)) ** 2, axis=1) / support_m**2)
        # Keep the mean plane when the anchor has too little support (it sits off the torso points).
        effective = weights.sum() ** 2 / max(float(np.sum(weights**2)), 1e-300)
        local = _weighted_plane(near, weights) if effective >= min_inliers else None
        if local is not None:
            centroid, normal = local
    # The camera sits at the origin: the normal toward it has a negative dot with the surface point.
    if normal @ centroid > 0:
        normal = -normal
    return normal


def chest_anchor(
    points_px: np.ndarray,
    scores: np.ndarray,
    depth: np.ndarray,
    info: CameraInfo,
    header: Header,
    alpha: float = 0.75,
    beta: float = 0.1,
    min_score: float = 0.3,
    depth_window_px: int = 11,
    estimate_normal: bool = True,
) -> ChestAnchor:
    """The full chest anchor of one frame: pixel, depth, 3-D point, surface normal and quality flags.

    ``valid`` is true only when every torso keypoint is present and confident and the depth around the
    anchor is valid. ``back_view`` and ``normal_invalid`` are warnings that leave ``valid`` alone: the
    pixel and depth are still right, the lateral offset points to the wrong side, or the normal is
    unknown. A missing keypoint gives ``u_px = v_px = 0``, which ``valid = False`` marks as meaningless.

    Parameters
    ----------
    points_px : ndarray, shape (17, 2)
        [px] COCO keypoints in the colour image.
    scores : ndarray, shape (17,)
        [-] keypoint confidences.
    depth : ndarray, shape (H, W)
        [depth units] depth registered to colour.
    info : CameraInfo
        intrinsics, size and depth scale of the colour image.
    header : Header
        stamp and seq of the frame; the frame_id is set to ``camera_optical``.
    alpha, beta, min_score
        see :func:`anchor_pixel`.
    depth_window_px : int
        [px] side of the median-depth window.
    estimate_normal : bool
        False skips the plane fit (no normal, no ``normal_invalid`` flag).

    Returns
    -------
    ChestAnchor
    """
    if depth.shape != (info.height, info.width):
        raise ValueError(f"depth shape {depth.shape} disagrees with CameraInfo ({info.height}, {info.width})")
    pixel = anchor_pixel(points_px, scores, alpha=alpha, beta=beta, min_score=min_score)
    flags = list(pixel.flags)
    out_header = header.model_copy(update={"frame_id": CAMERA_OPTICAL_FRAME})
    if pixel.u is None or pixel.v is None:
        return ChestAnchor(
            header=out_header,
            valid=False,
            u_px=0.0,
            v_px=0.0,
            flags=flags,
            shoulder_width_px=pixel.shoulder_width_px,
            image_width=info.width,
            image_height=info.height,
        )

    torso = np.asarray(points_px, dtype=np.float64)[list(TORSO_KEYPOINTS)]
    in_image = (
        (torso[:, 0] >= -0.5)
        & (torso[:, 0] <= info.width - 0.5)
        & (torso[:, 1] >= -0.5)
        & (torso[:, 1] <= info.height - 0.5)
    )
    if not in_image.all() and FLAG_KEYPOINT_MISSING not in flags:
        flags.append(FLAG_KEYPOINT_MISSING)

    depth_m = median_depth(depth, pixel.u, pixel.v, info.depth_scale_m, size=depth_window_px)
    point_m = None
    if depth_m is None:
        flags.append(FLAG_DEPTH_INVALID)
    else:
        point_m = vec3(back_project(pixel.u, pixel.v, depth_m, info))

    normal = None
    if estimate_normal:
        anchor_point = None if point_m is None else np.asarray(point_m)
        fitted = chest_normal(depth, points_px, info, anchor_m=anchor_point)
        if fitted is None:
            flags.append(FLAG_NORMAL_INVALID)
        else:
            normal = vec3(fitted)

    valid = not ({FLAG_KEYPOINT_MISSING, FLAG_LOW_SCORE, FLAG_DEPTH_INVALID} & set(flags))
    return ChestAnchor(
        header=out_header,
        valid=valid,
        u_px=pixel.u,
        v_px=pixel.v,
        depth_m=depth_m,
        point_m=point_m,
        normal=normal,
        flags=flags,
        shoulder_width_px=pixel.shoulder_width_px,
        image_width=info.width,
        image_height=info.height,
    )
