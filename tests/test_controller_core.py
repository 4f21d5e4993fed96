"""The controller core against a synthetic chest and a simple kinematic arm (no simulator, no bus)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common.messages import (
    ArmCommand,
    ArmState,
    CameraInfo,
    ChestAnchor,
    ControllerState,
    Header,
)
from activevital.services.controller import law
from activevital.services.controller.core import Calibration, Controller, ControllerSettings
from activevital.services.controller.safety import WorkspaceBox

# cy = H/2 - 1 puts the paper's image centre (W/2, H/2 with y up) on the principal point.
CAMERA = CameraInfo(header=Header(stamp_ns=0), width=640, height=480, fx=600.0, fy=600.0, cx=320.0, cy=239.0)
MS = 1_000_000
ARM_TURN_RATE = math.radians(120.0)


class KinematicArm:
    """Straight-line moves at the commanded speed limit, angles at a fixed rate; reports motion."""

    def __init__(self, position, yaw=0.0, pitch=0.0, rate_rad_s=ARM_TURN_RATE):
        self.position = np.asarray(position, dtype=float)
        self.yaw, self.pitch = yaw, pitch
        self.target = self.position.copy()
        self.target_yaw, self.target_pitch = yaw, pitch
        self.speed_limit = 0.1
        self.rate = rate_rad_s
        self.speed = 0.0
        self.moving = False

    def command(self, command: ArmCommand) -> None:
        if command.stop:
            self.target = self.position.copy()
            self.target_yaw, self.target_pitch = self.yaw, self.pitch
            return
        self.target = np.asarray(command.position_m, dtype=float)
        self.target_yaw, self.target_pitch = command.yaw_rad, command.pitch_rad
        self.speed_limit = command.max_speed_m_s

    def advance(self, dt: float) -> None:
        delta = self.target - self.position
        distance = float(np.linalg.norm(delta))
        step = min(distance, self.speed_limit * dt)
        if distance > 0:
            self.position = self.position + delta * (step / distance)
        self.speed = step / dt
        turn = self.rate * dt
        dyaw = self.target_yaw - self.yaw
        dpitch = self.target_pitch - self.pitch
        self.yaw += max(-turn, min(turn, dyaw))
        self.pitch += max(-turn, min(turn, dpitch))
        self.moving = step > 1e-5 or abs(dyaw) > 1e-5 or abs(dpitch) > 1e-5

    def state(self, stamp_ns: int) -> ArmState:
        return ArmState(
            header=Header(stamp_ns=stamp_ns, frame_id="base"),
            position_m=tuple(self.position),
            yaw_rad=self.yaw,
            pitch_rad=self.pitch,
            speed_m_s=self.speed,
            moving=self.moving,
        )


def chest_in_mount(arm: KinematicArm, chest: np.ndarray) -> np.ndarray:
    return law.mount_rotation(arm.yaw, arm.pitch).T @ (chest - arm.position)


def see_chest(arm: KinematicArm, chest, normal, stamp_ns: int, offset=(0.0, 0.0, 0.0)) -> ChestAnchor:
    """A perfect vision: the chest point and outward normal (base frame) seen from the arm's pose."""
    rotation = law.mount_rotation(arm.yaw, arm.pitch)
    mount = rotation.T @ (np.asarray(chest) - arm.position)
    optical = law.OPTICAL_TO_MOUNT.T @ (mount - np.asarray(offset))
    normal_optical = law.OPTICAL_TO_MOUNT.T @ rotation.T @ np.asarray(normal)
    return ChestAnchor(
        header=Header(stamp_ns=stamp_ns, frame_id="camera_optical"),
        valid=True,
        u_px=CAMERA.cx + CAMERA.fx * optical[0] / optical[2],
        v_px=CAMERA.cy + CAMERA.fy * optical[1] / optical[2],
        depth_m=float(optical[2]),
        point_m=tuple(optical),
        normal=tuple(normal_optical),
        image_width=640,
        image_height=480,
    )


def facing_normal(subject_yaw_deg: float) -> np.ndarray:
    """Outward chest normal of a subject facing the robot (-x) turned by ``subject_yaw_deg`` about z."""
    a = math.radians(subject_yaw_deg)
    return np.array([-math.cos(a), -math.sin(a), 0.0])


def run_loop(controller, arm, chest, normal, seconds=6.0, offset=(0.0, 0.0, 0.0), anchors_until=None):
    """Camera and control at 15 Hz, arm at 50 Hz (as the simulator); returns per-step records."""
    records = []
    arm_dt_ns = 20 * MS
    camera_period_ns = round(1e9 / 15)
    next_camera = 0
    t = 0
    controller.on_arm_state(arm.state(0))
    while t <= seconds * 1e9:
        t += arm_dt_ns
        arm.advance(arm_dt_ns / 1e9)
        controller.on_arm_state(arm.state(t))
        if t >= next_camera:
            next_camera += camera_period_ns
            if anchors_until is None or t < anchors_until * 1e9:
                controller.on_anchor(see_chest(arm, chest, normal, t, offset))
            command, status = controller.step(t)
            if command is not None:
                arm.command(command)
            records.append((t, command, status, chest_in_mount(arm, np.asarray(chest))))
    return records


def overshoots(errors: list[float], band: float) -> int:
    """Times the error crosses from beyond +band to beyond -band or back."""
    count, side = 0, 0
    for e in errors:
        now = 1 if e > band else -1 if e < -band else 0
        if now and side and now != side:
            count += 1
        if now:
            side = now
    return count


# ---------------------------------------------------------------------------------------------- law


def test_paper_axes_and_error_signs():
    assert law.paper_y(0.0, 480) == 479.0
    assert law.image_centre(640, 480) == (320.0, 240.0)
    # Anchor 20 px right of and 10 px above the centre (v smaller means higher).
    e_x, e_y = law.pixel_error(340.0, 229.0, (320.0, 240.0), 480)
    assert (e_x, e_y) == (20.0, 10.0)
    assert (
        law.sign_command(6.0, 5.0) == 1
        and law.sign_command(-6.0, 5.0) == -1
        and law.sign_command(5.0, 5.0) == 0
    )


def test_default_dead_band_is_one_centimetre_with_a_five_pixel_floor():
    assert law.default_dead_band_px(600.0, 1.0) == pytest.approx(6.0)
    assert law.default_dead_band_px(600.0, 0.8) == pytest.approx(7.5)
    assert law.default_dead_band_px(600.0, 2.0) == 5.0


def test_paper_step_maps_pixels_to_metres_and_mount_axes():
    # e = (60, -30) px at D = 1 m, f = 600 px: 0.1 m right, 0.05 m down; depth 1.0 - 0.8 = 0.2 m forward.
    d_l, d_h, d_d = law.paper_step((60.0, -30.0), (6.0, 6.0), 1.0, 0.8, (600.0, 600.0), 0.01)
    assert (d_l, d_h, d_d) == pytest.approx((0.1, -0.05, 0.2))
    # Rightward is -y of the mount, upward +z, forward +x.
    assert law.mount_vector_from_paper(d_l, d_h, d_d) == pytest.approx([0.2, -0.1, -0.05])
    assert law.paper_step((5.0, -5.0), (6.0, 6.0), 0.805, 0.8, (600.0, 600.0), 0.01) == (0.0, 0.0, 0.0)


def test_mount_rotation_conventions():
    assert law.boresight(0.0, 0.0) == pytest.approx([1, 0, 0])
    assert law.boresight(math.pi / 2, 0.0) == pytest.approx([0, 1, 0])
    assert law.boresight(0.0, math.radians(30)) == pytest.approx([math.sqrt(3) / 2, 0, -0.5])
    yaw, pitch = law.yaw_pitch_of(np.array([1.0, 1.0, -math.sqrt(2.0)]))
    assert (math.degrees(yaw), math.degrees(pitch)) == pytest.approx((45.0, 45.0))
    # The optical x (right) is the mount's -y, optical y (down) its -z, optical z its +x.
    assert law.optical_to_mount(np.array([1.0, 2.0, 3.0]), (0.0, 0.0, 0.0)) == pytest.approx([3, -1, -2])


def test_boresight_pixel_removes_the_parallax_of_a_camera_offset():
    # Camera 5 cm left of the radar: the boresight runs 5 cm right of the camera, 30 px at 1 m, 60 px at 0.5 m.
    assert law.boresight_pixel(CAMERA, 1.0, None, (0.0, 0.05, 0.0)) == pytest.approx((350.0, 239.0))
    assert law.boresight_pixel(CAMERA, 0.5, None, (0.0, 0.05, 0.0)) == pytest.approx((380.0, 239.0))
    # A boresight direction 10 px down of the principal point, with no offset, is that pixel at any depth.
    assert law.boresight_pixel(CAMERA, 0.7, (320.0, 249.0), (0.0, 0.0, 0.0)) == pytest.approx((320.0, 249.0))


# -------------------------------------------------------------------------------------- closed loop


@pytest.mark.parametrize("orientation", ["translation", "normal"])
def test_translation_offsets_converge_to_hold_without_oscillation(orientation):
    chest = np.array([1.1, 0.25, 1.05])
    arm = KinematicArm([0.0, 0.0, 1.2])
    controller = Controller(ControllerSettings(orientation=orientation), CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(0.0))
    states = [r[2].state for r in records]
    assert states[0] in (ControllerState.APPROACH, ControllerState.ALIGN)
    assert states[-1] is ControllerState.HOLD
    hold_at = next(r[0] for r in records if r[2].state is ControllerState.HOLD)
    assert hold_at < 3e9
    final = records[-1][3]
    assert abs(final[1]) < 0.01 and abs(final[2]) < 0.01 and abs(final[0] - 0.8) < 0.01
    for axis, band in ((0, 0.01), (1, 0.01), (2, 0.01)):
        target = 0.8 if axis == 0 else 0.0
        assert overshoots([r[3][axis] - target for r in records], band) <= 1
    # No command is sent in hold.
    assert all(r[1] is None for r in records if r[2].state is ControllerState.HOLD)


def test_normal_orientation_turns_to_the_chest_normal_and_translation_does_not():
    chest = np.array([1.0, 0.0, 1.2])
    normal = facing_normal(30.0)
    results = {}
    for orientation in ("normal", "translation"):
        arm = KinematicArm([0.0, 0.0, 1.2])
        controller = Controller(ControllerSettings(orientation=orientation), CAMERA)
        records = run_loop(controller, arm, chest, normal)
        assert records[-1][2].state is ControllerState.HOLD
        boresight = law.boresight(arm.yaw, arm.pitch)
        results[orientation] = law.angle_between_deg(boresight, -normal)
        assert records[-1][2].incidence_deg == pytest.approx(results[orientation], abs=0.5)
        assert abs(records[-1][3][1]) < 0.01 and abs(records[-1][3][0] - 0.8) < 0.01
    assert results["normal"] < 3.0
    assert results["translation"] == pytest.approx(30.0, abs=0.5)


def test_yaw_range_makes_an_orbit_to_the_nearest_reachable_direction():
    chest = np.array([1.0, 0.0, 1.2])
    arm = KinematicArm([0.0, 0.0, 1.2])
    settings = ControllerSettings(yaw_range_rad=math.radians(20.0))
    controller = Controller(settings, CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(35.0))
    assert records[-1][2].state is ControllerState.HOLD
    assert math.degrees(arm.yaw) == pytest.approx(20.0, abs=1.5)
    # Still looking at the chest from D_ref, on the circle around it.
    assert abs(records[-1][3][1]) < 0.01 and abs(records[-1][3][0] - 0.8) < 0.01
    assert any("yaw_range" in r[2].clipped for r in records)


def test_calibration_centres_the_radar_not_the_camera():
    chest = np.array([1.0, 0.1, 1.2])
    offset = (0.0, 0.06, 0.0)  # camera 6 cm left of the radar
    arm = KinematicArm([0.0, 0.0, 1.2])
    settings = ControllerSettings(orientation="translation", calibration=Calibration(camera_offset_m=offset))
    controller = Controller(settings, CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(0.0), offset=offset)
    assert records[-1][2].state is ControllerState.HOLD
    assert abs(records[-1][3][1]) < 0.01  # radar boresight on the chest
    uncalibrated = KinematicArm([0.0, 0.0, 1.2])
    run_loop(
        Controller(ControllerSettings(orientation="translation"), CAMERA),
        uncalibrated,
        chest,
        facing_normal(0.0),
        offset=offset,
    )
    assert chest_in_mount(uncalibrated, chest)[1] == pytest.approx(0.06, abs=0.012)


def test_hold_gives_way_to_realign_only_after_the_drift_lasts():
    chest = np.array([1.0, 0.0, 1.2])
    arm = KinematicArm([0.2, 0.0, 1.2])
    settings = ControllerSettings(realign_after_s=1.0)
    controller = Controller(settings, CAMERA)
    run_loop(controller, arm, chest, facing_normal(0.0), seconds=3.0)
    assert controller.state is ControllerState.HOLD
    # The person moves 8 cm to the left: beyond anchor_jump_m, so the average restarts at once.
    moved = chest + np.array([0.0, 0.08, 0.0])
    t0 = 3_020 * MS
    states = []
    for k in range(60):
        t = t0 + k * round(1e9 / 15)
        arm.advance(1 / 15)
        controller.on_arm_state(arm.state(t))
        controller.on_anchor(see_chest(arm, moved, facing_normal(0.0), t))
        command, status = controller.step(t)
        if command is not None:
            arm.command(command)
        states.append((t - t0, status.state))
    first_realign = next(dt for dt, s in states if s is ControllerState.REALIGN)
    assert 0.95e9 <= first_realign <= 1.1e9
    assert all(s is ControllerState.HOLD for dt, s in states if dt < 0.95e9)
    assert states[-1][1] is ControllerState.HOLD
    assert abs(chest_in_mount(arm, moved)[1]) < 0.01


def _hold_then_shift(settings: ControllerSettings, shift_m: float, seconds: float = 3.0):
    """Hold on a chest, then see it ``shift_m`` to the left for ``seconds``: the states and the arm."""
    chest = np.array([1.0, 0.0, 1.2])
    arm = KinematicArm([0.2, 0.0, 1.2])
    controller = Controller(settings, CAMERA)
    run_loop(controller, arm, chest, facing_normal(0.0), seconds=3.0)
    assert controller.state is ControllerState.HOLD
    moved = chest + np.array([0.0, shift_m, 0.0])
    t0 = 3_020 * MS
    states = []
    for k in range(round(seconds * 15)):
        t = t0 + k * round(1e9 / 15)
        arm.advance(1 / 15)
        controller.on_arm_state(arm.state(t))
        controller.on_anchor(see_chest(arm, moved, facing_normal(0.0), t))
        command, status = controller.step(t)
        if command is not None:
            arm.command(command)
        states.append(status.state)
    return states, chest_in_mount(arm, moved)


def test_hold_keeps_the_arm_still_for_a_drift_inside_the_wider_hold_band():
    # The dead band is 1 cm at 0.8 m (600 px focal length); a 1.5 cm drift is inside twice that.
    states, _ = _hold_then_shift(ControllerSettings(realign_after_s=1.0), 0.015)
    assert all(s is ControllerState.HOLD for s in states)
    # Without the hysteresis the same drift moves the arm once it has lasted a second.
    states, seen = _hold_then_shift(ControllerSettings(realign_after_s=1.0, hold_band_factor=1.0), 0.015)
    assert ControllerState.REALIGN in states
    assert abs(seen[1]) < 0.01
    # Beyond the hold band the arm realigns, and into the narrow band, not the wide one.
    states, seen = _hold_then_shift(ControllerSettings(realign_after_s=1.0), 0.025)
    assert ControllerState.REALIGN in states and states[-1] is ControllerState.HOLD
    assert abs(seen[1]) < 0.01


def test_stale_anchor_stops_the_arm_and_reports_lost():
    chest = np.array([1.2, 0.3, 1.2])
    arm = KinematicArm([0.0, 0.0, 1.2])
    # A fast keypoint model (15 Hz, no latency): the 0.5 s floor of the staleness bound decides.
    settings = ControllerSettings(anchor_max_age_s=0.5, anchor_rate_hz=15.0, anchor_latency_s=0.0)
    controller = Controller(settings, CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(0.0), seconds=1.5, anchors_until=0.4)
    lost = [r for r in records if r[2].state is ControllerState.LOST]
    assert lost, "the controller never noticed the missing anchor"
    first_lost = lost[0][0]
    assert 0.85e9 <= first_lost <= 1.0e9
    assert all(r[1] is not None and r[1].stop for r in lost)
    assert not arm.moving
    assert all(r[1] is None or r[1].stop for r in records if r[0] > 0.45e9)


def test_no_camera_or_arm_means_idle_and_no_anchor_means_acquire():
    controller = Controller(ControllerSettings())
    command, status = controller.step(10)
    assert command is None and status.state is ControllerState.IDLE
    controller.set_camera_info(CAMERA)
    controller.on_arm_state(KinematicArm([0, 0, 1]).state(5))
    command, status = controller.step(20)
    assert command is None and status.state is ControllerState.ACQUIRE
    invalid = ChestAnchor(
        header=Header(stamp_ns=30), valid=False, u_px=0, v_px=0, image_width=640, image_height=480
    )
    controller.on_anchor(invalid)
    assert controller.step(40)[1].state is ControllerState.ACQUIRE and controller.invalid_anchors == 1


def test_static_never_moves_but_publishes_status():
    chest = np.array([1.0, 0.2, 1.2])
    arm = KinematicArm([0.0, 0.0, 1.2])
    records = run_loop(
        Controller(ControllerSettings(paradigm="static"), CAMERA), arm, chest, facing_normal(0.0), 1.0
    )
    assert all(r[1] is None for r in records)
    assert records[-1][2].state is ControllerState.HOLD and records[-1][2].paradigm == "static"
    assert records[-1][2].lateral_error_m == pytest.approx(0.2)
    assert np.allclose(arm.position, [0.0, 0.0, 1.2])


def test_proximity_only_approaches_along_the_boresight():
    chest = np.array([1.2, 0.2, 1.1])
    arm = KinematicArm([0.0, 0.0, 1.2])
    controller = Controller(ControllerSettings(paradigm="proximity"), CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(30.0), seconds=5.0)
    assert records[-1][2].state is ControllerState.HOLD
    assert arm.position[0] == pytest.approx(0.6, abs=0.011)
    assert arm.position[1:] == pytest.approx([0.0, 1.2], abs=1e-6)
    assert arm.yaw == 0.0 and arm.pitch == 0.0


# ------------------------------------------------------------------------------------------- safety


def one_step(settings, arm, chest, normal=None):
    controller = Controller(settings, CAMERA)
    controller.on_arm_state(arm.state(0))
    controller.on_anchor(see_chest(arm, chest, facing_normal(0.0) if normal is None else normal, 0))
    return controller.step(1)


def test_max_step_clips_a_long_move():
    arm = KinematicArm([0.0, 0.0, 1.2])
    command, status = one_step(ControllerSettings(max_step_m=0.05), arm, np.array([1.3, 0.3, 1.2]))
    assert np.linalg.norm(np.asarray(command.position_m) - arm.position) == pytest.approx(0.05)
    assert "step" in status.clipped


def test_workspace_box_clips_the_target():
    box = WorkspaceBox(min_m=(-0.5, -0.02, 0.3), max_m=(1.5, 1.0, 1.8))
    arm = KinematicArm([0.0, 0.0, 1.2])
    command, status = one_step(ControllerSettings(workspace=box), arm, np.array([0.85, -0.3, 1.2]))
    assert command.position_m[1] == pytest.approx(-0.02)
    assert "workspace" in status.clipped


def test_min_standoff_keeps_the_radar_away_from_the_chest():
    chest = np.array([0.45, 0.0, 1.2])
    arm = KinematicArm([0.0, 0.0, 1.2])
    settings = ControllerSettings(d_ref_m=0.2, min_standoff_m=0.4, max_step_m=0.5)
    command, status = one_step(settings, arm, chest)
    assert np.linalg.norm(np.asarray(command.position_m) - chest) == pytest.approx(0.4)
    assert "standoff" in status.clipped
    # Closed loop: it never comes closer than the standoff.
    arm = KinematicArm([0.0, 0.0, 1.2])
    records = run_loop(Controller(settings, CAMERA), arm, chest, facing_normal(0.0), seconds=2.0)
    assert min(r[3][0] for r in records) >= 0.4 - 1e-6


def test_speed_and_acceleration_limits_shape_the_commanded_speed():
    arm = KinematicArm([0.0, 0.0, 1.2])
    # From rest: at most max_accel * period = 1.0 / 15 m/s.
    command, status = one_step(ControllerSettings(), arm, np.array([1.3, 0.3, 1.2]))
    assert command.max_speed_m_s == pytest.approx(1.0 / 15.0)
    assert "accel" in status.clipped
    # At speed: capped at max_speed.
    arm.speed = 0.35
    command, status = one_step(ControllerSettings(max_speed_m_s=0.3), arm, np.array([1.3, 0.3, 1.2]))
    assert command.max_speed_m_s == pytest.approx(0.3)
    assert "speed" in status.clipped


def test_speed_limit_falls_near_the_person():
    settings = ControllerSettings(
        max_speed_m_s=0.5, near_speed_m_s=0.2, near_person_m=0.6, max_accel_m_s2=100.0
    )
    far = KinematicArm([0.0, 0.0, 1.2])
    far.speed = 0.5
    command, _ = one_step(settings, far, np.array([1.6, 0.4, 1.2]))
    assert command.max_speed_m_s == pytest.approx(0.5)
    near = KinematicArm([0.9, 0.0, 1.2])
    near.speed = 0.5
    command, status = one_step(settings, near, np.array([1.3, 0.1, 1.2]))
    assert command.max_speed_m_s == pytest.approx(0.2)
    assert "speed" in status.clipped


def test_yaw_rate_limit_clips_a_large_turn():
    arm = KinematicArm([0.0, 0.0, 1.2])
    settings = ControllerSettings(max_yaw_rate_rad_s=math.radians(30.0))
    command, status = one_step(settings, arm, np.array([1.0, 0.0, 1.2]), facing_normal(40.0))
    assert math.degrees(command.yaw_rad) == pytest.approx(2.0)
    assert "yaw_rate" in status.clipped


def test_workspace_limit_makes_the_orbit_stop_at_its_edge():
    # Facing 30 degrees away, the full orbit would put the radar at y = -0.3 - 0.8 sin 30 = -0.7;
    # with the box ending at y = -0.62 the nearest reachable view is sin(theta) = 0.32 / 0.8: 23.6 degrees.
    chest = np.array([1.0, -0.3, 1.2])
    box = WorkspaceBox(min_m=(-0.5, -0.62, 0.3), max_m=(1.5, 1.0, 1.8))
    arm = KinematicArm([0.0, 0.0, 1.2])
    controller = Controller(ControllerSettings(workspace=box), CAMERA)
    records = run_loop(controller, arm, chest, facing_normal(30.0))
    assert records[-1][2].state is ControllerState.HOLD
    assert math.degrees(arm.yaw) == pytest.approx(math.degrees(math.asin(0.32 / 0.8)), abs=1.5)
    assert arm.position[1] >= -0.62 - 1e-9
    assert abs(records[-1][3][1]) < 0.01 and abs(records[-1][3][0] - 0.8) < 0.01
    assert any("workspace" in r[2].clipped for r in records)


def test_an_estopped_arm_gets_no_commands():
    arm = KinematicArm([0.0, 0.0, 1.2])
    controller = Controller(ControllerSettings(), CAMERA)
    controller.on_arm_state(arm.state(0).model_copy(update={"estopped": True}))
    controller.on_anchor(see_chest(arm, np.array([1.2, 0.2, 1.2]), facing_normal(0.0), 0))
    command, status = controller.step(1)
    assert command is None and status.state is ControllerState.APPROACH and not status.arm_moving


# ------------------------------------------------------------------------------- slow keypoint model


class _Snapshot:
    """The arm's pose at one instant, for an anchor computed from an image taken then."""

    def __init__(self, arm: KinematicArm) -> None:
        self.position, self.yaw, self.pitch = arm.position.copy(), arm.yaw, arm.pitch


def run_slow_vision(controller, arm, chest, normal, seconds, rate_hz, latency_s, gap_s=None):
    """Arm at 50 Hz, controller ticks at 10 Hz; anchors at ``rate_hz`` that arrive ``latency_s`` after
    their image (stamped with the image time, seen from the arm's pose then). ``gap_s``: (start, end)
    of an interval in which no image yields an anchor."""
    records = []
    arm_dt_ns = 20 * MS
    period_ns = round(1e9 / rate_hz)
    latency_ns = round(latency_s * 1e9)
    poses: dict[int, _Snapshot] = {}
    pending: list[tuple[int, ChestAnchor]] = []
    next_image, next_tick, t = 0, 0, 0
    controller.on_arm_state(arm.state(0))
    while t <= seconds * 1e9:
        t += arm_dt_ns
        arm.advance(arm_dt_ns / 1e9)
        controller.on_arm_state(arm.state(t))
        poses[t] = _Snapshot(arm)
        if t >= next_image:
            next_image += period_ns
            if gap_s is None or not gap_s[0] * 1e9 <= t < gap_s[1] * 1e9:
                pending.append((t + latency_ns, see_chest(poses[t], chest, normal, t)))  # type: ignore[arg-type]
        stepped = False
        while pending and pending[0][0] <= t:
            controller.on_anchor(pending.pop(0)[1])
            stepped = True
        if stepped or t >= next_tick:
            next_tick = t + 100 * MS
            command, status = controller.step(t)
            if command is not None:
                arm.command(command)
            records.append((t, status.state))
    return records


SLOW_VISION = {"anchor_rate_hz": 3.0, "anchor_latency_s": 0.3}


def test_anchors_at_3_hz_and_300_ms_old_reach_and_keep_hold():
    chest = np.array([1.1, 0.15, 1.25])
    arm = KinematicArm([0.0, 0.0, 1.2])
    controller = Controller(ControllerSettings(**SLOW_VISION), CAMERA)
    records = run_slow_vision(controller, arm, chest, facing_normal(20.0), 12.0, 3.0, 0.3)
    first_hold = next((t for t, state in records if state is ControllerState.HOLD), None)
    assert first_hold is not None and first_hold < 8e9, "never reached hold with slow anchors"
    after = [state for t, state in records if t >= first_hold]
    assert ControllerState.LOST not in [state for _, state in records]
    assert all(state is ControllerState.HOLD for state in after), set(after)
    assert abs(chest_in_mount(arm, chest)[1]) < 0.01


def test_the_same_slow_anchors_were_lost_under_a_fixed_half_second_bound():
    # The bug this guards against: the newest anchor is up to latency + one period (0.63 s) old.
    chest = np.array([1.1, 0.15, 1.25])
    controller = Controller(ControllerSettings(anchor_rate_hz=15.0, anchor_latency_s=0.0), CAMERA)
    records = run_slow_vision(
        controller, KinematicArm([0.0, 0.0, 1.2]), chest, facing_normal(0.0), 6.0, 3.0, 0.3
    )
    assert ControllerState.LOST in [state for _, state in records]


def test_a_real_loss_of_slow_anchors_still_goes_to_lost_and_resumes_hold():
    chest = np.array([1.0, 0.05, 1.2])
    arm = KinematicArm([0.1, 0.0, 1.2])
    controller = Controller(ControllerSettings(**SLOW_VISION), CAMERA)
    # Aligned and holding by 8 s; then no anchor from 8 s to 13 s (fifteen periods).
    records = run_slow_vision(controller, arm, chest, facing_normal(0.0), 16.0, 3.0, 0.3, gap_s=(8.0, 13.0))
    states = dict(records)
    assert states[max(t for t in states if t < 8.2e9)] is ControllerState.HOLD
    lost = [t for t, state in records if state is ControllerState.LOST]
    assert lost, "no anchor for fifteen periods never read as lost"
    # The last anchor before the gap is stamped just before 8 s; holding, lost hold_lost_after_s (3 s)
    # after it, not latency + 3 periods (1.3 s) as while the arm moves.
    assert 10.6e9 <= lost[0] <= 11.2e9
    assert all(10.6e9 <= t <= 13.5e9 for t in lost)
    # Back, the subject has not moved: hold again on the first aligned anchor, no re-alignment.
    after = [state for t, state in records if t > lost[-1]]
    assert after and all(state is ControllerState.HOLD for state in after), set(after)


def test_an_occlusion_of_two_seconds_in_hold_is_not_a_loss():
    # The detector model's occlusions of a torso keypoint last 0.5-2 s (sim/detector.py): no valid
    # anchor from 8 s to 10 s. Holding, the arm is still and the radar measures on.
    def states_with(**settings):
        controller = Controller(ControllerSettings(**SLOW_VISION, **settings), CAMERA)
        arm = KinematicArm([0.1, 0.0, 1.2])
        chest = np.array([1.0, 0.05, 1.2])
        return run_slow_vision(controller, arm, chest, facing_normal(0.0), 13.0, 3.0, 0.3, gap_s=(8.0, 10.0))

    records = states_with()
    assert [s for t, s in records if t < 8.2e9][-1] is ControllerState.HOLD
    assert all(s is ControllerState.HOLD for t, s in records if t >= 8.2e9), {s for _, s in records}
    # The same gap while holding with the bound of a moving arm would have read as lost.
    records = states_with(hold_lost_after_s=0.5)
    assert ControllerState.LOST in [s for t, s in records if t >= 8.2e9]
