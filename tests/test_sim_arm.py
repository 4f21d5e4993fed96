"""The arm model: speed and acceleration limits, workspace, hold, jitter."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.sim.arm import ArmModel
from activevital.sim.scenario import Scenario

DT = 0.02


def arm(**settings) -> ArmModel:
    return ArmModel(Scenario.model_validate({"seed": 4, "arm": {"jitter_mm": 0.0, **settings}}))


def run(model: ArmModel, seconds: float) -> np.ndarray:
    return np.array([model.step(DT).position_m for _ in range(round(seconds / DT))])


def test_move_follows_the_trapezoidal_profile():
    model = arm(start_position_m=[0.0, 0.0, 1.0], max_speed_m_s=0.2, max_accel_m_s2=0.5)
    model.set_target([0.3, 0.0, 1.0], 0.0, 0.0, max_speed_m_s=0.1)
    path = run(model, 5.0)
    speed = np.linalg.norm(np.diff(path, axis=0), axis=1) / DT
    assert speed.max() <= 0.1 + 1e-9
    assert np.abs(np.diff(speed)).max() / DT <= 0.5 + 1e-6
    # d > v^2 / a: time = d / v + v / a = 3.2 s.
    arrived = np.flatnonzero(np.linalg.norm(path - [0.3, 0.0, 1.0], axis=1) < 1e-9)[0] * DT + DT
    assert arrived == pytest.approx(3.2, abs=0.1)
    assert not model.moving and model.speed_m_s == 0.0


def test_command_speed_is_capped_by_the_arm_limit():
    model = arm(max_speed_m_s=0.05)
    model.set_target([0.4, 0.0, 1.05], 0.0, 0.0, max_speed_m_s=1.0)
    run(model, 2.0)
    assert model.speed_m_s == pytest.approx(0.05)
    assert model.moving


def test_workspace_box_is_never_left():
    model = arm(workspace_min_m=[-0.1, -0.2, 0.8], workspace_max_m=[0.2, 0.2, 1.2])
    model.set_target([5.0, -5.0, 0.0], 0.0, 0.0, max_speed_m_s=0.25)
    path = run(model, 6.0)
    assert (path >= [-0.1, -0.2, 0.8]).all() and (path <= [0.2, 0.2, 1.2]).all()
    assert path[-1] == pytest.approx([0.2, -0.2, 0.8])


def test_hold_brakes_within_the_acceleration_limit():
    model = arm(max_accel_m_s2=0.5)
    model.set_target([0.5, 0.0, 1.05], 0.0, 0.0, max_speed_m_s=0.2)
    run(model, 1.0)
    speed_before = model.speed_m_s
    model.hold()
    path = run(model, 1.0)
    assert not model.moving
    assert np.linalg.norm(path[-1] - path[0]) <= speed_before**2 / (2 * 0.5) + 0.01


def test_yaw_and_pitch_turn_with_limited_rate_the_short_way():
    model = arm(start_yaw_deg=170.0, max_angular_speed_deg_s=45.0)
    model.set_target([0.0, 0.0, 1.05], math.radians(-170.0), math.radians(10.0), max_speed_m_s=0.1)
    yaws = [model.step(DT).yaw_rad for _ in range(100)]
    assert np.abs(np.diff(yaws)).max() <= math.radians(45.0) * DT + 1e-9
    assert math.degrees(yaws[-1]) == pytest.approx(190.0, abs=1e-6)  # +20 deg, not -340
    assert model.pose.pitch_rad == pytest.approx(math.radians(10.0))


def test_tracking_jitter_has_the_set_rms_and_no_drift():
    model = ArmModel(Scenario.model_validate({"seed": 4, "arm": {"jitter_mm": 0.02}}))
    path = run(model, 60.0)
    jitter = path - np.asarray(model._position.value)
    assert 1e3 * np.std(jitter[500:], axis=0) == pytest.approx([0.02] * 3, rel=0.3)
    assert np.abs(jitter).max() < 1e-4
