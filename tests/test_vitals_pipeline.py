"""End-to-end tests of the vitals pipeline on a synthetic real-ADC cube with an analytic target."""

from __future__ import annotations

import numpy as np
import pytest

from activevital.common.messages import (
    SPEED_OF_LIGHT_M_S,
    ChestAnchor,
    ControllerStatus,
    ControllerState,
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
) -> tuple[np.ndarray, np.ndarray]:
    """ADC cube (frames, rx, chirps, samples) int16 of a point target at ``range_m`` plus clutter.

    The chest moves toward the radar by ``breath_pp_m/2 cos(2 pi f_r t)`` (breath peaks at t = k / f_r)
    and ``heart_pp_m/2 cos(2 pi f_h t)``. Noise is set so that the chest bin of the chirp-averaged,
    Hann-windowed range profile has ``snr_db`` per receiver: SNR = A^2 N C / (6 sigma^2).
    Returns the cube and the frame stamps [ns].
    """
    rng = np.random.default_rng(seed)
    frames = int(round(duration_s / config.frame_period_s))
    t = start_s + np.arange(frames) * config.frame_period_s
    n = config.samples_per_chirp
    c = config.chirps_per_frame
    t_fast = np.arange(n) / config.sample_rate_hz
    f0 = config.start_frequency_hz
    s = config.slope_hz_per_s
    chest = range_m - 0.5 * breath_pp_m * np.cos(2 * np.pi * BREATH_HZ * t) - 0.5 * heart_pp_m * np.cos(
        2 * np.pi * HEART_HZ * t
    )
    rx_phase = np.array([0.0, 0.9, 1.8])[None, :, None]
    amplitude = 1.0

    def echo(r: np.ndarray, a: float) -> np.ndarray:
        tau = 2.0 * r[:, None] / SPEED_OF_LIGHT_M_S
        return a * np.cos(2 * np.pi * (f0 * tau + s * tau * t_fast[None, :]))[:, None, :]

    signal = echo(chest, amplitude) * np.cos(rx_phase) - 0 * rx_phase
    # rx-dependent phase: cos(x + p) = cos x cos p - sin x sin p
    tau = 2.0 * chest[:, None] / SPEED_OF_LIGHT_M_S
    argument = 2 * np.pi * (f0 * tau + s * tau * t_fast[None, :])
    signal = amplitude * np.cos(argument[:, None, :] + rx_phase)
    signal = signal + echo(np.full(frames, 0.05), 2.0) + echo(np.full(frames, 1.35), 0.7)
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
