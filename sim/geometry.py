"""Poses and rotations of the simulated world.

Frames: the robot base frame is x forward, y left, z up. A :class:`Pose` is the radar mount: its x axis is
the boresight, y the mount's left (the receive antennas line up along it), z its up. Yaw turns the
boresight about base +z (counter-clockwise seen from above); positive pitch tilts the boresight down,
matching ``ArmCommand.pitch_rad``. The camera's optical frame (x right, y down, z forward) is
``(-left, -up, forward)`` of its mount.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def rot_z(angle_rad: float) -> np.ndarray:
    """(3, 3) rotation about +z by ``angle_rad``."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(angle_rad: float) -> np.ndarray:
    """(3, 3) rotation about +y by ``angle_rad`` (positive turns +x toward -z)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


@dataclass(frozen=True)
class Pose:
    """The radar mount pose in the robot base frame.

    Attributes
    ----------
    position_m
        [m] mount origin (phase centre of the radar), base frame.
    yaw_rad
        [rad] boresight yaw about +z; 0 is +x.
    pitch_rad
        [rad] boresight pitch; positive tilts the boresight down.
    """

    position_m: tuple[float, float, float]
    yaw_rad: float = 0.0
    pitch_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.position_m) != 3 or not all(math.isfinite(v) for v in self.position_m):
            raise ValueError(f"position_m must be 3 finite numbers, got {self.position_m!r}")
        if not (math.isfinite(self.yaw_rad) and math.isfinite(self.pitch_rad)):
            raise ValueError(f"yaw_rad and pitch_rad must be finite, got {self.yaw_rad}, {self.pitch_rad}")

    def rotation(self) -> np.ndarray:
        """(3, 3) columns = mount x (boresight), y (left), z (up), in the base frame."""
        return rot_z(self.yaw_rad) @ rot_y(self.pitch_rad)

    def boresight(self) -> np.ndarray:
        """(3,) unit boresight vector in the base frame."""
        return self.rotation()[:, 0]

    def position(self) -> np.ndarray:
        """(3,) [m] position as an array."""
        return np.asarray(self.position_m, dtype=float)

    @staticmethod
    def looking_at(position_m: np.ndarray, target_m: np.ndarray) -> Pose:
        """The pose at ``position_m`` whose boresight points at ``target_m`` (no roll)."""
        direction = np.asarray(target_m, float) - np.asarray(position_m, float)
        norm = float(np.linalg.norm(direction))
        if norm == 0.0:
            raise ValueError("position and target coincide")
        direction /= norm
        yaw = math.atan2(direction[1], direction[0])
        pitch = -math.asin(float(np.clip(direction[2], -1.0, 1.0)))
        return Pose(as_vec3(position_m), yaw, pitch)


def as_vec3(values) -> tuple[float, float, float]:
    """A 3-tuple of Python floats from any length-3 sequence or array."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


def angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    """[deg] angle between two (3,) vectors."""
    cos = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, max(-1.0, cos))))
