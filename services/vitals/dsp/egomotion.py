"""The radar's own motion along its line of sight, from the arm's reported poses (ego-motion).

The radar rides on the arm, so every move of the arm adds its displacement along the line of sight to
the chest's range: a mount displaced by ``dp`` along the unit line of sight ``u`` shortens the range
``r`` by ``dp . u``, and the chest seems to have come that much closer (every chain here reads
displacement toward the radar from the phase, ``-phi lambda / (4 pi)``). The arm reports its
pose on ``arm/state`` (50 Hz); :func:`los_displacement_m` and :func:`slow_ego_motion_m` turn the
poses of one window into the displacement that motion added to the chest's, which a chain that uses it
(ours) takes out of its breathing branch.

What is and is not removed [A]:

- The line of sight is the window's mean boresight (yaw and pitch of ``arm/state``): the controller
  aims the boresight at the chest, and a few degrees of error change ``dp . u`` by under 1 %.
- Only the arm's slow motion is removed, and only from the breathing branch: the displacement is
  low-passed (zero-phase, Butterworth) below the heart band and subtracted from the chest displacement
  after the phase was unwrapped (the circle fit keeps the whole arc the motion traced). The breathing
  branch is where the arm's moves (millimetres to centimetres over about a second) turn into missed
  and extra breaths. Above the cut-off an arm's reported pose is not trusted to the tens of
  micrometres the heartbeat lives at: joint encoders are coarse at the end of a lever arm (a 17-bit
  encoder is 48 urad per count, 24 um at 0.5 m) and link flex is not in the kinematics, so the heart
  branch gets the chest as the radar saw it.
- Rotation of the mount about its own phase centre moves no range and is ignored; so is the small
  change of the line of sight while the chest stays in the beam.

The heart branch gets what the encoders cannot give from an accelerometer on the radar board instead:
each frame carries the board's preintegrated increments since the frame before
(:class:`~activevital.common.messages.MountImu`), and :func:`imu_toward_m` rebuilds the mount's path
along the boresight from them, high-passed (a double integral drifts as a random walk below a few
tenths of a hertz, and a bias is a parabola). The arm's tracking jitter lives in 0.5-5 Hz, where the
second derivative of the heart branch weighs it like a heartbeat; a chain that uses the path (ours)
subtracts it from the chest displacement of its heart branch. The boresight stands for the line of
sight as above (the controller aims it at the chest).
"""

from __future__ import annotations

import numpy as np
from scipy.signal import butter, sosfiltfilt, welch

__all__ = ["boresight", "imu_toward_m", "imu_wiener", "los_displacement_m", "slow_ego_motion_m"]


def boresight(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(n, 3) unit boresight vectors in the base frame: yaw about +z from +x, positive pitch down."""
    yaw = np.asarray(yaw_rad, float)
    pitch = np.asarray(pitch_rad, float)
    return np.stack([np.cos(pitch) * np.cos(yaw), np.cos(pitch) * np.sin(yaw), -np.sin(pitch)], axis=-1)


def los_displacement_m(
    stamps_ns: np.ndarray,
    arm_stamps_ns: np.ndarray,
    positions_m: np.ndarray,
    yaw_rad: np.ndarray,
    pitch_rad: np.ndarray,
    max_gap_s: float,
    max_hold_s: float,
) -> np.ndarray | None:
    """[m] The mount's displacement toward the chest at each of ``stamps_ns``, from its first value.

    ``arm_stamps_ns`` (ascending), ``positions_m`` (n, 3), ``yaw_rad`` and ``pitch_rad`` (n,) are the
    arm's reported poses. Positions are interpolated linearly to the frame stamps and held past the
    last pose. None when the poses do not cover the window: none within ``max_gap_s`` of its start, a
    gap longer than ``max_gap_s`` between two poses inside it, or the last one more than
    ``max_hold_s`` before its end (the arm is then unknown, and a guess would move the phase by what
    the arm did not do).
    """
    stamps = np.asarray(stamps_ns, np.int64)
    arm = np.asarray(arm_stamps_ns, np.int64)
    if stamps.size == 0 or arm.size == 0:
        return None
    positions = np.asarray(positions_m, float)
    if positions.shape != (arm.size, 3):
        raise ValueError(f"positions_m must have shape ({arm.size}, 3), got {positions.shape}")
    gap_ns = round(max_gap_s * 1e9)
    inside = (arm >= stamps[0] - gap_ns) & (arm <= stamps[-1])
    if not inside.any():
        return None
    used = arm[inside]
    if (
        used[0] - stamps[0] > gap_ns
        or stamps[-1] - used[-1] > round(max_hold_s * 1e9)
        or np.any(np.diff(used) > gap_ns)
    ):
        return None
    t = (stamps - stamps[0]).astype(float)
    ta = (arm - stamps[0]).astype(float)
    at_frames = np.stack([np.interp(t, ta, positions[:, k]) for k in range(3)], axis=1)
    direction = boresight(np.asarray(yaw_rad, float)[inside], np.asarray(pitch_rad, float)[inside]).mean(
        axis=0
    )
    direction /= np.linalg.norm(direction)
    return (at_frames - at_frames[0]) @ direction


def slow_ego_motion_m(displacement_m: np.ndarray, fs_hz: float, cutoff_hz: float) -> np.ndarray:
    """[m] The mount's displacement toward the chest (:func:`los_displacement_m`) low-passed below
    ``cutoff_hz`` (zero-phase, 4th-order Butterworth), from its first value.

    The chest seems to come as much closer as the mount moved toward it: a chain subtracts this from
    its chest displacement toward the radar.
    """
    d = np.asarray(displacement_m, float)
    if not (0.0 < cutoff_hz < fs_hz / 2.0):
        raise ValueError(f"cutoff_hz must lie in (0, {fs_hz / 2.0}) Hz, got {cutoff_hz}")
    if d.size < 2:
        return np.zeros_like(d)
    sos = butter(4, cutoff_hz, btype="lowpass", fs=fs_hz, output="sos")
    return _zero_phase(sos, d - d[0])


def _zero_phase(sos: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``sosfiltfilt`` with scipy's default padding (3 x the filter's length) where the window allows."""
    return sosfiltfilt(sos, x, padlen=min(3 * (2 * len(sos) + 1), x.size - 1))


def imu_toward_m(
    delta_v_m_s: np.ndarray, delta_p_m: np.ndarray, interval_s: np.ndarray, fs_hz: float, cutoff_hz: float
) -> np.ndarray:
    """[m] The mount's path along its boresight at each frame, from the frames' IMU increments.

    ``delta_v_m_s``, ``delta_p_m`` and ``interval_s`` (M,) are the boresight components of each frame's
    increments since the frame before (the first frame's are not used: the path starts there at rest).
    With ``v_k`` the velocity at frame k, ``p_k = p_(k-1) + v_(k-1) T_k + delta_p_k`` and
    ``v_k = v_(k-1) + delta_v_k``; the unknown starting velocity adds a line, so the path is detrended
    (quadratic: a bias is a parabola) and high-passed above ``cutoff_hz`` (zero-phase, 4th-order
    Butterworth). The mount moving along its boresight brings every range that much closer, so a
    chain subtracts this from its chest displacement toward the radar.
    """
    dv = np.asarray(delta_v_m_s, float)
    dp = np.asarray(delta_p_m, float)
    dt = np.asarray(interval_s, float)
    if not (dv.shape == dp.shape == dt.shape and dv.ndim == 1):
        raise ValueError(f"increments must be three equal 1-D arrays, got {dv.shape}, {dp.shape}, {dt.shape}")
    if not (0.0 < cutoff_hz < fs_hz / 2.0):
        raise ValueError(f"cutoff_hz must lie in (0, {fs_hz / 2.0}) Hz, got {cutoff_hz}")
    m = dv.size
    if m < 4:
        return np.zeros(m)
    velocity = np.concatenate(([0.0], np.cumsum(dv[1:])))  # v_k from v_0 = 0
    steps = velocity[:-1] * dt[1:] + dp[1:]
    path = np.concatenate(([0.0], np.cumsum(steps)))
    t = np.arange(m, dtype=float)
    path = path - np.polyval(np.polyfit(t, path, 2), t)
    sos = butter(4, cutoff_hz, btype="highpass", fs=fs_hz, output="sos")
    return _zero_phase(sos, path)


def imu_wiener(
    path_m: np.ndarray,
    delta_v_m_s: np.ndarray,
    interval_s: np.ndarray,
    fs_hz: float,
    noise_ug_rthz: float,
    segment_s: float = 4.0,
    oversubtraction: float = 2.0,
) -> tuple[np.ndarray, float]:
    """The IMU's path (:func:`imu_toward_m`) with each frequency kept by how far its motion stands
    above the accelerometer's noise; returns (path [m], mean gain over 0.5-5 Hz) [A].

    Subtracting ``G`` times a reference holding the mount's motion ``J`` and noise ``N`` leaves
    ``(1 - G)^2 J + G^2 N``, least at ``G = J / (J + N) = 1 - N / M`` with ``M`` what the reference
    measured. The spectra are those of the mean acceleration per frame (``delta_v / T``, ``path_m``'s
    own frames): ``M(f)`` by Welch over ``segment_s`` segments (Hann, half overlap), ``N`` the white
    floor ``(noise g)^2`` per Hz the datasheet's density gives a boxcar-averaged, frame-rate sequence.
    The arm's jitter (flat in displacement over 0.5-5 Hz) rises as ``f^2`` in acceleration, so a
    typical MEMS part sees it above about 1.5 Hz and not at a 1 Hz heartbeat, where subtracting it
    would only add noise to the chest; on a still mount ``G`` is 0 nearly everywhere.

    The weight used is ``1 - oversubtraction N / M``: a Welch estimate over a 20 s window scatters by a
    third either way, so with ``N`` itself half the frequencies of a still mount would keep some noise.
    Over-subtraction (Berouti, Schwartz and Makhoul, ICASSP 1979, for spectral subtraction) by 2 keeps
    nothing there; chosen on development seeds 1000 and 1100 (docs/results.md) [A, V].
    """
    path = np.asarray(path_m, float)
    dv = np.asarray(delta_v_m_s, float)
    dt = np.asarray(interval_s, float)
    if not (path.shape == dv.shape == dt.shape and path.ndim == 1):
        raise ValueError(
            f"path and increments must be equal 1-D arrays, got {path.shape}, {dv.shape}, {dt.shape}"
        )
    if not (dt[1:] > 0).all() or not noise_ug_rthz >= 0 or not oversubtraction >= 1:
        raise ValueError(
            "need positive intervals after the first frame, a noise density >= 0 and oversubtraction >= 1"
        )
    m = path.size
    per_segment = min(m - 1, round(segment_s * fs_hz))
    if per_segment < 16:
        return np.zeros(m), 0.0
    freqs, measured = welch(dv[1:] / dt[1:], fs=fs_hz, window="hann", nperseg=per_segment)
    floor = (noise_ug_rthz * 1e-6 * 9.80665) ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(measured > 0, np.clip(1.0 - oversubtraction * floor / measured, 0.0, 1.0), 0.0)
    bins = np.fft.rfftfreq(m, 1.0 / fs_hz)
    kept = np.fft.irfft(np.fft.rfft(path) * np.interp(bins, freqs, gain), m)
    band = (freqs >= 0.5) & (freqs <= 5.0)
    return kept, float(gain[band].mean()) if band.any() else 0.0
