"""End-to-end tests of the vitals pipeline on a synthetic real-ADC cube with an analytic target."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from activevital.common.messages import (
    SPEED_OF_LIGHT_M_S,
    ChestAnchor,
    ControllerState,
    ControllerStatus,
    Header,
    RadarConfig,
    RadarFrame,
)
from activevital.services.vitals.pipeline import VitalsPipeline, VitalsSettings

BREATH_HZ = 0.25  # 15 / min
HEART_HZ = 1.2  # 72 bpm
FRAME_S = 0.05


def make_config(chirps: int = 4, samples: int = 128) -> RadarConfig:
    return RadarConfig(
        header=Header(stamp_ns=0),
        start_frequency_hz=57.5e9,
        slope_hz_per_s=91.5e12,
        sample_rate_hz=2e6,
        samples_per_chirp=samples,
        chirps_per_frame=chirps,
        chirp_repetition_s=71.8e-6,
        frame_period_s=FRAME_S,
        num_rx=3,
    )


def synth_cube(
    config: RadarConfig,
    duration_s: float,
    *,
    range_m: float = 1.0,
    breath_pp_m: float = 5e-3,
    heart_pp_m: float = 0.3e-3,
    snr_db: float = 20.0,
    seed: int = 0,
    start_s: float = 0.0,
    movement: tuple[float, float, float] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """ADC cube (frames, rx, chirps, samples) int16 of a point target at ``range_m`` plus clutter.

    The chest moves toward the radar by ``breath_pp_m/2 cos(2 pi f_r t)`` (breath peaks at t = k / f_r)
    and ``heart_pp_m/2 cos(2 pi f_h t)``. Noise is set so that the chest bin of the chirp-averaged,
    Hann-windowed range profile has ``snr_db`` per receiver: SNR = A^2 N C / (6 sigma^2).
    ``movement`` (start [s], duration [s], amplitude [m]): a body movement, the chest stepping toward the
    radar by the amplitude along a raised cosine, as the simulator's movements do.
    Returns the cube and the frame stamps [ns].
    """
    rng = np.random.default_rng(seed)
    frames = round(duration_s / config.frame_period_s)
    t = start_s + np.arange(frames) * config.frame_period_s
    n = config.samples_per_chirp
    c = config.chirps_per_frame
    t_fast = np.arange(n) / config.sample_rate_hz
    f0 = config.start_frequency_hz
    s = config.slope_hz_per_s
    chest = (
        range_m
        - 0.5 * breath_pp_m * np.cos(2 * np.pi * BREATH_HZ * t)
        - 0.5 * heart_pp_m * np.cos(2 * np.pi * HEART_HZ * t)
    )
    if movement is not None:
        begin, length, amplitude_m = movement
        progress = np.clip((t - begin) / length, 0.0, 1.0)
        chest = chest - amplitude_m * 0.5 * (1.0 - np.cos(np.pi * progress))
    rx_phase = np.array([0.0, 0.9, 1.8])[None, :, None]
    amplitude = 1.0

    def static_echo(range_m: float, a: float) -> np.ndarray:
        tau = 2.0 * range_m / SPEED_OF_LIGHT_M_S
        return a * np.cos(2 * np.pi * (f0 * tau + s * tau * t_fast))[None, None, :]

    tau = 2.0 * chest[:, None] / SPEED_OF_LIGHT_M_S
    argument = 2 * np.pi * (f0 * tau + s * tau * t_fast[None, :])
    signal = amplitude * np.cos(argument[:, None, :] + rx_phase)  # (frames, rx, samples)
    # Tx-Rx leakage and a chair back behind the subject: static clutter
    signal = signal + static_echo(0.05, 2.0) + static_echo(range_m + 0.35, 0.7)
    sigma = amplitude * np.sqrt(n * c / (6.0 * 10 ** (snr_db / 10)))
    cube = signal[:, :, None, :] + sigma * rng.standard_normal((frames, 3, c, n))
    adc = np.clip(np.round(cube * 2000.0), -32768, 32767).astype(np.int16)
    return adc, np.round(t * 1e9).astype(np.int64)


def frames_of(config: RadarConfig, adc: np.ndarray, stamps: np.ndarray) -> list[RadarFrame]:
    config_id = config.config_id()
    return [
        RadarFrame(header=Header(stamp_ns=int(st), seq=i), config_id=config_id, frame_index=i, adc=adc[i])
        for i, st in enumerate(stamps)
    ]


def run(pipeline: VitalsPipeline, frames: list[RadarFrame]) -> list:
    out = []
    for frame in frames:
        out += pipeline.push_frame(frame)
    return out


@pytest.fixture(scope="module")
def recording() -> tuple[RadarConfig, list[RadarFrame]]:
    config = make_config()
    adc, stamps = synth_cube(config, 40.0)
    return config, frames_of(config, adc, stamps)


def test_hr_and_br_of_a_point_target_at_one_metre(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    out = run(pipeline, frames)
    # windows end on the 2 s grid from 20 s: 20, 22, ..., 38 (40 s needs a frame at 40 s)
    assert [e.header.stamp_ns / 1e9 for e, _ in out] == pytest.approx(np.arange(20.0, 40.0, 2.0))
    for estimate, waveform in out:
        assert estimate.hr_valid and estimate.br_valid, estimate.flags
        assert abs(estimate.hr_bpm - 72.0) < 2.0
        assert abs(estimate.br_bpm - 15.0) < 1.0
        assert abs(estimate.range_m - 1.0) < 0.03
        assert estimate.frames == 400
        # true breath peaks (chest nearest the radar) at multiples of 4 s
        peaks = np.array(estimate.breath_peak_times_ns) / 1e9
        assert peaks.size >= 4
        np.testing.assert_allclose(peaks, 4.0 * np.round(peaks / 4.0), atol=0.1)
        np.testing.assert_allclose(estimate.breath_intervals_s, 4.0, atol=0.1)
        assert waveform.breath_mm.shape == (400,)
        assert 4.0 < np.ptp(waveform.breath_mm[40:-40]) < 6.0  # 5 mm peak to peak
    assert pipeline.counters["frames"] == 800
    assert pipeline.counters["windows"] == len(out)


@pytest.mark.parametrize(
    ("algorithm", "setting", "refuses_hr"),
    [
        ("activevital", None, False),  # ours: the HR gate judges it (quality.HR_GATE_JUDGES_BODY_MOTION)
        ("activevital", True, True),
        ("second-order-de", None, True),  # a baseline: body motion refuses its HR
        ("second-order-de", False, False),
    ],
)
def test_body_motion_refuses_the_breathing_rate_and_leaves_our_heart_rate_to_its_gate(
    algorithm, setting, refuses_hr
) -> None:
    # A 10 mm step of the chest in 0.5 s at 30 s: the windows holding it are flagged "motion" and their
    # BR refused (a step reads as half a breath); our HR is judged by the HR's own quality gate, a
    # baseline's is refused, unless the setting says otherwise.
    config = make_config()
    adc, stamps = synth_cube(config, 46.0, movement=(30.0, 0.5, 10e-3))
    pipeline = VitalsPipeline(VitalsSettings(algorithm=algorithm, body_motion_refuses_hr=setting))
    pipeline.set_config(config)
    out = [e for e, _ in run(pipeline, frames_of(config, adc, stamps))]
    moved = [e for e in out if e.window_start_ns <= 30.5e9 and e.window_end_ns >= 30.0e9]
    still = [e for e in out if e.window_end_ns < 30.0e9]
    assert moved and still and all("motion" in e.flags for e in moved)
    assert all(not e.br_valid for e in moved) and all(e.br_valid and e.hr_valid for e in still)
    if refuses_hr:
        assert not any(e.hr_valid for e in moved)
    else:
        # the quality gate alone decides; ours passes this clean 72 bpm heart through the step
        assert all(e.hr_valid == ("low_quality" not in e.flags and "hr_jump" not in e.flags) for e in moved)
        trusted = [e for e in moved if e.hr_valid]
        assert all(abs(e.hr_bpm - 72.0) < 2.0 for e in trusted)
        assert trusted or algorithm != "activevital"


def test_all_zero_stream_is_invalid() -> None:
    config = make_config()
    stamps = np.arange(440) * 50_000_000
    frames = frames_of(config, np.zeros((440, 3, 4, 128), dtype=np.int16), stamps)
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    out = run(pipeline, frames)
    assert out
    for estimate, _ in out:
        assert not estimate.hr_valid and not estimate.br_valid
        assert estimate.hr_bpm is None and estimate.br_bpm is None
        assert "zeros" in estimate.flags


def _anchor(stamp_ns: int, depth_m: float) -> ChestAnchor:
    return ChestAnchor(
        header=Header(stamp_ns=stamp_ns),
        valid=True,
        u_px=320,
        v_px=240,
        depth_m=depth_m,
        image_width=640,
        image_height=480,
    )


def test_estimates_do_not_depend_on_when_anchors_arrive(recording) -> None:
    config, frames = recording
    anchors = [_anchor(i * 200_000_000, 1.0) for i in range(200)]  # 5 Hz
    results = []
    for latency_frames in (0, 5):  # the anchor arrives with its frame, or 250 ms (< guard) later
        pipeline = VitalsPipeline()
        pipeline.set_config(config)
        out = []
        pending = list(anchors)
        for i, frame in enumerate(frames):
            while (
                pending and pending[0].header.stamp_ns <= frames[max(i - latency_frames, 0)].header.stamp_ns
            ):
                pipeline.push_anchor(pending.pop(0))
            out += pipeline.push_frame(frame)
        results.append([e.model_dump() for e, _ in out])
        assert pipeline.counters["late_context"] == 0
    assert results[0] == results[1]
    assert results[0][0]["hr_valid"]


def test_anchor_depth_gates_the_chest_bin(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    # a camera depth of 1.3 m puts the gate at [1.15, 1.55] m: the chair back at 1.35 m wins
    pipeline.push_anchor(_anchor(0, 1.3))
    out = run(pipeline, frames)
    assert abs(out[0][0].range_m - 1.35) < 0.03


def test_arm_motion_marks_the_windows_it_falls_in(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    moving = ControllerStatus(
        header=Header(stamp_ns=30_000_000_000),
        state=ControllerState.ALIGN,
        paradigm="active",
        arm_moving=True,
    )
    pipeline.push_controller_status(moving)
    out = run(pipeline, frames)
    for estimate, _ in out:
        # windows [T-20, T) with T - 0.5 s >= 30 s contain the move
        hit = estimate.window_start_ns <= 30e9 <= estimate.header.stamp_ns - 0.5e9
        assert ("arm_motion" in estimate.flags) == hit
        assert estimate.hr_valid == (not hit)


def test_a_window_says_when_its_arm_motion_ended(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    for stamp_s, moving in ((30.0, True), (32.0, False)):
        pipeline.push_controller_status(
            ControllerStatus(
                header=Header(stamp_ns=round(stamp_s * 1e9)),
                state=ControllerState.ALIGN if moving else ControllerState.HOLD,
                paradigm="active",
                arm_moving=moving,
            )
        )
    out = run(pipeline, frames)
    hits = [e for e, _ in out if "arm_motion" in e.flags]
    assert hits
    for estimate, _ in out:
        if estimate not in hits:
            assert estimate.motion_end_ns is None
        elif estimate.header.stamp_ns - 0.5e9 >= 32e9:
            assert estimate.motion_end_ns == 32_000_000_000  # the status that said it stopped
        else:  # still moving at the window's last frame
            assert estimate.motion_end_ns == estimate.window_end_ns


def test_time_jump_resets_and_is_flagged(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    first = run(pipeline, frames[:500])  # 25 s: windows at 20, 22, 24
    assert len(first) == 3
    later = [
        RadarFrame(
            header=Header(stamp_ns=f.header.stamp_ns + 100_000_000_000),
            config_id=f.config_id,
            frame_index=f.frame_index,
            adc=f.adc,
        )
        for f in frames
    ]
    out = run(pipeline, later)
    assert pipeline.counters["time_jumps"] == 1
    # no window spans the jump: the first after it ends 20 s after the new start
    assert out[0][0].header.stamp_ns == 120_000_000_000
    assert "time_jump" in out[0][0].flags
    assert all("time_jump" not in e.flags for e, _ in out[1:])
    backwards = run(pipeline, frames[:10])
    assert backwards == [] and pipeline.counters["time_jumps"] == 2


def test_short_gap_is_filled_and_flagged(recording) -> None:
    config, frames = recording
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    out = run(pipeline, frames[:300] + frames[302:])  # two lost frames
    assert pipeline.counters["gaps"] == 1 and pipeline.counters["gap_frames"] == 2
    assert pipeline.counters["time_jumps"] == 0
    assert "gap" in out[0][0].flags and out[0][0].frames == 400
    assert abs(out[0][0].hr_bpm - 72.0) < 2.0


def test_other_config_frames_are_counted_and_ignored(recording) -> None:
    _, frames = recording
    pipeline = VitalsPipeline()
    assert pipeline.push_frame(frames[0]) == []
    assert pipeline.counters["no_config"] == 1
    pipeline.set_config(make_config(chirps=8))
    assert pipeline.push_frame(frames[0]) == []
    assert pipeline.counters["config_mismatch"] == 1


def test_replay_is_bit_identical(recording) -> None:
    config, frames = recording
    dumps = []
    for _ in range(2):
        pipeline = VitalsPipeline()
        pipeline.set_config(config)
        dumps.append(
            [(e.model_dump(), w.breath_mm.tobytes(), w.heart_mm.tobytes()) for e, w in run(pipeline, frames)]
        )
    assert dumps[0] == dumps[1]


class HalvedOnce:
    """Wraps the pipeline's algorithm and reports half its heart rate in window ``at`` only."""

    def __init__(self, inner, at: int) -> None:
        self.inner, self.name, self.at, self.calls = inner, inner.name, at, 0

    def estimate(self, *args, **kwargs):
        result = self.inner.estimate(*args, **kwargs)
        self.calls += 1
        if self.calls - 1 == self.at:
            result = dataclasses.replace(result, hr_bpm=result.hr_bpm / 2.0)
        return result


@pytest.mark.parametrize(
    ("settings", "held"),
    [
        ({}, True),  # 36 bpm, 2 s after a valid 72 bpm: a 36 bpm jump > 15
        ({"hr_max_jump_bpm": 40.0}, False),  # within the allowed jump
        ({"hr_max_jump_bpm": 0.0}, False),  # rule off
        ({"hr_jump_memory_s": 1.0}, False),  # the previous valid window (2 s back) is forgotten
        ({"algorithm": "second-order-de"}, False),  # the rule is ours: a baseline has none
        ({"algorithm": "second-order-de", "hr_max_jump_bpm": 15.0}, True),  # unless the setting says so
    ],
)
def test_a_heart_rate_jump_from_the_last_valid_window_is_held(recording, settings, held) -> None:
    config, frames = recording
    pipeline = VitalsPipeline(VitalsSettings(**settings))
    pipeline.algorithm = HalvedOnce(pipeline.algorithm, at=3)
    pipeline.set_config(config)
    out = [e for e, _ in run(pipeline, frames)]
    assert len(out) == 10
    assert (not out[3].hr_valid) == held and ("hr_jump" in out[3].flags) == held
    assert out[3].hr_bpm == (None if held else pytest.approx(out[2].hr_bpm / 2.0, abs=1.0))
    # a held window is never the prior: the next one is compared with window 2 and is valid
    assert all(e.hr_valid and "hr_jump" not in e.flags for i, e in enumerate(out) if i != 3)


def test_flush_gives_one_window_for_a_short_record() -> None:
    config = make_config()
    adc, stamps = synth_cube(config, 15.0, seed=3)
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    assert run(pipeline, frames_of(config, adc, stamps)) == []
    ((estimate, _),) = pipeline.flush()
    assert estimate.frames == 300 and estimate.br_valid
    assert abs(estimate.br_bpm - 15.0) < 1.0
    assert pipeline.flush() == []  # once only


def test_unknown_algorithm_is_refused() -> None:
    with pytest.raises(ValueError, match="choose one of activevital"):
        VitalsSettings(algorithm="nope")
    with pytest.raises(ValueError):
        VitalsSettings(window_sec=3)  # extra fields are refused


INFINEON = "/work/shared/data/bgt60tr13c-breathing/radar.npy"


def test_real_infineon_recording_gives_a_plausible_breathing_rate() -> None:
    """19.8 s of a real BGT60TR13C (uint16 12-bit, 8 chirps x 64 samples, 12.94 Hz): ~14.5 / min at ~0.3 m."""
    import os

    if not os.path.exists(INFINEON):
        pytest.skip("the shared Infineon recording is not present")
    cube = np.load(INFINEON)
    config = RadarConfig(
        header=Header(stamp_ns=0),
        model="BGT60TR13C",
        start_frequency_hz=58e9,
        slope_hz_per_s=5.5e9 / 32e-6,  # the 5.5 GHz sweep over the 64 samples at 2 MHz [A]
        sample_rate_hz=2e6,
        samples_per_chirp=64,
        chirps_per_frame=8,
        chirp_repetition_s=591.1e-6,
        frame_period_s=0.07726884633302689,
        num_rx=3,
        adc_bits=12,
        sample_dtype="uint16",
    )
    stamps = np.round(np.arange(cube.shape[0]) * config.frame_period_s * 1e9).astype(np.int64)
    pipeline = VitalsPipeline()
    pipeline.set_config(config)
    assert run(pipeline, frames_of(config, cube, stamps)) == []  # shorter than the 20 s window
    ((estimate, _),) = pipeline.flush()
    assert estimate.br_valid and 13.0 < estimate.br_bpm < 16.0
    assert 0.25 < estimate.range_m < 0.4
    assert not {"zeros", "saturated", "stuck_rx"} & set(estimate.flags)


@pytest.mark.parametrize("name", ["activevital", "second-order-de", "ti"])
def test_each_algorithm_is_gated_by_its_own_threshold_unless_the_setting_overrides_it(
    recording, name, monkeypatch
) -> None:
    from activevital.services.vitals import quality

    config, frames = recording

    def estimates(**settings) -> list:
        pipeline = VitalsPipeline(VitalsSettings(algorithm=name, **settings))
        pipeline.set_config(config)
        return [e for e, _ in run(pipeline, frames)]

    baseline = estimates()
    assert all(e.hr_valid for e in baseline)
    qualities = [e.hr_quality_db for e in baseline]
    # raise this algorithm's own threshold above its best window: every HR is held
    bands = len(quality.HR_GATE_RATE_EDGES_BPM) + 1
    monkeypatch.setitem(quality.HR_QUALITY_THRESHOLDS, name, (max(qualities) + 1.0,) * bands)
    assert not any(e.hr_valid for e in estimates())
    # the setting overrides the table for one run
    assert all(e.hr_valid for e in estimates(hr_min_quality_db=min(qualities) - 1.0))


def test_a_window_is_gated_by_the_gate_of_its_own_rate_band(recording, monkeypatch) -> None:
    """``HR_QUALITY_THRESHOLDS`` holds one gate per rate band; the window's HR picks which one holds."""
    from activevital.services.vitals import quality

    config, frames = recording
    name = "second-order-de"

    def estimates() -> list:
        pipeline = VitalsPipeline(VitalsSettings(algorithm=name))
        pipeline.set_config(config)
        return [e for e, _ in run(pipeline, frames)]

    baseline = estimates()
    bands = {quality.hr_rate_band(e.hr_ungated_bpm) for e in baseline}
    assert len(bands) == 1  # one steady heart: every window in one band
    (band,) = bands
    count = len(quality.HR_GATE_RATE_EDGES_BPM) + 1
    open_gate, shut = -100.0, 100.0
    # shut only in the windows' band: none passes; shut everywhere else: all pass
    monkeypatch.setitem(
        quality.HR_QUALITY_THRESHOLDS, name, tuple(shut if k == band else open_gate for k in range(count))
    )
    assert not any(e.hr_valid for e in estimates())
    monkeypatch.setitem(
        quality.HR_QUALITY_THRESHOLDS, name, tuple(open_gate if k == band else shut for k in range(count))
    )
    assert all(e.hr_valid for e in estimates())


def test_a_radar_on_the_arm_takes_the_arm_gate_and_a_fixed_mount_the_fixed_one(
    recording, monkeypatch
) -> None:
    """Arm states in the window (or the one before it) select ``HR_QUALITY_THRESHOLDS_ON_ARM``."""
    from activevital.common.messages import ArmState, Header
    from activevital.services.vitals import quality

    config, frames = recording
    name = "second-order-de"  # no ego-motion step: the arm states change nothing but the gate

    def estimates(arm: bool) -> list:
        pipeline = VitalsPipeline(VitalsSettings(algorithm=name))
        pipeline.set_config(config)
        out = []
        for frame in frames:
            if arm:
                stamp = frame.header.stamp_ns
                pipeline.push_context(
                    ArmState(
                        header=Header(stamp_ns=stamp, frame_id="base"),
                        position_m=(0.0, 0.0, 0.5),
                        yaw_rad=0.0,
                        pitch_rad=0.0,
                    )
                )
            out += [e for e, _ in pipeline.push_frame(frame)]
        return out

    qualities = [e.hr_quality_db for e in estimates(arm=False)]
    bands = len(quality.HR_GATE_RATE_EDGES_BPM) + 1
    monkeypatch.setitem(quality.HR_QUALITY_THRESHOLDS, name, (max(qualities) + 1.0,) * bands)
    monkeypatch.setitem(quality.HR_QUALITY_THRESHOLDS_ON_ARM, name, (min(qualities) - 1.0,) * bands)
    fixed, on_arm = estimates(arm=False), estimates(arm=True)
    assert [e.hr_quality_db for e in on_arm] == qualities  # the same windows, only the gate differs
    assert not any(e.hr_valid for e in fixed)
    assert all(e.hr_valid for e in on_arm)
    with pytest.raises(ValueError, match="mount"):
        quality.hr_quality_threshold(name, "tripod", hr_bpm=70.0)  # type: ignore[arg-type]


class Recorder:
    """Wraps the pipeline's algorithm and keeps the stamps it was given, and its resets."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.stamps, self.resets = inner, inner.name, [], 0

    def estimate(self, *args, **kwargs):
        self.stamps.append(kwargs["stamps_ns"])
        return self.inner.estimate(*args, **kwargs)

    def reset(self) -> None:
        self.resets += 1
        self.inner.reset()


def test_the_pipeline_hands_each_window_its_frame_stamps_and_resets_the_algorithm_on_a_time_jump(
    recording,
) -> None:
    config, frames = recording
    pipeline = VitalsPipeline(VitalsSettings(algorithm="ti"))
    recorder = Recorder(pipeline.algorithm)
    pipeline.algorithm = recorder
    pipeline.set_config(config)
    run(pipeline, frames[:500])
    resets = recorder.resets
    stamps = [f.header.stamp_ns for f in frames]
    for window in recorder.stamps:
        first = stamps.index(int(window[0]))
        np.testing.assert_array_equal(window, stamps[first : first + window.size])
    # TI's filters ran on: the second window's outputs over the first one's frames are the first's
    ti = recorder.inner
    assert ti._stream.stamps_ns is not None and ti._stream.stamps_ns[-1] == recorder.stamps[-1][-1]
    pipeline.push_frame(frames[10])  # a stamp going backwards: a time jump
    assert recorder.resets == resets + 1 and ti._stream.stamps_ns is None
