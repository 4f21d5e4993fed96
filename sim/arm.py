"""The simulated arm: the radar mount's position, yaw and pitch under speed, acceleration and workspace limits.

Model [A]: each axis group (the 3-D position; yaw; pitch) follows a trapezoidal velocity profile toward
its target: the commanded speed is the smallest of the move's ``max_speed_m_s`` (at most the arm's
``arm.max_speed_m_s``), the braking speed ``sqrt(2 a d)`` at distance ``d`` from the target, and the
previous speed plus ``a dt``; the position moves along the straight line to the target. Targets are
clipped into the workspace box and the integrated position is clipped again, so the mount never leaves
it. Yaw and pitch use ``max_angular_speed_deg_s`` and ``max_angular_accel_deg_s2``; pitch is limited to
+-60 degrees. Tracking jitter (dsp-and-sim.md 3.2: 0.02 mm rms, 0.5-5 Hz) is a seeded, band-limited
random process added to the reported position only (the controller's servo error, not a drift):
white noise through two first-order sections (high-pass at 0.5 Hz, low-pass at 5 Hz), scaled to
``arm.jitter_mm`` rms per axis.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .geometry import Pose, as_vec3
from .scenario import Scenario

_MAX_PITCH_RAD = math.radians(60.0)
_SETTLED_M = 1e-5
_SETTLED_RAD = 1e-5
_JITTER_LOW_HZ, _JITTER_HIGH_HZ = 0.5, 5.0
_JITTER_STREAM = 0x41524D


class _Axis:
    """Trapezoidal profile of one axis group (a vector of 1 or 3 coordinates)."""

    def __init__(self, value: np.ndarray, max_accel: float) -> None:
        self.value = np.asarray(value, float).copy()
        self.target = self.value.copy()
        self.velocity = np.zeros_like(self.value)
        self.max_accel = max_accel
        self.max_speed = 0.0

    def step(self, dt: float) -> None:
        error = self.target - self.value
        distance = float(np.linalg.norm(error))
        speed = float(np.linalg.norm(self.velocity))
        if distance < 1e-12:
            self.velocity[:] = 0.0
            return
        # Fastest speed from which braking by a*dt per step still stops at the target (the discrete
        # form of sqrt(2 a d), which would overshoot by a step and creep back).
        step = self.max_accel * dt
        braking = step * (math.sqrt(0.25 + 2.0 * distance / (step * dt)) - 0.5)
        wanted = min(self.max_speed, braking)
        direction = error / distance
        desired = direction * wanted
        change = desired - self.velocity
        limit = self.max_accel * dt
        norm = float(np.linalg.norm(change))
        if norm > limit:
            change *= limit / norm
        self.velocity = self.velocity + change
        travel = self.velocity * dt
        if float(np.linalg.norm(travel)) >= distance and speed <= wanted + limit:
            self.value = self.target.copy()
            self.velocity[:] = 0.0
        else:
            self.value = self.value + travel


class ArmModel:
    """The radar mount driven toward commanded targets.

    Parameters
    ----------
    scenario
        Start pose and limits from ``scenario.arm``; jitter seeded from ``scenario.seed``.
    """

    def __init__(self, scenario: Scenario) -> None:
        arm = scenario.arm
        self._settings = arm
        self._low = np.asarray(arm.workspace_min_m, float)
        self._high = np.asarray(arm.workspace_max_m, float)
        if not (self._low < self._high).all():
            raise ValueError("arm.workspace_min_m must be below arm.workspace_max_m on every axis")
        start = np.clip(np.asarray(arm.start_position_m, float), self._low, self._high)
        angular_accel = math.radians(arm.max_angular_accel_deg_s2)
        self._position = _Axis(start, arm.max_accel_m_s2)
        self._yaw = _Axis(np.array([math.radians(arm.start_yaw_deg)]), angular_accel)
        self._pitch = _Axis(np.array([math.radians(arm.start_pitch_deg)]), angular_accel)
        self._rng = np.random.default_rng([scenario.seed, _JITTER_STREAM])
        self._jitter_high = np.zeros(3)  # state of the high-pass section
        self._jitter_low = np.zeros(3)  # state of the low-pass section
        self._jitter_m = np.zeros(3)
        self._jitter_gain = None if arm.jitter_mm <= 0 else 1e-3 * arm.jitter_mm
        self.pose = self._make_pose()
        self.speed_m_s = 0.0
        self.moving = False

    def _make_pose(self) -> Pose:
        position = self._position.value + self._jitter_m
        return Pose(as_vec3(position), float(self._yaw.value[0]), float(self._pitch.value[0]))

    def set_target(
        self, position_m: Sequence[float] | np.ndarray, yaw_rad: float, pitch_rad: float, max_speed_m_s: float
    ) -> None:
        """Command a new target pose.

        Parameters
        ----------
        position_m
            (3,) [m] target radar position, base frame (clipped into the workspace box).
        yaw_rad, pitch_rad
            [rad] target boresight yaw and pitch (pitch clipped to +-60 degrees).
        max_speed_m_s
            [m/s] speed limit of this move (> 0, capped at ``arm.max_speed_m_s``).
        """
        target = np.asarray(position_m, float)
        if target.shape != (3,) or not np.isfinite(target).all():
            raise ValueError(f"position_m must be 3 finite numbers, got {position_m!r}")
        if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
            raise ValueError("yaw_rad and pitch_rad must be finite")
        if not max_speed_m_s > 0:
            raise ValueError(f"max_speed_m_s must be > 0, got {max_speed_m_s}")
        arm = self._settings
        self._position.target = np.clip(target, self._low, self._high)
        self._position.max_speed = min(max_speed_m_s, arm.max_speed_m_s)
        # Turn the short way round.
        current_yaw = float(self._yaw.value[0])
        yaw = current_yaw + math.remainder(yaw_rad - current_yaw, 2.0 * math.pi)
        self._yaw.target = np.array([yaw])
        self._pitch.target = np.array([min(_MAX_PITCH_RAD, max(-_MAX_PITCH_RAD, pitch_rad))])
        angular = math.radians(arm.max_angular_speed_deg_s)
        self._yaw.max_speed = angular
        self._pitch.max_speed = angular

    def hold(self) -> None:
        """Stop: brake at the acceleration limits to the nearest reachable stop and stay there."""
        for axis in (self._position, self._yaw, self._pitch):
            speed = float(np.linalg.norm(axis.velocity))
            stopping = axis.velocity * (speed / (2.0 * axis.max_accel))
            axis.target = axis.value + stopping
            axis.max_speed = max(axis.max_speed, speed)
        self._position.target = np.clip(self._position.target, self._low, self._high)

    def _step_jitter(self, dt: float) -> None:
        if self._jitter_gain is None:
            return
        # First-order sections: white noise -> low-pass at 5 Hz -> minus its own low-pass at 0.5 Hz.
        a_low = math.exp(-2.0 * math.pi * _JITTER_HIGH_HZ * dt)
        a_high = math.exp(-2.0 * math.pi * _JITTER_LOW_HZ * dt)
        self._jitter_low = a_low * self._jitter_low + math.sqrt(
            1.0 - a_low * a_low
        ) * self._rng.standard_normal(3)
        self._jitter_high = a_high * self._jitter_high + (1.0 - a_high) * self._jitter_low
        band = self._jitter_low - self._jitter_high
        # A unit-variance 5 Hz process high-passed at 0.5 Hz keeps variance f_high / (f_low + f_high).
        self._jitter_m = (
            self._jitter_gain * band / math.sqrt(_JITTER_HIGH_HZ / (_JITTER_LOW_HZ + _JITTER_HIGH_HZ))
        )

    def step(self, dt_s: float) -> Pose:
        """Advance by ``dt_s`` seconds and return the new (jittered) radar pose."""
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be a positive finite number, got {dt_s}")
        for axis in (self._position, self._yaw, self._pitch):
            axis.step(dt_s)
        clipped = np.clip(self._position.value, self._low, self._high)
        hit = clipped != self._position.value
        self._position.velocity[hit] = 0.0
        self._position.value = clipped
        self._step_jitter(dt_s)
        self.pose = self._make_pose()
        self.speed_m_s = float(np.linalg.norm(self._position.velocity))
        self.moving = bool(
            self.speed_m_s > 0.0
            or abs(float(self._yaw.velocity[0])) > 0.0
            or abs(float(self._pitch.velocity[0])) > 0.0
            or float(np.linalg.norm(self._position.target - self._position.value)) > _SETTLED_M
            or abs(float(self._yaw.target[0] - self._yaw.value[0])) > _SETTLED_RAD
            or abs(float(self._pitch.target[0] - self._pitch.value[0])) > _SETTLED_RAD
        )
        return self.pose
