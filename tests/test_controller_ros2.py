"""The ROS 2 bridge: CDR bytes derived by hand from the CDR rules, round trips, and the thin driver."""

from __future__ import annotations

import math
import struct

import pytest

from activevital.common.errors import DecodeError
from activevital.common.messages import ArmCommand, EStop, Header
from activevital.services.controller import law
from activevital.services.controller.arms.ros2_bridge import (
    PoseStamped,
    Ros2BridgeArm,
    TwistStamped,
    pose_stamped_from_cdr,
    pose_stamped_to_cdr,
    quaternion_from_yaw_pitch,
    twist_stamped_from_cdr,
    twist_stamped_to_cdr,
    yaw_pitch_from_quaternion,
)

ONE = "00 00 00 00 00 00 f0 3f"  # 1.0 as a little-endian IEEE-754 double
HALF = "00 00 00 00 00 00 e0 3f"  # 0.5
MINUS_TWO = "00 00 00 00 00 00 00 c0"  # -2.0
ZERO = "00 00 00 00 00 00 00 00"


def hexbytes(text: str) -> bytes:
    return bytes.fromhex(text.replace(" ", ""))


def test_pose_stamped_bytes_by_hand():
    pose = PoseStamped(1_500_000_250, "base", (1.0, 0.5, -2.0), (0.0, 0.0, 0.0, 1.0))
    expected = hexbytes(
        "00 01 00 00"  # encapsulation: CDR little-endian, options 0
        "01 00 00 00"  # stamp.sec = 1                         body bytes 0-3
        "fa 65 cd 1d"  # stamp.nanosec = 500000250            4-7
        "05 00 00 00"  # frame_id length 5, NUL included      8-11
        "62 61 73 65 00"  # 'base' NUL                          12-16
        "00 00 00 00 00 00 00"  # pad 17 -> 24: float64 aligns to 8 from the body start
        + ONE
        + HALF
        + MINUS_TWO  # position                   24-47
        + ZERO
        + ZERO
        + ZERO
        + ONE  # orientation x y z w      48-79
    )
    assert pose_stamped_to_cdr(pose) == expected
    assert len(expected) == 4 + 80
    assert pose_stamped_from_cdr(expected) == pose


@pytest.mark.parametrize(("frame_id", "padding"), [("map", 0), ("ab", 1), ("", 3)])
def test_string_length_sets_the_padding_before_the_doubles(frame_id, padding):
    payload = pose_stamped_to_cdr(PoseStamped(0, frame_id, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    string_end = 12 + len(frame_id) + 1
    assert string_end + padding == 16  # the next multiple of 8 of the body offset
    assert len(payload) == 4 + string_end + padding + 56
    assert payload[4 + string_end : 4 + string_end + padding] == b"\x00" * padding
    assert pose_stamped_from_cdr(payload).frame_id == frame_id


def test_twist_stamped_round_trip_and_size():
    twist = TwistStamped(7, "base", (0.1, -0.2, 0.3), (0.0, 0.0, 0.5))
    payload = twist_stamped_to_cdr(twist)
    assert len(payload) == 4 + 24 + 48
    assert payload[28:36] == struct.pack("<d", 0.1)
    assert twist_stamped_from_cdr(payload) == twist


def test_big_endian_payload_is_read():
    body = (
        struct.pack(">iI", 2, 5)
        + struct.pack(">I", 2)
        + b"b\x00"
        + b"\x00" * 2
        + struct.pack(">7d", 1, 2, 3, 0, 0, 0, 1)
    )
    pose = pose_stamped_from_cdr(b"\x00\x00\x00\x00" + body)
    assert pose.stamp_ns == 2_000_000_005 and pose.frame_id == "b" and pose.position_m == (1.0, 2.0, 3.0)


def test_defective_payloads_are_decode_errors():
    good = pose_stamped_to_cdr(PoseStamped(0, "base", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)))
    with pytest.raises(DecodeError, match="ends inside"):
        pose_stamped_from_cdr(good[:-1])
    with pytest.raises(DecodeError, match="encapsulation"):
        pose_stamped_from_cdr(b"\x00\x07" + good[2:])
    with pytest.raises(DecodeError, match="NUL"):
        pose_stamped_from_cdr(good[:20] + b"X" + good[21:])  # the NUL after 'base'
    with pytest.raises(DecodeError, match="unexpected bytes"):
        pose_stamped_from_cdr(good + b"\x01")
    nan = good[:-8] + struct.pack("<d", math.nan)
    with pytest.raises(DecodeError, match="NaN"):
        pose_stamped_from_cdr(nan)


def test_quaternion_of_yaw_and_pitch():
    s = math.sqrt(0.5)
    assert quaternion_from_yaw_pitch(math.pi / 2, 0.0) == pytest.approx((0.0, 0.0, s, s))
    assert quaternion_from_yaw_pitch(0.0, math.pi / 2) == pytest.approx((0.0, s, 0.0, s))
    for yaw, pitch in ((0.3, -0.2), (-1.2, 0.5), (2.5, 0.1)):
        q = quaternion_from_yaw_pitch(yaw, pitch)
        assert yaw_pitch_from_quaternion(q) == pytest.approx((yaw, pitch))
        # The quaternion rotates +x onto the boresight of law.mount_rotation.
        x, y, z, w = q
        rotated_x = (1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y))
        assert rotated_x == pytest.approx(tuple(law.boresight(yaw, pitch)))


def command(stamp_ns, seq, position=(0.5, 0.1, 1.0), yaw=0.2, pitch=0.1, stop=False):
    return ArmCommand(
        header=Header(stamp_ns=stamp_ns, seq=seq),
        position_m=position,
        yaw_rad=yaw,
        pitch_rad=pitch,
        stop=stop,
    )


def test_bridge_driver_forwards_gates_and_reports_state():
    sent: list[bytes] = []
    arm = Ros2BridgeArm(sent.append, command_max_age_s=0.2)
    assert not arm.on_command(command(0, 0))  # no arm pose yet
    pose0 = PoseStamped(1_000_000_000, "base", (0.4, 0.0, 1.0), quaternion_from_yaw_pitch(0.0, 0.0))
    state = arm.on_pose_payload(pose_stamped_to_cdr(pose0))
    assert state.position_m == (0.4, 0.0, 1.0) and not state.moving and state.rejected_commands == 1

    assert arm.on_command(command(950_000_000, 1))
    target = pose_stamped_from_cdr(sent[-1])
    assert target.position_m == (0.5, 0.1, 1.0)
    assert yaw_pitch_from_quaternion(target.orientation_xyzw) == pytest.approx((0.2, 0.1))
    assert target.stamp_ns == 950_000_000

    # Older than 0.2 s by the arm's clock, or out of order: refused and counted.
    assert not arm.on_command(command(700_000_000, 2))
    assert not arm.on_command(command(940_000_000, 5))  # older than the accepted one
    assert arm.gate.rejected == {"stale": 1, "out_of_order": 1}

    # The arm moves 1 cm in 20 ms: 0.5 m/s by finite difference.
    pose1 = PoseStamped(1_020_000_000, "base", (0.41, 0.0, 1.0), pose0.orientation_xyzw)
    state = arm.on_pose_payload(pose_stamped_to_cdr(pose1))
    assert state.speed_m_s == pytest.approx(0.5) and state.moving and state.last_command_seq == 1

    # A stop, however old, holds the measured pose.
    assert arm.on_command(command(0, 3, stop=True))
    assert pose_stamped_from_cdr(sent[-1]).position_m == (0.41, 0.0, 1.0)


def test_bridge_driver_refuses_everything_while_the_estop_holds():
    sent: list[bytes] = []
    arm = Ros2BridgeArm(sent.append)
    arm.on_pose_payload(
        pose_stamped_to_cdr(PoseStamped(1_000, "base", (0.4, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
    )
    arm.on_estop(EStop(header=Header(stamp_ns=500), engaged=True, reason="button"))
    assert pose_stamped_from_cdr(sent[-1]).position_m == (0.4, 0.0, 1.0)  # hold on engage
    assert not arm.on_command(command(1_000, 1))
    assert not arm.on_command(command(1_000, 2, stop=True))
    # A clear older than the engage does not release it; a newer one does.
    arm.on_estop(EStop(header=Header(stamp_ns=400), engaged=False))
    assert not arm.on_command(command(1_000, 3))
    arm.on_estop(EStop(header=Header(stamp_ns=600), engaged=False))
    assert arm.on_command(command(1_000, 4))
    state = arm.on_pose_payload(
        pose_stamped_to_cdr(PoseStamped(2_000, "base", (0.4, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
    )
    assert state.rejected_commands == 3 and not state.estopped
