"""The whole controller step as one pure class: chest anchors and arm states in, arm commands out.

:class:`Controller` receives the latest :class:`~activevital.common.messages.ChestAnchor`,
:class:`~activevital.common.messages.ArmState` and :class:`~activevital.common.messages.CameraInfo`
and, once per control step at sensor time ``now_ns``, returns the command to publish and the
:class:`~activevital.common.messages.ControllerStatus`. It reads stamps only, never a clock, so a
replay or a faster-than-real-time simulation steps it exactly as the live service does.

One step:

1. the anchor is measured in the pose the arm had when the image was taken (arm states are kept
   for a second and interpolated at the anchor's stamp), so a command issued while the arm still
   moves refers to a consistent chest position; the chest point and normal are averaged in the base
   frame over ``anchor_average_s`` (keypoint noise, not the person, moves them between frames) and
   projected back into the latest image, where the law reads its pixel error [A];
2. the *desired* mount pose is computed by the paradigm's law: the paper's pixel law [P]
   (``orientation="translation"``), or the chest point and normal (``orientation="normal"``):
   boresight anti-parallel to the normal, the mount on the sphere of radius ``D_ref`` around the
   chest point, the view direction clipped to the yaw/pitch range (an orbit around the chest to the
   nearest reachable direction) [A];
3. the command goes ``step_gain`` of the way from the measured pose to the desired pose [A], then
   the safety layer clips it (workspace, standoff, step, angle rates, speed, acceleration) and
   lists each limit that bound.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from activevital.common.messages import (
    ArmCommand,
    ArmState,
    CameraInfo,
    ChestAnchor,
    ControllerState,
    ControllerStatus,
    Header,
    Vec3,
)

from . import law, safety
from .states import MOVING_STATES, AlignmentStateMachine


class Calibration(BaseModel):
    """Where the radar looks relative to the camera [A: measured per robot with a corner reflector]."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    boresight_px: tuple[float, float] | None = Field(
        default=None,
        description="[px] OpenCV (u, v) of the radar boresight direction (vanishing point); None: parallel to the optical axis",
    )
    camera_offset_m: Vec3 = Field(
        default=(0.0, 0.0, 0.0),
        description="[m] camera optical centre relative to the radar, mount frame (x fwd, y left, z up)",
    )


class ControllerSettings(BaseModel):
    """Everything the controller core needs; each default is tagged [P] paper or [A] assumption."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    paradigm: Literal["static", "proximity", "active"] = Field(
        default="active",
        description="[enum] static never moves, proximity approaches only, active aligns [P]",
    )
    orientation: Literal["normal", "translation"] = Field(
        default="normal",
        description="[enum] normal: turn the boresight to the chest normal [A]; translation: the paper's law only [P]",
    )
    d_ref_m: float = Field(
        default=0.8, gt=0, description="[m] D_ref, radar-to-chest sensing distance [A] (dsp-and-sim.md 1.2)"
    )
    proximity_distance_m: float = Field(
        default=0.6,
        gt=0,
        description="[m] standoff the proximity paradigm approaches to [A] (dsp-and-sim.md 3.5)",
    )
    deadband_px: float | None = Field(
        default=None,
        gt=0,
        description="[px] dead band delta_x = delta_y [P]; None: max(5 px, f 1 cm / D) [A]",
    )
    depth_deadband_m: float = Field(default=0.01, gt=0, description="[m] |D_t - D_ref| left unregulated [A]")
    angle_deadband_deg: float = Field(
        default=3.0,
        gt=0,
        description="[deg] boresight-to-target-direction angle left uncorrected (normal mode) [A]",
    )
    step_gain: float = Field(
        default=0.8, gt=0, le=1, description="[-] fraction of the error commanded per step [A]"
    )
    max_step_m: float = Field(default=0.10, gt=0, description="[m] longest translation per command [A]")
    approach_band_m: float = Field(
        default=0.10,
        gt=0,
        description="[m] a desired move longer than this is 'approach', shorter 'align' [A]",
    )
    hold_band_factor: float = Field(
        default=2.0,
        ge=1.0,
        description="[-] while holding (and through a loss of the anchor that interrupted a hold), every "
        "dead band is this many times wider: hysteresis, so sway and keypoint noise do not move the arm "
        "[A, V on development seeds 1000 and 1100]",
    )
    settle_anchors: int = Field(
        default=2, ge=1, description="[-] consecutive aligned anchors before hold [A]"
    )
    realign_after_s: float = Field(
        default=1.0, ge=0, description="[s] time outside the dead band before hold gives way to realign [A]"
    )
    anchor_max_age_s: float = Field(
        default=0.5,
        gt=0,
        description="[s] an anchor is never stale younger than this (the floor of the staleness bound) [A]",
    )
    anchor_rate_hz: float = Field(
        default=2.8,
        gt=0,
        description="[Hz] expected rate of valid chest anchors: the keypoint model's frame rate on the "
        "vision computer; default ViTPose-B on one CPU core (benchmarks/vitpose_perf.py; ViTPose-S 7.8) [A]",
    )
    anchor_latency_s: float = Field(
        default=0.357,
        ge=0,
        description="[s] expected age of an anchor when it arrives (image to anchor on the bus); default "
        "one ViTPose-B frame on one CPU core, 1 / 2.8 Hz [A]",
    )
    lost_after_periods: float = Field(
        default=3.0,
        ge=1,
        description="[-] expected anchor periods without a new anchor, beyond its latency, before lost [A]",
    )
    hold_lost_after_s: float = Field(
        default=3.0,
        gt=0,
        description="[s] while holding, the age of the newest valid anchor before lost, when longer than "
        "the staleness bound of a moving arm: the arm is still and the radar measures on, so a torso "
        "keypoint occluded for 0.5-2 s does not flap hold to lost [A]",
    )
    anchor_average_s: float = Field(
        default=0.3,
        ge=0,
        description="[s] chest point and normal averaged in the base frame over this window before the law; 0: none [A]",
    )
    anchor_jump_m: float = Field(
        default=0.05,
        gt=0,
        description="[m] a chest point this far from the average restarts it (the person moved) [A]",
    )
    control_period_s: float = Field(
        default=1.0 / 15.0, gt=0, description="[s] nominal time between steps [A]"
    )
    workspace: safety.WorkspaceBox = Field(
        default_factory=safety.WorkspaceBox, description="[m] reachable box [A]"
    )
    min_standoff_m: float = Field(
        default=0.4, ge=0, description="[m] closest approach of the radar to the chest [A]"
    )
    max_speed_m_s: float = Field(default=0.4, gt=0, description="[m/s] translational speed limit [A]")
    near_person_m: float = Field(
        default=0.6,
        gt=0,
        description="[m] closer than this to the chest the speed limit falls to near_speed_m_s: speed and "
        "separation monitoring in the spirit of ISO/TS 15066 [A]",
    )
    near_speed_m_s: float = Field(
        default=0.25, gt=0, description="[m/s] translational speed limit near the person [A]"
    )
    max_accel_m_s2: float = Field(
        default=1.0, gt=0, description="[m/s^2] translational acceleration limit [A]"
    )
    max_yaw_rate_rad_s: float = Field(
        default=math.radians(60.0), gt=0, description="[rad/s] yaw rate limit [A]"
    )
    max_pitch_rate_rad_s: float = Field(
        default=math.radians(45.0), gt=0, description="[rad/s] pitch rate limit [A]"
    )
    yaw_range_rad: float = Field(
        default=math.radians(60.0), gt=0, description="[rad] |yaw| reachable by the mount [A]"
    )
    pitch_range_rad: float = Field(
        default=math.radians(30.0), gt=0, description="[rad] |pitch| reachable by the mount [A]"
    )
    calibration: Calibration | None = Field(
        default=None,
        description="[-] radar boresight pixel and camera offset; None: the paper's image centre [P]",
    )


@dataclass
class AnchorEvaluation:
    """What one chest anchor says, in the pose the arm had when its image was taken."""

    stamp_ns: int
    error_px: tuple[float, float]
    lateral_error_m: float
    vertical_error_m: float
    depth_error_m: float
    incidence_deg: float | None
    aligned: bool
    chest_point_base: np.ndarray
    desired_position: np.ndarray
    desired_yaw_rad: float
    desired_pitch_rad: float
    clipped: list[str] = field(default_factory=list)


@dataclass
class _Pose:
    position: np.ndarray
    yaw_rad: float
    pitch_rad: float


class Controller:
    """The controller core: call the ``on_*`` methods with messages, then :meth:`step` each period.

    Parameters
    ----------
    settings
        The controller settings.
    camera
        Colour camera intrinsics, if already known; :meth:`set_camera_info` sets them later.
    """

    ARM_HISTORY_NS = 1_000_000_000

    def __init__(self, settings: ControllerSettings, camera: CameraInfo | None = None) -> None:
        self.settings = settings
        self._camera = camera
        self._machine = AlignmentStateMachine(settings.settle_anchors, settings.realign_after_s)
        self._arm_history: deque[ArmState] = deque()
        self._pending_anchor: ChestAnchor | None = None
        self._last_valid_stamp_ns: int | None = None
        self._anchor_intervals_ns: deque[int] = deque(maxlen=5)
        self._evaluation: AnchorEvaluation | None = None
        self._chest_history: deque[tuple[int, np.ndarray, np.ndarray | None]] = deque()
        self._command_seq = 0
        self._status_seq = 0
        self.first_valid_anchor_ns: int | None = None
        self.invalid_anchors = 0

    @property
    def state(self) -> ControllerState:
        """The current alignment state."""
        return self._machine.state

    @property
    def stale_after_ns(self) -> int:
        """[ns] age of the newest valid anchor beyond which it is stale (lost).

        Judged against the expected anchor stream, not a fixed age: an anchor arrives
        ``anchor_latency_s`` old and the next one ``1 / anchor_rate_hz`` later, so the newest anchor is
        normally up to latency + one period old. Stale means ``lost_after_periods`` periods went by
        without one; ``anchor_max_age_s`` is the floor. With 3 Hz anchors 0.3 s old, a fixed 0.5 s
        bound declared every anchor lost before the next arrived.
        """
        s = self.settings
        expected = s.anchor_latency_s + s.lost_after_periods / s.anchor_rate_hz
        return round(max(s.anchor_max_age_s, expected) * 1e9)

    @property
    def transitions(self) -> list[tuple[int, ControllerState, ControllerState]]:
        """The last state changes as (stamp_ns, from, to)."""
        return list(self._machine.transitions)

    def set_camera_info(self, info: CameraInfo) -> None:
        """Use new camera intrinsics from now on."""
        self._camera = info

    def on_anchor(self, anchor: ChestAnchor) -> None:
        """Take a chest anchor; invalid ones (or ones without depth) are counted and do not refresh."""
        if not anchor.valid or anchor.depth_m is None or anchor.depth_m <= 0:
            self.invalid_anchors += 1
            return
        stamp = anchor.header.stamp_ns
        if self._last_valid_stamp_ns is not None and stamp <= self._last_valid_stamp_ns:
            return
        if self._last_valid_stamp_ns is not None:
            self._anchor_intervals_ns.append(stamp - self._last_valid_stamp_ns)
        self._last_valid_stamp_ns = stamp
        if self.first_valid_anchor_ns is None:
            self.first_valid_anchor_ns = stamp
        self._pending_anchor = anchor

    def on_arm_state(self, state: ArmState) -> None:
        """Take an arm state; the last second of them is kept to look poses up at image stamps."""
        if self._arm_history and state.header.stamp_ns < self._arm_history[-1].header.stamp_ns:
            return
        self._arm_history.append(state)
        horizon = state.header.stamp_ns - self.ARM_HISTORY_NS
        while len(self._arm_history) > 2 and self._arm_history[1].header.stamp_ns <= horizon:
            self._arm_history.popleft()

    def step(self, now_ns: int) -> tuple[ArmCommand | None, ControllerStatus]:
        """One control step at sensor time ``now_ns``.

        Returns
        -------
        command, status
            The command to publish (None: nothing to send; ``stop=True`` when the anchor is stale
            and the arm may move), and the step's status.
        """
        if now_ns < 0:
            raise ValueError(f"now_ns must be non-negative, got {now_ns}")
        s = self.settings
        arm = self._arm_history[-1] if self._arm_history else None
        ready = self._camera is not None and arm is not None
        stale_after_ns = self.stale_after_ns
        if self._machine.state is ControllerState.HOLD:
            stale_after_ns = max(stale_after_ns, round(s.hold_lost_after_s * 1e9))
        fresh = self._last_valid_stamp_ns is not None and now_ns - self._last_valid_stamp_ns <= stale_after_ns
        new_anchor = False
        if ready and fresh and self._pending_anchor is not None:
            assert arm is not None
            self._evaluation = self._evaluate(self._pending_anchor, arm)
            self._pending_anchor = None
            new_anchor = True
        evaluation = self._evaluation if fresh else None
        previous = self.state
        far = evaluation is not None and self._is_far(evaluation, arm)
        state = self._machine.update(
            now_ns,
            ready=ready,
            anchor_fresh=fresh,
            anchor_ever_valid=self.first_valid_anchor_ns is not None,
            new_anchor=new_anchor,
            aligned=evaluation is not None and evaluation.aligned,
            far=far,
            arm_settled=arm is not None and not arm.moving,
            moves=s.paradigm != "static",
        )
        command: ArmCommand | None = None
        clipped: list[str] = []
        if arm is not None and s.paradigm != "static" and not arm.estopped:
            if state in (ControllerState.LOST, ControllerState.ACQUIRE):
                # Lost: stop on every step (a dropped stop must not leave the arm moving); acquire:
                # only if something may still move.
                if state is ControllerState.LOST or arm.moving or previous in MOVING_STATES:
                    command = self._stop_command(now_ns, arm)
            elif self._machine.moving and new_anchor and evaluation is not None and not evaluation.aligned:
                command, clipped = self._move_command(now_ns, arm, evaluation)
        moving = (command is not None and not command.stop) or (arm is not None and arm.moving)
        status = ControllerStatus(
            header=Header(stamp_ns=now_ns, frame_id="radar", seq=self._status_seq),
            state=state,
            paradigm=s.paradigm,
            error_px=evaluation.error_px if evaluation else None,
            lateral_error_m=evaluation.lateral_error_m if evaluation else None,
            vertical_error_m=evaluation.vertical_error_m if evaluation else None,
            depth_error_m=evaluation.depth_error_m if evaluation else None,
            incidence_deg=evaluation.incidence_deg if evaluation else None,
            aligned=bool(evaluation and evaluation.aligned),
            arm_moving=moving,
            clipped=clipped,
        )
        self._status_seq += 1
        return command, status

    # ----------------------------------------------------------------------------------------------

    def _pose_at(self, stamp_ns: int) -> _Pose:
        """The arm pose at ``stamp_ns``, linearly interpolated between the states around it."""
        history = self._arm_history
        before = history[0]
        after = history[-1]
        for state in history:
            if state.header.stamp_ns <= stamp_ns:
                before = state
            else:
                after = state
                break
        t0, t1 = before.header.stamp_ns, after.header.stamp_ns
        w = 0.0 if t1 <= t0 else min(1.0, max(0.0, (stamp_ns - t0) / (t1 - t0)))
        p0, p1 = np.asarray(before.position_m), np.asarray(after.position_m)
        return _Pose(
            position=p0 + w * (p1 - p0),
            yaw_rad=before.yaw_rad + w * (after.yaw_rad - before.yaw_rad),
            pitch_rad=before.pitch_rad + w * (after.pitch_rad - before.pitch_rad),
        )

    def _evaluate(self, anchor: ChestAnchor, arm: ArmState) -> AnchorEvaluation:
        s = self.settings
        camera = self._camera
        assert camera is not None and anchor.depth_m is not None
        calibration = s.calibration or Calibration()
        offset = np.asarray(calibration.camera_offset_m, dtype=float)
        depth = float(anchor.depth_m)
        pose = self._pose_at(anchor.header.stamp_ns)
        rotation = law.mount_rotation(pose.yaw_rad, pose.pitch_rad)

        measured_optical = (
            np.asarray(anchor.point_m, dtype=float)
            if anchor.point_m is not None
            else law.back_project(camera, anchor.u_px, anchor.v_px, depth)
        )
        measured_normal = (
            rotation @ (law.OPTICAL_TO_MOUNT @ np.asarray(anchor.normal, dtype=float))
            if anchor.normal is not None
            else None
        )
        measured_base = pose.position + rotation @ law.optical_to_mount(
            measured_optical, calibration.camera_offset_m
        )
        chest_base, normal_base = self._average_chest(anchor.header.stamp_ns, measured_base, measured_normal)
        chest_mount = rotation.T @ (chest_base - pose.position)
        point_optical = law.OPTICAL_TO_MOUNT.T @ (chest_mount - offset)
        depth = float(point_optical[2])
        if depth <= 0:
            depth = float(anchor.depth_m)
            point_optical = measured_optical
            chest_mount = law.optical_to_mount(measured_optical, calibration.camera_offset_m)
        u_px = camera.cx + camera.fx * point_optical[0] / point_optical[2]
        v_px = camera.cy + camera.fy * point_optical[1] / point_optical[2]

        if s.calibration is None:
            reference = law.image_centre(anchor.image_width, anchor.image_height)
        else:
            u_ref, v_ref = law.boresight_pixel(
                camera, depth, calibration.boresight_px, calibration.camera_offset_m
            )
            reference = (u_ref, law.paper_y(v_ref, anchor.image_height))
        error_px = law.pixel_error(u_px, v_px, reference, anchor.image_height)
        widen = s.hold_band_factor if self._machine.holding else 1.0
        dead_band = (
            (widen * s.deadband_px, widen * s.deadband_px)
            if s.deadband_px is not None
            else (
                widen * law.default_dead_band_px(camera.fx, depth),
                widen * law.default_dead_band_px(camera.fy, depth),
            )
        )
        depth_band = widen * s.depth_deadband_m
        normal_mount = rotation.T @ normal_base if normal_base is not None else None
        incidence = (
            law.angle_between_deg(np.array([1.0, 0.0, 0.0]), -normal_mount)
            if normal_mount is not None
            else None
        )
        centred = abs(error_px[0]) <= dead_band[0] and abs(error_px[1]) <= dead_band[1]
        clipped: list[str] = []

        if s.paradigm == "proximity":
            # A person-following approach: along the boresight to the standoff, nothing else [P].
            d_d = chest_mount[0] - s.proximity_distance_m
            if abs(d_d) <= depth_band:
                d_d = 0.0
            desired = pose.position + rotation @ np.array([d_d, 0.0, 0.0])
            yaw, pitch = arm.yaw_rad, arm.pitch_rad
            aligned = d_d == 0.0
            depth_error = chest_mount[0] - s.proximity_distance_m
        elif s.orientation == "translation" or normal_mount is None:
            # The paper's law as written; depth regulated on the radar's range, camera depth + offset.
            d_l, d_h, d_d = law.paper_step(
                error_px, dead_band, depth, s.d_ref_m - offset[0], (camera.fx, camera.fy), depth_band
            )
            desired = pose.position + rotation @ law.mount_vector_from_paper(d_l, d_h, d_d)
            yaw, pitch = arm.yaw_rad, arm.pitch_rad
            aligned = d_l == 0.0 and d_h == 0.0 and d_d == 0.0
            depth_error = chest_mount[0] - s.d_ref_m
        else:
            yaw, pitch, view_clips = self._reachable_view(chest_base, -(rotation @ normal_mount))
            clipped += view_clips
            # On the sphere of radius D_ref around the chest, looking at it: an orbit when the
            # reachable direction is not the reversed normal.
            desired = chest_base - s.d_ref_m * law.boresight(yaw, pitch)
            depth_error = chest_mount[0] - s.d_ref_m
            turn = law.angle_between_deg(
                law.boresight(pose.yaw_rad, pose.pitch_rad), law.boresight(yaw, pitch)
            )
            aligned = centred and abs(depth_error) <= depth_band and turn <= widen * s.angle_deadband_deg

        return AnchorEvaluation(
            stamp_ns=anchor.header.stamp_ns,
            error_px=(float(error_px[0]), float(error_px[1])),
            lateral_error_m=float(chest_mount[1]),
            vertical_error_m=float(chest_mount[2]),
            depth_error_m=float(depth_error),
            incidence_deg=incidence,
            aligned=aligned,
            chest_point_base=chest_base,
            desired_position=desired,
            desired_yaw_rad=float(yaw),
            desired_pitch_rad=float(pitch),
            clipped=clipped,
        )

    def _reachable_view(self, chest_base: np.ndarray, wanted: np.ndarray) -> tuple[float, float, list[str]]:
        """The view direction nearest to ``wanted`` that the mount can take from the D_ref sphere.

        Directions ``f * wanted + (1 - f) * forward`` are searched, ``forward`` being the robot's +x
        (the view of a subject who faces the robot): ``f = 1`` if it is reachable, else the largest
        reachable ``f`` by bisection. Reachable: yaw and pitch clipped to their ranges, and the position
        on the sphere inside the workspace box [A].
        """
        s = self.settings
        forward = np.array([1.0, 0.0, 0.0])
        wanted = wanted / float(np.linalg.norm(wanted))

        def view(fraction: float) -> tuple[float, float, list[str], bool]:
            direction = fraction * wanted + (1.0 - fraction) * forward
            if float(np.linalg.norm(direction)) < 1e-9:
                direction = forward
            yaw, pitch = law.yaw_pitch_of(direction)
            yaw, yaw_clipped = safety.clip_angle_range(yaw, s.yaw_range_rad)
            pitch, pitch_clipped = safety.clip_angle_range(pitch, s.pitch_range_rad)
            clips = [safety.CLIP_YAW_RANGE] * yaw_clipped + [safety.CLIP_PITCH_RANGE] * pitch_clipped
            inside = s.workspace.contains(chest_base - s.d_ref_m * law.boresight(yaw, pitch))
            return yaw, pitch, clips, inside

        yaw, pitch, clips, inside = view(1.0)
        if inside:
            return yaw, pitch, clips
        low, high = 0.0, 1.0
        yaw, pitch, clips, inside = view(low)
        if not inside:
            return yaw, pitch, [*clips, safety.CLIP_WORKSPACE]
        for _ in range(16):
            middle = 0.5 * (low + high)
            if view(middle)[3]:
                low = middle
            else:
                high = middle
        yaw, pitch, clips, _ = view(low)
        return yaw, pitch, [*clips, safety.CLIP_WORKSPACE]

    def _average_chest(
        self, stamp_ns: int, point: np.ndarray, normal: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Mean chest point and normal (base frame) over the averaging window, restarted on a jump."""
        window_ns = round(self.settings.anchor_average_s * 1e9)
        history = self._chest_history
        while history and stamp_ns - history[0][0] > window_ns:
            history.popleft()
        if history:
            mean = np.mean([p for _, p, _ in history], axis=0)
            if float(np.linalg.norm(point - mean)) > self.settings.anchor_jump_m:
                history.clear()
        history.append((stamp_ns, point, normal))
        mean_point = np.mean([p for _, p, _ in history], axis=0)
        normals = [n for _, _, n in history if n is not None]
        if normal is None or not normals:
            return mean_point, None
        mean_normal = np.sum(normals, axis=0)
        norm = float(np.linalg.norm(mean_normal))
        return mean_point, (mean_normal / norm if norm > 0 else normal)

    def _is_far(self, evaluation: AnchorEvaluation, arm: ArmState | None) -> bool:
        if arm is None:
            return False
        distance = float(np.linalg.norm(evaluation.desired_position - np.asarray(arm.position_m)))
        return distance > self.settings.approach_band_m

    def _move_period_s(self) -> float:
        """[s] how long a move has: until the next anchor, as the last anchor intervals say (a control
        period until there are some), at least a control period and at most the expected anchor period
        (a stream slower than configured must not make every move slower still).

        A move is commanded once per new anchor, so with 3 Hz anchors a command sized for a 15 Hz
        control period would run a fifth of the time and then wait."""
        s = self.settings
        if not self._anchor_intervals_ns:
            return s.control_period_s
        interval_s = float(np.median(self._anchor_intervals_ns)) / 1e9
        return max(s.control_period_s, min(interval_s, 1.0 / s.anchor_rate_hz))

    def _stop_command(self, now_ns: int, arm: ArmState) -> ArmCommand:
        command = ArmCommand(
            header=Header(stamp_ns=now_ns, frame_id="base", seq=self._command_seq),
            position_m=arm.position_m,
            yaw_rad=arm.yaw_rad,
            pitch_rad=arm.pitch_rad,
            max_speed_m_s=self.settings.max_speed_m_s,
            stop=True,
        )
        self._command_seq += 1
        return command

    def _move_command(
        self, now_ns: int, arm: ArmState, evaluation: AnchorEvaluation
    ) -> tuple[ArmCommand, list[str]]:
        s = self.settings
        period = self._move_period_s()
        clipped = list(evaluation.clipped)
        current = np.asarray(arm.position_m, dtype=float)
        gain = s.step_gain

        target = current + gain * (evaluation.desired_position - current)
        target, in_box = safety.clip_to_workspace(target, s.workspace)
        back_off = -law.boresight(arm.yaw_rad, arm.pitch_rad)
        target, standoff = safety.enforce_standoff(
            target, evaluation.chest_point_base, s.min_standoff_m, back_off
        )
        target, stepped = safety.clip_step(current, target, s.max_step_m)
        # The step clip shortens the move along the segment, which may cross the standoff sphere, and
        # the standoff push may leave the box: then the translation waits (rotation still runs).
        too_close = float(np.linalg.norm(target - evaluation.chest_point_base)) < s.min_standoff_m - 1e-9
        if too_close or not s.workspace.contains(target):
            target = current
            standoff = standoff or too_close
        clipped += (
            [safety.CLIP_WORKSPACE] * in_box
            + [safety.CLIP_STANDOFF] * standoff
            + [safety.CLIP_STEP] * stepped
        )
        if s.paradigm == "active" and s.orientation == "normal":
            # Look at the chest from where the mount is going: the chest stays in view during the
            # orbit (turning first would swing the camera off the person), and at the end of the
            # orbit this is the view along the reversed normal, since the orbit ends on the sphere
            # of radius D_ref around the chest along that view.
            wanted_yaw, wanted_pitch = law.yaw_pitch_of(evaluation.chest_point_base - target)
            wanted_yaw, _ = safety.clip_angle_range(wanted_yaw, s.yaw_range_rad)
            wanted_pitch, _ = safety.clip_angle_range(wanted_pitch, s.pitch_range_rad)
        else:
            wanted_yaw, wanted_pitch = evaluation.desired_yaw_rad, evaluation.desired_pitch_rad
        yaw = arm.yaw_rad + gain * math.remainder(wanted_yaw - arm.yaw_rad, math.tau)
        yaw, yaw_rate = safety.clip_angle_step(arm.yaw_rad, yaw, s.max_yaw_rate_rad_s * period)
        pitch = arm.pitch_rad + gain * (wanted_pitch - arm.pitch_rad)
        pitch, pitch_rate = safety.clip_angle_step(arm.pitch_rad, pitch, s.max_pitch_rate_rad_s * period)
        clipped += [safety.CLIP_YAW_RATE] * yaw_rate + [safety.CLIP_PITCH_RATE] * pitch_rate

        distance = float(np.linalg.norm(target - current))
        remaining = float(np.linalg.norm(evaluation.desired_position - current))
        separation = min(
            float(np.linalg.norm(current - evaluation.chest_point_base)),
            float(np.linalg.norm(target - evaluation.chest_point_base)),
        )
        speed_limit = (
            s.max_speed_m_s if separation >= s.near_person_m else min(s.max_speed_m_s, s.near_speed_m_s)
        )
        speed, speed_clips = safety.limit_speed(
            distance, period, arm.speed_m_s, speed_limit, s.max_accel_m_s2, braking_distance_m=remaining
        )
        clipped += speed_clips
        command = ArmCommand(
            header=Header(stamp_ns=now_ns, frame_id="base", seq=self._command_seq),
            position_m=(float(target[0]), float(target[1]), float(target[2])),
            yaw_rad=float(yaw),
            pitch_rad=float(pitch),
            max_speed_m_s=speed,
            stop=False,
        )
        self._command_seq += 1
        return command, list(dict.fromkeys(clipped))
