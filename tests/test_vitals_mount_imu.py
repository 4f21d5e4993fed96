"""The radar board's accelerometer: its increments (``sim/imu.py``), the mount's path rebuilt from them
and weighed against their noise (``services/vitals/dsp/egomotion.py``), and our heart branch with and
without them through the pipeline on the real simulator."""

from __future__ import annotations

import math

import numpy as np
import pytest

from activevital.common import codec
from activevital.common.messages import Header, MountImu, RadarFrame
from activevital.evaluation import tables
from activevital.evaluation.protocol import score_paper_protocol
from activevital.services.vitals import algorithms
from activevital.services.vitals.dsp.egomotion import imu_toward_m, imu_wiener
from activevital.services.vitals.pipeline import VitalsPipeline, VitalsSettings
from activevital.sim.arm import ArmModel
from activevital.sim.geometry import Pose
from activevital.sim.imu import MountImuModel
from activevital.sim.radar import RadarSimulator
from activevital.sim.scenario import random_scenarios
from activevital.sim.truth import TruthStream
from activevital.sim.world import World

SEED = 1500
"""A development seed (docs/results.md): these tests check a mechanism, nothing is tuned on them."""
FS = 20.0


def _increments(model: MountImuModel, poses: list[Pose]) -> np.ndarray:
    """(M, 2) boresight delta_v, delta_p of each frame (one every 1 / FS s)."""
    out = []
    for k, pose in enumerate(poses):
        dv, dp, _ = model.increments(k, k / FS, pose)
        out.append((dv[0], dp[0]))
    return np.asarray(out)


def test_the_increments_rebuild_the_mounts_path_along_its_boresight_and_nothing_across() -> None:
    t = np.arange(0, 20, 1 / FS)
    yaw = math.radians(25.0)
    axes = Pose((0.0, 0.0, 1.0), yaw_rad=yaw).rotation()
    along = 0.03e-3 * np.sin(2 * np.pi * 1.3 * t) + 0.02e-3 * np.sin(2 * np.pi * 3.1 * t + 1.0)
    across = 0.5e-3 * np.sin(2 * np.pi * 2.0 * t)  # sideways and up: no range changes
    slow = 5e-3 * t / 20  # a slow drift toward the chest: below the high-pass
    poses = [
        Pose(
            tuple(np.array([0.0, 0.0, 1.0]) + (a + s) * axes[:, 0] + c * (axes[:, 1] + axes[:, 2])),
            yaw_rad=yaw,
        )
        for a, c, s in zip(along, across, slow, strict=True)
    ]
    inc = _increments(MountImuModel(SEED, 0.0), poses)
    path = imu_toward_m(inc[:, 0], inc[:, 1], np.full(t.size, 1 / FS), FS, 0.4)
    inner = slice(60, -60)
    assert np.abs(path - along)[inner].max() < 0.03 * np.abs(along).max()
    # what a chain would subtract without the boresight projection would carry the sideways motion
    assert np.abs(path)[inner].max() < 1.2 * np.abs(along).max()


def _wiener(
    model: MountImuModel, positions: np.ndarray, noise_ug_rthz: float
) -> tuple[np.ndarray, np.ndarray, float]:
    """(path as measured, path kept, mean gain) for a mount moving along x through ``positions``."""
    inc = np.array([model.increments(k, k / FS, Pose((x, 0.0, 1.0)))[:2] for k, x in enumerate(positions)])[
        :, :, 0
    ]
    dt = np.full(positions.size, 1 / FS)
    path = imu_toward_m(inc[:, 0], inc[:, 1], dt, FS, 0.4)
    kept, gain = imu_wiener(path, inc[:, 0], dt, FS, noise_ug_rthz)
    return path, kept, gain


def test_the_wiener_weights_keep_motion_above_the_noise_and_drop_the_noise() -> None:
    n = 400
    t = np.arange(n) / FS
    # a still mount: the path is the accelerometer's noise alone, and next to nothing of it is kept
    path, kept, gain = _wiener(MountImuModel(SEED, 70.0), np.zeros(n), 70.0)
    assert gain < 0.15
    assert np.std(kept) < 0.3 * np.std(path)
    # the same part told it is ten times quieter than it is takes its noise for motion
    _, kept, gain = _wiener(MountImuModel(SEED, 70.0), np.zeros(n), 7.0)
    assert gain > 0.8
    # a 3 Hz jitter well above the noise is kept nearly whole; a 0.05 um one at 1 Hz is below it
    strong = 0.05e-3 * np.sin(2 * np.pi * 3.0 * t)
    _, kept, _ = _wiener(MountImuModel(SEED, 70.0), strong, 70.0)
    assert np.std(kept - strong) < 0.1 * np.std(strong)
    weak = 0.05e-6 * np.sin(2 * np.pi * 1.0 * t)
    path, kept, _ = _wiener(MountImuModel(SEED, 70.0), weak, 70.0)
    assert np.std(kept) < 0.3 * np.std(path)
    with pytest.raises(ValueError, match="equal 1-D"):
        imu_wiener(np.zeros(10), np.zeros(9), np.full(9, 0.05), FS, 70.0)


def _jittering_mount_recording(jitter_mm: float, duration_s: float = 60.0) -> tables.Recording:
    """A seated subject (static paradigm) in front of a radar whose mount jitters like the simulated arm
    (band-limited 0.5-5 Hz, ``jitter_mm`` rms per axis), its frames carrying the board's IMU increments."""
    base = tables.static_scenario(random_scenarios(1, SEED, duration_s=duration_s)[0])
    scenario = base.model_copy(update={"arm": base.arm.model_copy(update={"jitter_mm": jitter_mm})})
    world = World(scenario)
    radar = RadarSimulator(scenario, world)
    config = radar.config
    rec = tables.Recording(scenario.name, "static", config)
    truths = TruthStream(scenario, world)
    arm = ArmModel(scenario)
    imu = MountImuModel(scenario.seed, 70.0)
    period_ns = round(config.frame_period_s * 1e9)
    for k in range(round(duration_s / config.frame_period_s)):
        t = k * period_ns / 1e9
        pose = arm.pose
        rec.frames.append(
            RadarFrame(
                header=Header(stamp_ns=k * period_ns, frame_id="radar", seq=k),
                config_id=config.config_id(),
                frame_index=k,
                adc=radar.frame(k, t, pose),
                imu=imu.sample(k, t, pose),
            )
        )
        rec.truths.extend(truths.due(t, pose))
        for _ in range(round(config.frame_period_s / 0.01)):
            arm.step(0.01)
    return rec


def _run(rec: tables.Recording, settings: VitalsSettings) -> tuple[list, dict[str, int]]:
    pipeline = VitalsPipeline(settings)
    pipeline.set_config(rec.config)
    estimates = [e for frame in rec.frames for e, _ in pipeline.push_frame(frame)]
    return estimates, pipeline.counters


def test_the_imu_takes_the_arms_jitter_out_of_our_heart_branch() -> None:
    # four times the design's jitter, so that this subject's heart rate visibly suffers from it
    rec = _jittering_mount_recording(0.08)
    scores = {}
    for on in (False, True):
        estimates, counters = _run(rec, VitalsSettings(mount_imu=on))
        assert counters["imu_windows"] == (len(estimates) if on else 0)
        scored = score_paper_protocol(estimates, rec.truths)
        scores[on] = float(np.mean(np.abs(scored["hr_errors_bpm"])))
    assert scores[True] < 0.5, scores
    assert scores[True] < 0.4 * scores[False], scores


def test_a_still_mount_gets_no_noise_from_its_imu() -> None:
    rec = _jittering_mount_recording(0.0, duration_s=30.0)
    on, counters = _run(rec, VitalsSettings(mount_imu=True))
    off, _ = _run(rec, VitalsSettings(mount_imu=False))
    assert counters["imu_windows"] == len(on) and counters["imu_below_noise"] >= len(on) // 2
    assert [e.hr_ungated_bpm for e in on] == pytest.approx([e.hr_ungated_bpm for e in off], abs=0.5)


def test_a_window_with_a_frame_without_increments_is_left_uncorrected_and_counted() -> None:
    rec = _jittering_mount_recording(0.02, duration_s=40.0)
    rec.frames[100] = rec.frames[100].model_copy(update={"imu": None})  # at 5 s: in the first 3 windows
    estimates, counters = _run(rec, VitalsSettings())
    assert counters["imu_skipped"] == 3 and counters["imu_windows"] >= 5
    assert counters["imu_skipped"] + counters["imu_windows"] == len(estimates)


def test_only_our_chain_uses_the_imu_and_frames_carry_it_through_the_codec() -> None:
    users = [name for name in algorithms.names() if getattr(algorithms.get(name), "uses_mount_imu", False)]
    assert users == ["activevital"]
    imu = MountImu(
        delta_v_m_s=(1e-4, 0.0, -2e-4),
        delta_p_m=(3e-6, 0.0, 0.0),
        interval_ns=50_000_000,
        accel_noise_ug_rthz=70.0,
    )
    frame = RadarFrame(
        header=Header(stamp_ns=1),
        config_id="c",
        frame_index=0,
        adc=np.zeros((1, 2, 4), np.int16),
        imu=imu,
    )
    assert codec.decode(codec.encode(frame), RadarFrame).imu == imu
    bare = frame.model_copy(update={"imu": None})
    assert codec.decode(codec.encode(bare), RadarFrame).imu is None
