"""An accelerometer on the radar board: the mount's motion between two radar frames, as an IMU reports it.

The radar rides on the arm, and the arm's tracking jitter (0.02 mm rms in 0.5-5 Hz, :mod:`.arm`) moves
its range to the chest by as much as a heartbeat's acceleration once differentiated twice. The joint
encoders do not see it (link flex, the servo's own error), but an accelerometer on the radar board does.
Each radar frame carries what such an IMU gives between the previous frame's stamp and its own, in the
radar's axes (x along the boresight, y to its left, z up), the gravity already removed by the ingest
(:class:`~activevital.common.messages.MountImu`):

- ``delta_v`` = v(t_k) - v(t_{k-1}), the integrated specific force (a velocity increment), and
- ``delta_p`` = p(t_k) - p(t_{k-1}) - v(t_{k-1}) T, its double integral (the position change the
  accelerations alone made: the "preintegrated" increments of visual-inertial odometry, Forster et al.,
  IEEE T-RO 33(1), 2017).

The trajectory is the one the radar saw: straight between the mount's positions at the frame stamps
(the frames sample it there and nowhere else), so the increments hold exactly what a chain needs to put
each frame's mount position back together up to a constant velocity
(:func:`activevital.services.vitals.dsp.egomotion.imu_toward_m`).

Noise [S]: white acceleration noise of ``accel_noise_ug_rthz`` per axis (70 ug/sqrt(Hz), the TDK
InvenSense ICM-42688-P datasheet's accelerometer noise spectral density, a common MEMS part; a Bosch
BMI088 is specified at 160-190, an Analog Devices ADXL355 at 22.5), drawn at :data:`NOISE_RATE_HZ` and
integrated once and twice over each interval. Not modelled [A]: bias and its drift (a constant bias is a
parabola in position that the chain's high-pass removes), scale-factor and axis misalignment errors,
gravity left over from an attitude error, and rotation of the board (the mount's jitter is a
translation, :mod:`.arm`). Determinism: the noise of frame ``k`` comes from
``default_rng([seed, 0x494D55, k])``, so the increments are a pure function of the mount's path.
"""

from __future__ import annotations

import numpy as np

from activevital.common.messages import MountImu, vec3

from .geometry import Pose
from .scenario import Scenario

__all__ = ["NOISE_RATE_HZ", "MountImuModel", "for_scenario"]

NOISE_RATE_HZ = 1000.0
"""[Hz] rate at which the accelerometer's white noise is drawn and integrated [A: a typical ODR]."""
_G = 9.80665
_STREAM = 0x494D55


class MountImuModel:
    """Increments of an accelerometer on the radar board, one pair per radar frame.

    Parameters
    ----------
    seed
        The scenario's seed (noise stream ``[seed, 0x494D55, frame_index]``).
    noise_ug_rthz
        [ug/sqrt(Hz)] white acceleration noise per axis; 0 gives the exact increments.
    """

    def __init__(self, seed: int, noise_ug_rthz: float) -> None:
        if not noise_ug_rthz >= 0:
            raise ValueError(f"noise_ug_rthz must be >= 0, got {noise_ug_rthz}")
        self._seed = seed
        self.noise_ug_rthz = float(noise_ug_rthz)
        self._sigma = noise_ug_rthz * 1e-6 * _G * np.sqrt(NOISE_RATE_HZ / 2.0)  # [m/s^2] per sample
        self._last: tuple[float, np.ndarray] | None = None  # (t, position) of the previous frame
        self._velocity = np.zeros(3)  # [m/s] base frame, over the previous interval

    def increments(self, frame_index: int, t_s: float, pose: Pose) -> tuple[np.ndarray, np.ndarray, float]:
        """(delta_v [m/s], delta_p [m], interval [s]) since the previous call, in the radar's axes.

        The first call (and a call whose time does not advance) starts a new path: zero increments
        over a zero interval.
        """
        position = pose.position()
        last, self._last = self._last, (t_s, position)
        if last is None or not t_s > last[0]:
            self._velocity = np.zeros(3)
            return np.zeros(3), np.zeros(3), 0.0
        interval = t_s - last[0]
        velocity = (position - last[1]) / interval
        delta_v = velocity - self._velocity
        delta_p = position - last[1] - self._velocity * interval
        self._velocity = velocity
        axes = pose.rotation()  # columns: boresight, left, up in the base frame
        delta_v, delta_p = axes.T @ delta_v, axes.T @ delta_p
        if self._sigma > 0:
            n = max(1, round(interval * NOISE_RATE_HZ))
            dt = interval / n
            rng = np.random.default_rng([self._seed, _STREAM, frame_index])
            accel = rng.normal(0.0, self._sigma, (n, 3))
            speed = np.cumsum(accel, axis=0) * dt  # velocity error at the end of each sample
            delta_v = delta_v + speed[-1]
            delta_p = delta_p + (speed.sum(axis=0) - 0.5 * speed[-1]) * dt  # trapezoids from v = 0
        return delta_v, delta_p, interval

    def sample(self, frame_index: int, t_s: float, pose: Pose) -> MountImu:
        """:meth:`increments` as the message field a radar frame carries."""
        delta_v, delta_p, interval = self.increments(frame_index, t_s, pose)
        return MountImu(
            delta_v_m_s=vec3(delta_v),
            delta_p_m=vec3(delta_p),
            interval_ns=round(interval * 1e9),
            accel_noise_ug_rthz=self.noise_ug_rthz,
        )


def for_scenario(scenario: Scenario) -> MountImuModel | None:
    """The board's accelerometer of ``scenario`` (``radar.imu_noise_ug_rthz``), None when it has none."""
    noise = scenario.radar.imu_noise_ug_rthz
    return None if noise is None else MountImuModel(scenario.seed, noise)
