"""The simulated keypoint detector and the anatomical chest point (sim/detector.py, sim/anatomy.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common.errors import ConfigError
from activevital.sim.anatomy import FOURTH_CARTILAGE_FRACTION, STERNUM_HALF_WIDTH_M, front_surface
from activevital.sim.body import ANCHOR_BETA
from activevital.sim.camera import CameraSimulator
from activevital.sim.detector import COCO_SIGMAS, MISS_DISTANCE_KAPPA_S, keypoint_scale_px
from activevital.sim.geometry import Pose
from activevital.sim.scenario import Scenario, scenario_from_dict

QUIET = {
    "sway_mm": 0.0,
    "sway_yaw_deg": 0.0,
    "breathing": {"depth_mm": 0.0},
    "heart": {"displacement_mm": 0.0, "bcg_mm": 0.0},
}
CLEAN = {
    "jitter_fraction": 0.0,
    "offset_spread_mm": 0.0,
    "outlier_probability": 0.0,
    "swap_probability": 0.0,
    "occlusions_per_min": 0.0,
}
NO_DROPOUT = {"keypoint_dropout": 0.0}
FRAMES = 2000
TORSO = [5, 6, 11, 12]


def camera(detector=None, noise=None, subject=None, seed=3, duration_s=300.0) -> CameraSimulator:
    return CameraSimulator(
        Scenario.model_validate(
            {
                "seed": seed,
                "duration_s": duration_s,
                "subject": {**QUIET, **(subject or {})},
                "noise": {**NO_DROPOUT, **(noise or {})},
                "detector": {**CLEAN, **(detector or {})},
            }
        )
    )


def frontal(distance_m: float) -> Pose:
    """The radar in front of the default chest (x = 1 m), the camera 6 cm above it at chest height."""
    return Pose((1.0 - distance_m, 0.0, 0.99))


def frames(cam: CameraSimulator, pose: Pose, n: int = FRAMES):
    """(n, 17, 2) pixels and (n, 17) scores at n distinct frame times (each its own noise draw)."""
    pixels, scores = zip(*(cam.keypoints(0.05 * k, pose) for k in range(n)), strict=True)
    return np.array(pixels, float), np.array(scores, float)


def aim_pixels(cam: CameraSimulator, pose: Pose, t_s: float = 0.0) -> np.ndarray:
    return cam.project(cam.detector.aim_points_m(t_s), pose)[0]


def scale_px(cam: CameraSimulator, pose: Pose) -> float:
    """The detector's person scale: the box of the aimed keypoints that fall inside the image."""
    aim = aim_pixels(cam, pose)
    inside = (
        (aim[:, 0] >= 0) & (aim[:, 0] <= cam.width - 1) & (aim[:, 1] >= 0) & (aim[:, 1] <= cam.height - 1)
    )
    return keypoint_scale_px(aim, inside)


def binomial_tolerance(p: float, n: int) -> float:
    return 4.0 * math.sqrt(p * (1.0 - p) / n)


# ------------------------------------------------------------------------------------- error rates


def test_left_right_swaps_happen_at_the_configured_rate():
    p = 0.15
    cam = camera({"swap_probability": p})
    pose = frontal(1.0)
    pixels, _ = frames(cam, pose)
    aim = aim_pixels(cam, pose)
    for left, right in ((5, 6), (11, 12)):
        assert aim[left, 0] > aim[right, 0]  # the subject's left is image right in a frontal view
        swapped = pixels[:, left, 0] < pixels[:, right, 0]
        assert swapped.mean() == pytest.approx(p, abs=binomial_tolerance(p, FRAMES))
    # Pairs swap independently: both torso pairs at once about p^2 of the frames.
    both = (pixels[:, 5, 0] < pixels[:, 6, 0]) & (pixels[:, 11, 0] < pixels[:, 12, 0])
    assert both.mean() == pytest.approx(p * p, abs=binomial_tolerance(p * p, FRAMES))


def test_drop_outs_happen_at_the_configured_rate():
    p = 0.1
    cam = camera(noise={"keypoint_dropout": p})
    _, scores = frames(cam, frontal(1.0))
    dropped = scores[:, TORSO] == 0.0
    assert dropped.mean() == pytest.approx(p, abs=binomial_tolerance(p, dropped.size))
    assert camera(noise={"keypoint_dropout": 0.0}).keypoints(1.0, frontal(1.0))[1][TORSO].min() > 0.5


def test_occlusions_hide_one_torso_keypoint_for_half_a_second_or_more():
    rate_per_min, duration_s = 6.0, 300.0
    cam = camera({"occlusions_per_min": rate_per_min}, duration_s=duration_s)
    events = cam.detector._occlusions
    # Poisson count over 300 s at 6 / min: 30 expected, sd 5.5.
    assert 30 - 4 * 5.5 <= len(events) <= 30 + 4 * 5.5
    assert all(0.5 <= end - start <= 2.0 and index in TORSO for start, end, index in events)
    t = np.arange(0.0, duration_s, 0.05)
    hidden = np.array([cam.detector.occluded(s) for s in t])
    assert set(np.flatnonzero(hidden.any(axis=0))) <= set(TORSO)
    # Time fraction with something hidden: 1 - exp(-rate * mean duration) for a Poisson process.
    expected = 1.0 - math.exp(-rate_per_min / 60.0 * 1.25)
    assert hidden.any(axis=1).mean() == pytest.approx(expected, abs=0.05)
    start, end, index = events[0]
    scores = [cam.keypoints(s, frontal(1.0))[1][index] for s in np.arange(start + 0.01, end, 0.1)]
    assert all(score == 0.0 for score in scores)


def test_outliers_are_gross_and_score_low_jitter_scores_high():
    p = 0.2
    cam = camera({"outlier_probability": p, "jitter_fraction": 0.1})
    pose = frontal(1.0)
    pixels, scores = frames(cam, pose)
    aim = aim_pixels(cam, pose)
    scale = scale_px(cam, pose)
    distance = np.linalg.norm(pixels[:, TORSO] - aim[TORSO], axis=2) / (COCO_SIGMAS[TORSO] * scale)
    gross = distance > MISS_DISTANCE_KAPPA_S[0] * 0.99
    assert gross.mean() == pytest.approx(p, abs=binomial_tolerance(p, gross.size))
    assert distance[gross].max() <= MISS_DISTANCE_KAPPA_S[1] * 1.01
    ok = scores[:, TORSO]
    assert ok[~gross].mean() > 0.9 and ok[gross].mean() < 0.35
    # Confidence-correlated: the score falls with the error, and some outliers still pass a 0.3 threshold.
    assert np.corrcoef(distance.ravel(), ok.ravel())[0, 1] < -0.8
    assert 0.0 < (ok[gross] >= 0.3).mean() < 0.6


def test_jitter_scales_with_the_persons_size_in_the_image():
    fraction = 0.1
    cam = camera({"jitter_fraction": fraction})
    stds, scales = [], []
    for distance in (0.7, 1.4):
        pose = frontal(distance)
        pixels, _ = frames(cam, pose, 600)
        aim = aim_pixels(cam, pose)
        scale = scale_px(cam, pose)
        error = (pixels[:, TORSO] - aim[TORSO]) / COCO_SIGMAS[TORSO][None, :, None]
        stds.append(float(np.std(error)))
        scales.append(scale)
        # Per axis, jitter_fraction * kappa_i * s.
        assert np.std(error) == pytest.approx(fraction * scale, rel=0.1)
    assert scales[0] > 1.5 * scales[1]
    assert stds[0] / stds[1] == pytest.approx(scales[0] / scales[1], rel=0.1)


# ------------------------------------------------------------------------------- systematic offset


def test_shoulder_and_hip_keypoints_sit_off_the_joint_centres():
    cam = camera({"hip_offset_mm": [20.0, 35.0, 0.0], "shoulder_offset_mm": [10.0, 25.0, 0.0]})
    world = cam.world
    aim = cam.detector.aim_points_m(0.0)
    joints = world.joint_centres_m(0.0)
    # In the torso frame (f, l, z); the subject's left is +l, so outward is +l for the left side.
    offsets = (aim[TORSO] - joints) @ world.body_rotation
    assert offsets[0] == pytest.approx([0.0, 0.010, 0.025], abs=1e-9)
    assert offsets[1] == pytest.approx([0.0, -0.010, 0.025], abs=1e-9)
    assert offsets[2] == pytest.approx([0.0, 0.020, 0.035], abs=1e-9)
    assert offsets[3] == pytest.approx([0.0, -0.020, 0.035], abs=1e-9)
    # In the image, 1 m away: the hip keypoints are 35 mm (about 12 px) above the joint centres.
    pose = frontal(1.0)
    pixels, _ = cam.keypoints(0.0, pose)
    joint_px, depth = cam.project(joints, pose)
    assert joint_px[2:, 1] - pixels[[11, 12], 1] == pytest.approx(cam.fy * 0.035 / depth[2:], rel=0.02)


def test_offsets_spread_from_subject_to_subject_around_the_mean():
    spread_mm = 10.0
    hips = []
    for seed in range(200):
        cam = camera({"offset_spread_mm": spread_mm}, seed=seed, duration_s=10.0)
        hips.append(1e3 * cam.detector.torso_offsets_m[2])
    hips = np.array(hips)  # (f, l, z) of the left hip, mm
    assert hips.mean(axis=0) == pytest.approx([0.0, 20.0, 35.0], abs=4 * spread_mm / math.sqrt(200))
    assert hips.std(axis=0) == pytest.approx([spread_mm] * 3, rel=0.2)


# ---------------------------------------------------------------------------- anatomical chest point


def test_anatomical_chest_point_lies_on_the_torso_surface_at_sternum_level():
    cam = camera()
    world, torso = cam.world, cam.world.torso
    anatomy = world.anatomy
    f, lateral, z = anatomy.chest_point_m
    # On the superellipse section at its height: the front skin, not inside the body.
    b = float(torso.half_depth(np.asarray(z)))
    assert abs(lateral / torso.a) ** 3 + abs(f / b) ** 3 == pytest.approx(1.0, abs=1e-9)
    assert f > 0.9 * b
    # On the sternum: within half its width of the midline, toward the subject's left.
    assert lateral == pytest.approx(STERNUM_HALF_WIDTH_M)
    # Between the jugular notch (at the shoulder joints' height) and the xiphisternal junction.
    notch, xiphoid = anatomy.jugular_notch_m[2], anatomy.xiphisternal_m[2]
    assert notch == pytest.approx(anatomy.joint_centres_m[:2, 2].mean())
    assert xiphoid < z < notch
    assert (notch - z) / (notch - xiphoid) == pytest.approx(FOURTH_CARTILAGE_FRACTION)
    assert anatomy.joint_centres_m[2:, 2].max() < z < anatomy.joint_centres_m[:2, 2].min()
    # The normal is the surface's: a small step along the surface keeps the superellipse equation.
    point, normal = front_surface(torso, lateral, z)
    assert normal == pytest.approx(anatomy.chest_normal)
    assert normal[0] > 0.95
    # In the base frame, the rest pose is the torso-frame point carried by the body's placement.
    base = world.anatomical_chest_point_m(0.0)
    assert base == pytest.approx(world.torso_origin_m + world.body_rotation @ point, abs=1e-9)


def test_anatomical_chest_point_is_not_the_paper_anchor():
    cam = camera()
    world = cam.world
    anchor, point = world.chest_point_m(0.0), world.anatomical_chest_point_m(0.0)
    # Laterally the paper's 0.1 shoulder widths against the sternum's left border.
    torso_frame = (anchor - point) @ world.body_rotation
    width = cam.scenario.subject.shoulder_width_m
    assert torso_frame[1] == pytest.approx(ANCHOR_BETA * width - STERNUM_HALF_WIDTH_M, abs=1e-6)
    truth = world.truth(0.0, frontal(0.8))
    assert truth.chest_point_m == pytest.approx(point)


def test_anatomical_chest_point_breathes_with_the_surface_there():
    # every breath 6 mm deep (no breath-to-breath depth variability), so the travel is the geometry's
    world = camera(subject={"breathing": {"depth_mm": 6.0, "rate_bpm": 12.0, "depth_variability": 0.0}}).world
    t = np.arange(0.0, 30.0, 0.05)
    along = np.array([(world.anatomical_chest_point_m(s) - world.anatomical_chest_point_m(0.0)) for s in t])
    travel = along @ world.anterior_axis
    # The sternum moves about the breath depth (gain ~1 there), mostly along the anterior axis (the
    # rib cage also lifts it), exactly as the torso surface sampled there.
    assert 4.0e-3 < np.ptp(travel) < 9.0e-3
    assert np.linalg.norm(along - travel[:, None] * world.anterior_axis, axis=1).max() < 0.5 * np.ptp(travel)
    torso, point = world.torso, world.anatomy.chest_point_m
    samples = torso.sample(0.004)
    nearest = int(np.argmin(np.linalg.norm(samples.points_m - point, axis=1)))
    assert np.linalg.norm(samples.points_m[nearest] - point) < 0.004
    facet = world.surface(samples).positions_m
    moved = [facet(s)[nearest] - facet(0.0)[nearest] for s in t[::40]]
    assert np.array(moved) == pytest.approx(along[::40], abs=3e-4)


# ------------------------------------------------------------------------------------------ scenario


def test_detector_section_has_defaults_and_unknown_keys_are_errors():
    scenario = Scenario()
    assert scenario.detector.model == "realistic"
    assert scenario.detector.rate_hz == pytest.approx(2.8)
    with pytest.raises(ConfigError, match=r"unknown key .detector\.frames_per_s."):
        scenario_from_dict({"detector": {"frames_per_s": 3.0}}, "x.json")
    with pytest.raises(ConfigError, match=r"detector\.rate_hz"):
        scenario_from_dict({"detector": {"rate_hz": 0.0}}, "x.json")


def test_ideal_model_is_the_template_projected():
    cam = camera({"model": "ideal"})
    pose = frontal(1.0)
    pixels, scores = cam.keypoints(0.0, pose)
    template, _ = cam.project(cam.world.keypoints_3d(0.0), pose)
    assert pixels[TORSO] == pytest.approx(template[TORSO], abs=1e-3)
    assert ((scores[TORSO] >= 0.75) & (scores[TORSO] <= 0.95)).all()
