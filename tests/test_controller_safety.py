"""The safety layer's pure functions and the arm driver's guards, against hand-derived values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common.messages import ArmCommand, EStop, Header
from activevital.services.controller import safety


def command(stamp_ns, seq=0, stop=False):
    return ArmCommand(header=Header(stamp_ns=stamp_ns, seq=seq), position_m=(0.0, 0.0, 1.0), stop=stop)


def test_workspace_clip_projects_onto_the_box():
    box = safety.WorkspaceBox(min_m=(0.0, -1.0, 0.5), max_m=(1.0, 1.0, 1.5))
    point, clipped = safety.clip_to_workspace(np.array([1.2, 0.0, 0.2]), box)
    assert point == pytest.approx([1.0, 0.0, 0.5]) and clipped
    point, clipped = safety.clip_to_workspace(np.array([0.5, 0.5, 1.0]), box)
    assert not clipped and box.contains(point)
    with pytest.raises(ValueError, match="below max"):
        safety.WorkspaceBox(min_m=(0.0, 0.0, 0.0), max_m=(1.0, 0.0, 1.0))


def test_standoff_pushes_out_along_the_line_to_the_chest():
    chest = np.array([1.0, 0.0, 1.0])
    point, clipped = safety.enforce_standoff(np.array([0.7, 0.0, 1.0]), chest, 0.4, np.array([-1.0, 0, 0]))
    assert point == pytest.approx([0.6, 0.0, 1.0]) and clipped
    point, clipped = safety.enforce_standoff(chest.copy(), chest, 0.4, np.array([-2.0, 0, 0]))
    assert point == pytest.approx([0.6, 0.0, 1.0]) and clipped
    _, clipped = safety.enforce_standoff(np.array([0.5, 0.0, 1.0]), chest, 0.4, np.array([-1.0, 0, 0]))
    assert not clipped


def test_step_and_angle_clips():
    target, clipped = safety.clip_step(np.zeros(3), np.array([0.3, 0.4, 0.0]), 0.05)
    assert target == pytest.approx([0.03, 0.04, 0.0]) and clipped
    assert safety.clip_angle_step(0.1, 0.5, 0.1) == pytest.approx((0.2, True))
    assert safety.clip_angle_step(0.1, 0.15, 0.1) == (0.15, False)
    assert safety.clip_angle_range(-1.0, 0.5) == (-0.5, True)


def test_speed_limits_by_hand():
    # 5 cm in 1/15 s asks 0.75 m/s: from 0.6 m/s the accel bound is 0.6 + 1/15 = 0.667 > 0.5: speed binds.
    speed, clipped = safety.limit_speed(0.05, 1 / 15, 0.6, 0.5, 1.0, braking_distance_m=1.0)
    assert speed == pytest.approx(0.5) and clipped == [safety.CLIP_SPEED]
    # From rest the accel bound 1/15 m/s binds.
    speed, clipped = safety.limit_speed(0.05, 1 / 15, 0.0, 0.5, 1.0)
    assert speed == pytest.approx(1 / 15) and clipped == [safety.CLIP_ACCEL]
    # The same move as the last one before the goal: braking sqrt(2 * 1 * 0.05) = 0.316 m/s binds.
    speed, clipped = safety.limit_speed(0.05, 1 / 15, 0.6, 0.5, 1.0)
    assert speed == pytest.approx(math.sqrt(0.1))
    # The last 2 cm from 0.25 m/s: asks 0.3 m/s, braking allows sqrt(2 * 1 * 0.02) = 0.2 m/s, no clip.
    speed, clipped = safety.limit_speed(0.02, 1 / 15, 0.25, 0.5, 1.0)
    assert speed == pytest.approx(0.2) and clipped == []
    # A move that needs little speed gets what it needs: 2 mm in 1/15 s is 0.03 m/s.
    assert safety.limit_speed(0.002, 1 / 15, 0.2, 0.5, 1.0)[0] == pytest.approx(0.03)


def test_estop_latch_holds_until_a_newer_clear():
    latch = safety.EStopLatch()
    assert latch.admit(command(0))
    latch.on_estop(EStop(header=Header(stamp_ns=100), engaged=True, reason="test"))
    assert not latch.admit(command(200)) and not latch.admit(command(300, stop=True))
    latch.on_estop(EStop(header=Header(stamp_ns=50), engaged=False))
    assert latch.engaged and latch.reason == "test"
    latch.on_estop(EStop(header=Header(stamp_ns=100), engaged=False))
    assert not latch.engaged and latch.admit(command(400))
    assert latch.refused == 2


def test_command_gate_refuses_old_and_out_of_order_commands():
    gate = safety.CommandGate(max_age_s=0.1)
    assert gate.admit(command(1_000_000_000, seq=7), arm_now_ns=1_100_000_000)  # exactly 0.1 s old
    assert not gate.admit(command(1_000_000_000, seq=8), arm_now_ns=1_100_000_001)  # 1 ns too old
    assert not gate.admit(command(990_000_000, seq=9), arm_now_ns=1_050_000_000)  # older than the last
    assert not gate.admit(command(1_000_000_000, seq=7), arm_now_ns=1_050_000_000)  # a repeat
    # A restarted controller: seq back to 0, newer stamp: obeyed.
    assert gate.admit(command(1_040_000_000, seq=0), arm_now_ns=1_050_000_000)
    assert gate.admit(command(0, seq=0, stop=True), arm_now_ns=1_100_000_000)
    assert gate.rejected == {"stale": 1, "out_of_order": 2} and gate.rejected_total == 3
    with pytest.raises(ValueError):
        safety.CommandGate(max_age_s=0.0)
