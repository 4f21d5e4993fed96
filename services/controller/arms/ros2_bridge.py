"""The ROS 2 bridge arm driver: ArmCommand out as ``geometry_msgs/PoseStamped``, arm state back in.

The wire format is what ROS 2 itself puts on the wire: the CDR serialisation (XCDR1 little-endian,
4-byte encapsulation header, :mod:`.cdr`) of

- ``geometry_msgs/msg/PoseStamped`` = ``std_msgs/Header header`` (``builtin_interfaces/Time stamp``
  = ``int32 sec``, ``uint32 nanosec``; ``string frame_id``) + ``geometry_msgs/Pose pose``
  (``Point position`` = 3 x float64; ``Quaternion orientation`` = x, y, z, w float64);
- ``geometry_msgs/msg/TwistStamped`` = header + ``Twist twist`` (``Vector3 linear``, ``Vector3 angular``).

Keys (``activevital/{robot}/`` + the streams below; deploy/ros2.md gives the ROS topic each maps to
through ``zenoh-bridge-ros2dds`` or ``rmw_zenoh``):

- :data:`TARGET_POSE_STREAM`: the target pose of the radar mount, published by this driver;
- :data:`ARM_POSE_STREAM`: the measured mount pose, published by the robot's arm stack;
- :data:`ARM_TWIST_STREAM`: optionally, the measured mount twist.

The pose is the radar mount in the base frame; its orientation is ``Rz(yaw) Ry(pitch)`` (mount x is
the boresight, no roll). A stop command is sent as the last measured pose as the target (a
PoseStamped cannot say "stop"; holding the measured pose is the same request).

:class:`Ros2BridgeArm` is transport-free: it takes a ``publish_target(bytes)`` callable and is fed the
payloads of the pose and twist keys; the service wires it to Zenoh.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from activevital.common.errors import DecodeError
from activevital.common.messages import ArmCommand, ArmState, EStop, Header, Vec3

from ..safety import CommandGate, EStopLatch
from .cdr import CdrReader, CdrWriter

TARGET_POSE_STREAM = "ros2/arm/target_pose"
ARM_POSE_STREAM = "ros2/arm/pose"
ARM_TWIST_STREAM = "ros2/arm/twist"
POSE_STAMPED_TYPE = "geometry_msgs/msg/PoseStamped"
TWIST_STAMPED_TYPE = "geometry_msgs/msg/TwistStamped"

Quaternion = tuple[float, float, float, float]


@dataclass(frozen=True)
class PoseStamped:
    """``geometry_msgs/msg/PoseStamped``: stamp [ns], frame, position [m], orientation (x, y, z, w)."""

    stamp_ns: int
    frame_id: str
    position_m: Vec3
    orientation_xyzw: Quaternion


@dataclass(frozen=True)
class TwistStamped:
    """``geometry_msgs/msg/TwistStamped``: stamp [ns], frame, linear [m/s], angular [rad/s]."""

    stamp_ns: int
    frame_id: str
    linear_m_s: Vec3
    angular_rad_s: Vec3


def quaternion_from_yaw_pitch(yaw_rad: float, pitch_rad: float) -> Quaternion:
    """(x, y, z, w) of ``Rz(yaw) Ry(pitch)``: the mount orientation (positive pitch tilts down)."""
    sz, cz = math.sin(yaw_rad / 2.0), math.cos(yaw_rad / 2.0)
    sp, cp = math.sin(pitch_rad / 2.0), math.cos(pitch_rad / 2.0)
    # The Hamilton product (0, 0, sz, cz) * (0, sp, 0, cp).
    return (-sz * sp, cz * sp, sz * cp, cz * cp)


def yaw_pitch_from_quaternion(q: Quaternion) -> tuple[float, float]:
    """[rad] (yaw, pitch) of the boresight (the rotated x axis) of a quaternion (x, y, z, w).

    Any roll about the boresight is ignored: the mount has none [A].
    """
    x, y, z, w = q
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    if not norm > 0:
        raise ValueError("a zero quaternion is not a rotation")
    x, y, z, w = x / norm, y / norm, z / norm, w / norm
    bx = 1.0 - 2.0 * (y * y + z * z)
    by = 2.0 * (x * y + w * z)
    bz = 2.0 * (x * z - w * y)
    return math.atan2(by, bx), -math.asin(max(-1.0, min(1.0, bz)))


def _write_header(writer: CdrWriter, stamp_ns: int, frame_id: str) -> None:
    if stamp_ns < 0:
        raise ValueError(f"stamp_ns must be non-negative, got {stamp_ns}")
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    if sec > 2**31 - 1:
        raise ValueError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time (int32 seconds)")
    writer.int32(sec)
    writer.uint32(nanosec)
    writer.string(frame_id)


def _read_header(reader: CdrReader) -> tuple[int, str]:
    sec = reader.int32()
    nanosec = reader.uint32()
    if sec < 0 or nanosec >= 1_000_000_000:
        raise DecodeError(f"header stamp {sec} s {nanosec} ns is not a valid non-negative time")
    return sec * 1_000_000_000 + nanosec, reader.string()


def _finite(values: tuple[float, ...], what: str) -> None:
    if not all(math.isfinite(v) for v in values):
        raise DecodeError(f"{what} holds NaN or infinite values: {values}")


def pose_stamped_to_cdr(pose: PoseStamped) -> bytes:
    """The CDR payload (header included) of a ``geometry_msgs/msg/PoseStamped``."""
    writer = CdrWriter()
    _write_header(writer, pose.stamp_ns, pose.frame_id)
    for value in (*pose.position_m, *pose.orientation_xyzw):
        writer.float64(float(value))
    return writer.payload()


def pose_stamped_from_cdr(payload: bytes) -> PoseStamped:
    """Decode a ``geometry_msgs/msg/PoseStamped`` CDR payload; any defect is a DecodeError."""
    reader = CdrReader(payload)
    stamp_ns, frame_id = _read_header(reader)
    position = (reader.float64(), reader.float64(), reader.float64())
    orientation = (reader.float64(), reader.float64(), reader.float64(), reader.float64())
    reader.finish()
    _finite(position + orientation, "PoseStamped")
    return PoseStamped(stamp_ns, frame_id, position, orientation)


def twist_stamped_to_cdr(twist: TwistStamped) -> bytes:
    """The CDR payload (header included) of a ``geometry_msgs/msg/TwistStamped``."""
    writer = CdrWriter()
    _write_header(writer, twist.stamp_ns, twist.frame_id)
    for value in (*twist.linear_m_s, *twist.angular_rad_s):
        writer.float64(float(value))
    return writer.payload()


def twist_stamped_from_cdr(payload: bytes) -> TwistStamped:
    """Decode a ``geometry_msgs/msg/TwistStamped`` CDR payload; any defect is a DecodeError."""
    reader = CdrReader(payload)
    stamp_ns, frame_id = _read_header(reader)
    linear = (reader.float64(), reader.float64(), reader.float64())
    angular = (reader.float64(), reader.float64(), reader.float64())
    reader.finish()
    _finite(linear + angular, "TwistStamped")
    return TwistStamped(stamp_ns, frame_id, linear, angular)


def target_pose_of(command: ArmCommand, frame_id: str = "base") -> PoseStamped:
    """The PoseStamped a (non-stop) ArmCommand asks for."""
    return PoseStamped(
        command.header.stamp_ns,
        frame_id,
        command.position_m,
        quaternion_from_yaw_pitch(command.yaw_rad, command.pitch_rad),
    )


class Ros2BridgeArm:
    """The arm driver for a robot whose arm stack speaks ROS 2 through a Zenoh bridge.

    Parameters
    ----------
    publish_target
        Sends one CDR payload on the :data:`TARGET_POSE_STREAM` key.
    command_max_age_s
        [s] commands older than this by the arm's clock (the latest pose stamp) are refused.
    frame_id
        [-] frame of the published target pose (the arm stack's base frame name).
    moving_speed_m_s, moving_rate_rad_s
        [m/s], [rad/s] speeds above which the arm counts as moving [A].
    """

    def __init__(
        self,
        publish_target: Callable[[bytes], None],
        command_max_age_s: float = 0.25,
        frame_id: str = "base",
        moving_speed_m_s: float = 0.005,
        moving_rate_rad_s: float = math.radians(0.5),
    ) -> None:
        self._publish_target = publish_target
        self.frame_id = frame_id
        self.estop = EStopLatch()
        self.gate = CommandGate(command_max_age_s)
        self.moving_speed_m_s = moving_speed_m_s
        self.moving_rate_rad_s = moving_rate_rad_s
        self.no_state_refused = 0
        self._pose: PoseStamped | None = None
        self._twist: TwistStamped | None = None
        self._speed_m_s = 0.0
        self._rate_rad_s = 0.0
        self._last_command_seq = -1
        self._state_seq = 0

    @property
    def rejected_commands(self) -> int:
        """[-] commands refused: estop, stale, out of order, or before any arm pose."""
        return self.estop.refused + self.gate.rejected_total + self.no_state_refused

    def on_estop(self, message: EStop) -> None:
        """Apply an ``arm/estop`` message; engaging it also sends a hold of the measured pose."""
        self.estop.on_estop(message)
        if message.engaged and self._pose is not None:
            self._publish_target(pose_stamped_to_cdr(self._pose))

    def on_command(self, command: ArmCommand) -> bool:
        """Forward ``command`` to the arm if the estop, the age gate and the arm state allow it."""
        if self._pose is None:
            self.no_state_refused += 1
            return False
        if not self.estop.admit(command) or not self.gate.admit(command, self._pose.stamp_ns):
            return False
        if command.stop:
            target = PoseStamped(
                command.header.stamp_ns, self.frame_id, self._pose.position_m, self._pose.orientation_xyzw
            )
        else:
            target = target_pose_of(command, self.frame_id)
        self._publish_target(pose_stamped_to_cdr(target))
        self._last_command_seq = command.header.seq
        return True

    def on_twist_payload(self, payload: bytes) -> None:
        """Take a TwistStamped payload from :data:`ARM_TWIST_STREAM` (raises DecodeError)."""
        twist = twist_stamped_from_cdr(payload)
        self._twist = twist
        self._speed_m_s = float(np.linalg.norm(twist.linear_m_s))
        self._rate_rad_s = float(np.linalg.norm(twist.angular_rad_s))

    def on_pose_payload(self, payload: bytes) -> ArmState:
        """Take a PoseStamped payload from :data:`ARM_POSE_STREAM` and return the ArmState to publish.

        Without a twist stream the speed is the finite difference of consecutive poses.
        """
        pose = pose_stamped_from_cdr(payload)
        previous = self._pose
        if self._twist is None and previous is not None and pose.stamp_ns > previous.stamp_ns:
            dt = (pose.stamp_ns - previous.stamp_ns) / 1e9
            moved = np.subtract(pose.position_m, previous.position_m)
            self._speed_m_s = float(np.linalg.norm(moved)) / dt
            yaw0, pitch0 = yaw_pitch_from_quaternion(previous.orientation_xyzw)
            yaw1, pitch1 = yaw_pitch_from_quaternion(pose.orientation_xyzw)
            turn = math.hypot(math.remainder(yaw1 - yaw0, math.tau), pitch1 - pitch0)
            self._rate_rad_s = turn / dt
        self._pose = pose
        yaw, pitch = yaw_pitch_from_quaternion(pose.orientation_xyzw)
        state = ArmState(
            header=Header(stamp_ns=pose.stamp_ns, frame_id="base", seq=self._state_seq),
            position_m=pose.position_m,
            yaw_rad=yaw,
            pitch_rad=pitch,
            speed_m_s=self._speed_m_s,
            moving=self._speed_m_s > self.moving_speed_m_s or self._rate_rad_s > self.moving_rate_rad_s,
            estopped=self.estop.engaged,
            last_command_seq=self._last_command_seq,
            rejected_commands=self.rejected_commands,
        )
        self._state_seq += 1
        return state
