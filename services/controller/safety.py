"""Safety limits of the controller and the arm driver's command guards.

The controller clips every target with the pure functions below and lists each limit that bound in
``ControllerStatus.clipped`` (the names are the ``CLIP_*`` constants). The arm driver, whichever arm it
drives, refuses commands with :class:`EStopLatch` (an engaged emergency stop) and :class:`CommandGate`
(commands older than a set age by the arm's sensor clock, or out of order).
"""

from __future__ import annotations

import math

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, model_validator

from activevital.common.messages import ArmCommand, EStop

CLIP_WORKSPACE = "workspace"
CLIP_STANDOFF = "standoff"
CLIP_STEP = "step"
CLIP_SPEED = "speed"
CLIP_ACCEL = "accel"
CLIP_YAW_RATE = "yaw_rate"
CLIP_PITCH_RATE = "pitch_rate"
CLIP_YAW_RANGE = "yaw_range"
CLIP_PITCH_RANGE = "pitch_range"


class WorkspaceBox(BaseModel):
    """Axis-aligned box the radar mount must stay in, base frame [A: set per robot]."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    min_m: tuple[float, float, float] = Field(
        default=(-0.5, -1.0, 0.3), description="[m] lower corner (x, y, z), base frame [A]"
    )
    max_m: tuple[float, float, float] = Field(
        default=(1.5, 1.0, 1.8), description="[m] upper corner (x, y, z), base frame [A]"
    )

    @model_validator(mode="after")
    def _ordered(self) -> WorkspaceBox:
        if any(lo >= hi for lo, hi in zip(self.min_m, self.max_m, strict=True)):
            raise ValueError(f"workspace min {self.min_m} must be below max {self.max_m} on every axis")
        return self

    def contains(self, position: np.ndarray) -> bool:
        """True when ``position`` [m] (3,) lies inside the box (faces included)."""
        p = np.asarray(position, dtype=float)
        return bool(np.all(p >= self.min_m) and np.all(p <= self.max_m))


def clip_to_workspace(position: np.ndarray, box: WorkspaceBox) -> tuple[np.ndarray, bool]:
    """[m] the point of ``box`` nearest to ``position`` (3,), and whether it differs."""
    p = np.asarray(position, dtype=float)
    clipped = np.clip(p, box.min_m, box.max_m)
    return clipped, bool(np.any(clipped != p))


def enforce_standoff(
    position: np.ndarray, chest_point: np.ndarray, min_standoff_m: float, fallback_direction: np.ndarray
) -> tuple[np.ndarray, bool]:
    """Push ``position`` out to ``min_standoff_m`` from ``chest_point`` along the line between them.

    Parameters
    ----------
    position, chest_point
        [m] (3,) target and chest anchor, base frame.
    min_standoff_m
        [m] the closest the radar may come to the chest.
    fallback_direction
        (3,) direction to back off along when the target sits on the chest point itself
        (the reversed boresight).

    Returns
    -------
    position, clipped
        [m] the target at least ``min_standoff_m`` from the chest, and whether it was moved.
    """
    if min_standoff_m < 0:
        raise ValueError(f"min_standoff_m must be non-negative, got {min_standoff_m}")
    p = np.asarray(position, dtype=float)
    c = np.asarray(chest_point, dtype=float)
    away = p - c
    distance = float(np.linalg.norm(away))
    if distance >= min_standoff_m:
        return p, False
    if distance < 1e-9:
        away = np.asarray(fallback_direction, dtype=float)
        distance = float(np.linalg.norm(away))
    return c + away * (min_standoff_m / distance), True


def clip_step(current: np.ndarray, target: np.ndarray, max_step_m: float) -> tuple[np.ndarray, bool]:
    """[m] ``target`` moved onto the ball of radius ``max_step_m`` around ``current``, and whether it was."""
    if max_step_m <= 0:
        raise ValueError(f"max_step_m must be positive, got {max_step_m}")
    c = np.asarray(current, dtype=float)
    step = np.asarray(target, dtype=float) - c
    length = float(np.linalg.norm(step))
    if length <= max_step_m:
        return c + step, False
    return c + step * (max_step_m / length), True


def clip_angle_step(current_rad: float, target_rad: float, max_step_rad: float) -> tuple[float, bool]:
    """[rad] ``target_rad`` limited to ``max_step_rad`` from ``current_rad``, and whether it was."""
    step = target_rad - current_rad
    if abs(step) <= max_step_rad:
        return target_rad, False
    return current_rad + math.copysign(max_step_rad, step), True


def clip_angle_range(value_rad: float, limit_rad: float) -> tuple[float, bool]:
    """[rad] ``value_rad`` limited to ``[-limit_rad, limit_rad]``, and whether it was."""
    if abs(value_rad) <= limit_rad:
        return value_rad, False
    return math.copysign(limit_rad, value_rad), True


def limit_speed(
    distance_m: float,
    period_s: float,
    measured_speed_m_s: float,
    max_speed_m_s: float,
    max_accel_m_s2: float,
    braking_distance_m: float | None = None,
    min_speed_m_s: float = 0.01,
) -> tuple[float, list[str]]:
    """The speed to command for a move of ``distance_m``, and the limits that bound it.

    The move would need ``distance / period`` to finish within one control period; the command asks
    for at most ``max_speed``, at most ``measured + max_accel * period`` (an acceleration limit that
    holds whatever the arm did with the previous command), and at most ``sqrt(2 a d)`` so that the arm
    can brake to the target at ``max_accel`` [A].

    Parameters
    ----------
    distance_m
        [m] from the measured position to the target.
    period_s
        [s] control period (time to the next command).
    measured_speed_m_s
        [m/s] the arm's reported translational speed.
    max_speed_m_s, max_accel_m_s2
        [m/s], [m/s^2] the limits.
    braking_distance_m
        [m] distance to the pose the moves are heading for (beyond a clipped step); None: ``distance_m``.
    min_speed_m_s
        [m/s] floor of the command (an arm refuses a zero speed limit).

    Returns
    -------
    speed, clipped
        [m/s] the speed limit to put in the command; ``[CLIP_SPEED]`` or ``[CLIP_ACCEL]`` when one of
        them is below the speed the move asked for.
    """
    if period_s <= 0 or max_speed_m_s <= 0 or max_accel_m_s2 <= 0:
        raise ValueError("period, max speed and max acceleration must be positive")
    requested = distance_m / period_s
    accel_bound = measured_speed_m_s + max_accel_m_s2 * period_s
    clipped: list[str] = []
    speed = requested
    if requested > max_speed_m_s and max_speed_m_s <= accel_bound:
        clipped.append(CLIP_SPEED)
    elif requested > accel_bound:
        clipped.append(CLIP_ACCEL)
    braking = distance_m if braking_distance_m is None else braking_distance_m
    speed = min(speed, max_speed_m_s, accel_bound, math.sqrt(2.0 * max_accel_m_s2 * braking))
    return max(speed, min_speed_m_s), clipped


class EStopLatch:
    """The emergency stop as the arm driver sees it: engaged, it refuses every command until cleared.

    An engaging message always applies, whatever its stamp; a clearing message applies only if it is
    not older than the engaging message it clears, so a late "clear" can never release a newer stop.
    """

    def __init__(self) -> None:
        self.engaged = False
        self.reason = ""
        self.refused = 0
        self._engaged_stamp_ns = -1

    def on_estop(self, message: EStop) -> None:
        """Apply an ``arm/estop`` message."""
        stamp = message.header.stamp_ns
        if message.engaged:
            self.engaged = True
            self.reason = message.reason
            self._engaged_stamp_ns = max(self._engaged_stamp_ns, stamp)
        elif stamp >= self._engaged_stamp_ns:
            self.engaged = False
            self.reason = ""

    def admit(self, command: ArmCommand) -> bool:
        """True when ``command`` may reach the arm; counts it in ``refused`` otherwise."""
        if self.engaged:
            self.refused += 1
            return False
        return True


class CommandGate:
    """Refuses commands that are too old by the arm's sensor clock, or out of order, and counts them.

    Out of order means older than the last accepted command (by stamp; by seq at an equal stamp), so a
    restarted controller, whose seq starts again at 0 but whose stamps are newer, is obeyed. A stop
    command is always admitted: stopping late is still safer than moving.
    """

    def __init__(self, max_age_s: float = 0.25) -> None:
        if max_age_s <= 0:
            raise ValueError(f"max_age_s must be positive, got {max_age_s}")
        self.max_age_ns = round(max_age_s * 1e9)
        self.rejected: dict[str, int] = {"stale": 0, "out_of_order": 0}
        self._last: tuple[int, int] = (-1, -1)

    @property
    def rejected_total(self) -> int:
        """[-] every command refused so far."""
        return sum(self.rejected.values())

    def admit(self, command: ArmCommand, arm_now_ns: int) -> bool:
        """True when ``command`` may be executed at the arm's sensor time ``arm_now_ns``."""
        order = (command.header.stamp_ns, command.header.seq)
        if not command.stop:
            if arm_now_ns - command.header.stamp_ns > self.max_age_ns:
                self.rejected["stale"] += 1
                return False
            if order <= self._last:
                self.rejected["out_of_order"] += 1
                return False
        self._last = max(self._last, order)
        return True
