"""Infineon recordings (the real BGT60TR13C breathing recording, and broken folders), the live-SDK
error, and import_source."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import RadarFrame
from activevital.services.radar_ingest.drivers.importers import import_source
from activevital.services.radar_ingest.drivers.infineon import InfineonLive, read_infineon_recording
from activevital.services.radar_ingest.drivers.ti_cfg import parse_ti_cfg
from activevital.services.radar_ingest.drivers.ti_layout import pack_frame

RECORDING = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "bgt60tr13c-breathing"
needs_recording = pytest.mark.skipif(
    not RECORDING.is_dir(),
    reason=f"the shared BGT60TR13C recording is not here ({RECORDING}); it ships in /work/shared",
)
C = 299_792_458.0

SHAPE = {
    "aaf_cutoff_Hz": 500000,
    "chirp_repetition_time_s": 0.0005911249900236726,
    "end_frequency_Hz": 63500000000,
    "frame_repetition_time_s": 0.07726884633302689,
    "hp_cutoff_Hz": 80000,
    "if_gain_dB": 23,
    "mimo_mode": "off",
    "num_chirps_per_frame": 8,
    "num_samples_per_chirp": 64,
    "rx_antennas": [1, 2, 3],
    "sample_rate_Hz": 2000000,
    "start_frequency_Hz": 58000000000,
    "tx_antennas": [1],
    "tx_power_level": 31,
}


def write_folder(
    folder: Path, cube: np.ndarray | None, shape: dict | None = SHAPE, meta: dict | None = None
) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    if cube is not None:
        np.save(folder / "radar.npy", cube)
    if shape is not None:
        (folder / "config.json").write_text(json.dumps({"device_config": {"fmcw_single_shape": shape}}))
    if meta is not None:
        (folder / "meta.json").write_text(json.dumps(meta))
    return folder


def synthetic_cube(frames: int = 4) -> np.ndarray:
    return np.random.default_rng(0).integers(0, 4096, size=(frames, 3, 8, 64), dtype=np.uint16)


@needs_recording
def test_real_recording_imports_with_exact_stamps_and_config() -> None:
    config, frames = read_infineon_recording(RECORDING)
    frames = list(frames)
    assert len(frames) == 256
    assert all(f.adc.shape == (3, 8, 64) and f.adc.dtype == np.uint16 for f in frames)
    assert [f.frame_index for f in frames] == list(range(256))
    stamps = np.array([f.header.stamp_ns for f in frames])
    assert stamps[0] == 0
    # frame k at round(k * 77.26884633 ms): spacing 77268846 or 77268847 ns, never drifting
    assert set(np.diff(stamps).tolist()) <= {77_268_846, 77_268_847}
    assert stamps[255] == round(255 * 0.07726884633302689 * 1e9)
    # 5.5 GHz over the 32 us sampling ramp (64 samples / 2 MHz): slope 1.71875e14 Hz/s
    assert config.slope_hz_per_s == pytest.approx(5.5e9 / 32e-6)
    assert config.sampled_bandwidth_hz == pytest.approx(5.5e9)
    assert config.range_bin_m == pytest.approx(C / 11e9)  # 0.027254 m
    assert config.max_range_m == pytest.approx(2e6 * C / (4 * 1.71875e14))  # 0.872 m, real ADC
    assert config.center_frequency_hz == pytest.approx(60.75e9)
    assert (config.model, config.adc_bits, config.sample_dtype, config.complex_iq) == (
        "BGT60TR13C",
        12,
        "uint16",
        False,
    )
    assert (config.num_rx, config.num_tx, config.chirps_per_frame, config.samples_per_chirp) == (3, 1, 8, 64)
    assert config.chirp_repetition_s == pytest.approx(591.1e-6, rel=1e-4)
    assert config.frame_period_s == pytest.approx(77.27e-3, rel=1e-4)
    assert (config.hpf_cutoff_hz, config.aaf_cutoff_hz) == (80e3, 500e3)
    assert all(f.config_id == config.config_id() for f in frames)
    # round trip through the codec's validation: the frames are valid RadarFrames
    RadarFrame.model_validate(frames[0].model_dump() | {"adc": frames[0].adc})


@needs_recording
def test_real_recording_strongest_moving_return_is_at_the_chest() -> None:
    config, frames = read_infineon_recording(RECORDING)
    adc = np.stack([f.adc for f in frames]).astype(np.float64)  # (frames, rx, chirps, samples)
    x = adc - adc.mean(axis=-1, keepdims=True)
    profile = np.fft.rfft(x * np.hanning(64), axis=-1).mean(axis=2)  # chirp-averaged range profile
    moving = np.abs(profile - profile.mean(axis=0)) ** 2  # slow-time variance per range bin
    for rx in range(3):
        strongest = int(np.argmax(moving.mean(axis=0)[rx, 2:])) + 2  # skip DC and leakage bins
        assert 0.30 <= strongest * config.range_bin_m <= 0.35


@needs_recording
def test_real_recording_through_the_vitals_chain_gives_its_breathing_rate() -> None:
    pipeline_module = pytest.importorskip("activevital.services.vitals.pipeline")
    config, frames = import_source("infineon", RECORDING)
    pipeline = pipeline_module.VitalsPipeline(pipeline_module.VitalsSettings(window_s=30.0))
    pipeline.set_config(config)
    results = []
    for frame in frames:
        results += pipeline.push_frame(frame)
    results += pipeline.flush()
    assert len(results) == 1  # the whole 19.8 s record as one window
    estimate = results[0][0]
    assert estimate.frames == 256
    assert estimate.br_bpm is not None and 14.0 <= estimate.br_bpm <= 15.2
    assert 0.30 <= estimate.range_m <= 0.35


def test_ifxdaq_layout_with_radar_subfolder_and_meta(tmp_path: Path) -> None:
    cube = synthetic_cube()
    write_folder(
        tmp_path / "rec" / "RadarIfxAvian_00",
        cube,
        meta={"adc_resolution": 12, "description": "BGT60TR13C FMCW Radar Sensor"},
    )
    config, frames = read_infineon_recording(tmp_path / "rec", start_ns=5_000)
    frames = list(frames)
    np.testing.assert_array_equal(np.stack([f.adc for f in frames]), cube)
    assert frames[1].header.stamp_ns == 5_000 + 77_268_846
    assert config.model == "BGT60TR13C"


@pytest.mark.parametrize(
    ("mutate", "error", "match"),
    [
        (
            lambda d: (d / "radar.npy").unlink(),
            DriverError,
            r"radar\.npy: missing; expected the raw ADC array",
        ),
        (
            lambda d: (d / "config.json").unlink(),
            DriverError,
            r"config\.json: missing; expected the device configuration",
        ),
        (lambda d: (d / "config.json").write_text("{nope"), ConfigError, r"config\.json: not valid JSON"),
        (
            lambda d: (d / "config.json").write_text(
                json.dumps(
                    {
                        "device_config": {
                            "fmcw_single_shape": {k: v for k, v in SHAPE.items() if k != "sample_rate_Hz"}
                        }
                    }
                )
            ),
            ConfigError,
            r"config\.json: device_config\.fmcw_single_shape\.sample_rate_Hz: missing",
        ),
        (
            lambda d: (d / "config.json").write_text(
                json.dumps({"device_config": {"fmcw_single_shape": SHAPE | {"num_chirps_per_frame": 16}}})
            ),
            DriverError,
            r"radar\.npy: shape \(4, 3, 8, 64\) axis 2 is 8: expected 16 from .*config\.json fmcw_single_shape\.num_chirps_per_frame",
        ),
        (
            lambda d: (d / "config.json").write_text(
                json.dumps({"device_config": {"fmcw_single_shape": SHAPE | {"rx_antennas": [1, 2]}}})
            ),
            DriverError,
            r"axis 1 is 3: expected 2 from .*rx_antennas",
        ),
        (
            lambda d: (d / "config.json").write_text(
                json.dumps(
                    {"device_config": {"fmcw_single_shape": SHAPE | {"frame_repetition_time_s": "fast"}}}
                )
            ),
            ConfigError,
            r"fmcw_single_shape\.frame_repetition_time_s: expected a positive number, got 'fast'",
        ),
        (
            lambda d: (d / "config.json").write_text(
                json.dumps(
                    {"device_config": {"fmcw_single_shape": SHAPE | {"chirp_repetition_time_s": 10e-6}}}
                )
            ),
            ConfigError,
            r"chirp_repetition_time_s: expected at least the sampling time .* 32\.0 us",
        ),
        (
            lambda d: (d / "config.json").write_text(json.dumps({"device_config": {}})),
            ConfigError,
            r"device_config\.fmcw_single_shape: missing",
        ),
        (
            lambda d: np.save(d / "radar.npy", synthetic_cube().astype(np.float32)),
            DriverError,
            r"radar\.npy: dtype float32: expected uint16",
        ),
        (
            lambda d: np.save(d / "radar.npy", synthetic_cube()[0]),
            DriverError,
            r"radar\.npy: shape \(3, 8, 64\): expected 4 dimensions",
        ),
        (
            lambda d: np.save(d / "radar.npy", synthetic_cube() * 16),
            DriverError,
            r"radar\.npy: samples span .*: expected 0\.\.4095",
        ),
        (
            lambda d: (d / "radar.npy").write_bytes(b"not numpy"),
            DriverError,
            r"radar\.npy: not a readable \.npy array",
        ),
    ],
)
def test_broken_folders_name_file_field_and_expectation(tmp_path: Path, mutate, error, match: str) -> None:
    folder = write_folder(tmp_path / "rec", synthetic_cube())
    mutate(folder)
    with pytest.raises(error, match=match):
        read_infineon_recording(folder)


def test_missing_folder(tmp_path: Path) -> None:
    with pytest.raises(DriverError, match=r"nowhere: not a folder"):
        read_infineon_recording(tmp_path / "nowhere")


@pytest.mark.skipif(
    importlib.util.find_spec("ifxradarsdk") is not None, reason="Infineon's SDK is installed here"
)
def test_live_without_sdk_says_what_to_install() -> None:
    with pytest.raises(DriverError, match=r"pip install ifxradarsdk \(from Infineon's Radar SDK"):
        InfineonLive()


def test_import_source_dca1000_and_argument_errors(tmp_path: Path) -> None:
    cfg_text = "\n".join(
        [
            "dfeDataOutputMode 1",
            "channelCfg 3 1 0",
            "adcCfg 2 0",
            "adcbufCfg -1 1 0 1 1",
            "profileCfg 0 60 7 6 30 0 0 30 1 64 4000 0 0 30",
            "chirpCfg 0 0 0 0 0 0 0 1",
            "frameCfg 0 0 4 0 50 1 0",
        ]
    )
    (tmp_path / "radar.cfg").write_text(cfg_text)
    cfg = parse_ti_cfg(cfg_text)
    cubes = np.random.default_rng(2).integers(-800, 800, size=(3, 2, 4, 64), dtype=np.int16)
    (tmp_path / "adc_data.bin").write_bytes(b"".join(pack_frame(c, cfg, "xwr68xx") for c in cubes))
    config, frames = import_source(
        "dca1000", tmp_path / "adc_data.bin", cfg_path=tmp_path / "radar.cfg", device="xwr68xx"
    )
    frames = list(frames)
    assert [f.header.stamp_ns for f in frames] == [0, 50_000_000, 100_000_000]
    np.testing.assert_array_equal(np.stack([f.adc for f in frames]), cubes)
    assert config.model == "xWR68xx" and not config.complex_iq and config.num_rx == 2
    with pytest.raises(ConfigError, match=r"needs the radar's \.cfg file"):
        import_source("dca1000", tmp_path / "adc_data.bin", device="xwr68xx")
    with pytest.raises(ConfigError, match=r"device None: expected one of"):
        import_source("dca1000", tmp_path / "adc_data.bin", cfg_path=tmp_path / "radar.cfg")
    with pytest.raises(ConfigError, match=r"import kind 'sim'"):
        import_source("sim", tmp_path)  # type: ignore[arg-type]
