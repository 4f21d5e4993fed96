"""Infineon BGT60TR13C: Radar Fusion GUI / ifxdaq recordings, and the live sensor through Infineon's SDK.

A recording folder (ifxdaq's ``RadarIfxAvian_00``, or a folder holding its files) contains:

- ``radar.npy``: the raw IF samples, shape ``(frames, rx, chirps, samples)``, uint16 (12-bit ADC);
- ``config.json``: ``{"device_config": {"fmcw_single_shape": {...}}}`` with ``start_frequency_Hz``,
  ``end_frequency_Hz``, ``sample_rate_Hz``, ``num_samples_per_chirp``, ``num_chirps_per_frame``,
  ``chirp_repetition_time_s``, ``frame_repetition_time_s``, ``rx_antennas``, ``tx_antennas``,
  ``mimo_mode``, ``hp_cutoff_Hz``, ``aaf_cutoff_Hz``, ...;
- optionally ``meta.json`` / ``radar_meta.json`` with ``adc_resolution`` and the sensor ``description``.

Chirp slope [S, A]: Infineon's SDK defines the chirp by the frequencies at the first and last sample
(``start_frequency_Hz`` .. ``end_frequency_Hz``); its metrics conversion (``FmcwMetrics``: range
resolution c / (2 B), maximum range = num_samples * resolution / 2) implies that the whole bandwidth B
is swept while the ADC samples, i.e. over the ramp time ``num_samples / sample_rate`` (64 / 2 MHz =
32 us for the shared recording). So slope = (end - start) * sample_rate / num_samples, the
first sample is at the start frequency (``adc_start_s = 0``), and the sampled bandwidth is end - start.

Stamps: frame k of a recording is stamped ``start_ns + round(k * frame_repetition_time_s * 1e9)``
(integer ns, computed per frame so no rounding accumulates; ``start_ns`` 0 unless given) [A]: ifxdaq
stores no per-frame time.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

import numpy as np

from activevital.common.errors import ConfigError, DriverError
from activevital.common.messages import Header, RadarConfig, RadarFrame, RadarFrameFlags

log = logging.getLogger(__name__)

BGT60TR13C_RX_SPACING_M = 0.0025  # [m] about lambda/2 at 60 GHz [A: half-wave patch array]
_SHAPE_KEY = "fmcw_single_shape"
_REQUIRED_KEYS = (
    "start_frequency_Hz",
    "end_frequency_Hz",
    "sample_rate_Hz",
    "num_samples_per_chirp",
    "num_chirps_per_frame",
    "chirp_repetition_time_s",
    "frame_repetition_time_s",
    "rx_antennas",
)


def _load_json(path: Path) -> dict[str, Any]:
    try:
        value = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise DriverError(f"{path}: cannot read ({exc.strerror or exc})") from exc
    except json.JSONDecodeError as exc:
        raise ConfigError(f"{path}: not valid JSON (line {exc.lineno}: {exc.msg})") from exc
    if not isinstance(value, dict):
        raise ConfigError(f"{path}: expected a JSON object at the top level, got {type(value).__name__}")
    return value


def fmcw_shape_from_config(config: Mapping[str, Any], source: str) -> dict[str, Any]:
    """The ``fmcw_single_shape`` of an ifxdaq ``config.json`` (or the shape dict itself), checked.

    Raises
    ------
    ConfigError
        A missing key or a value of the wrong type/range, naming ``source`` and the field.
    """
    shape: Any = config
    if "device_config" in config:
        shape = config["device_config"]
        if not isinstance(shape, Mapping) or _SHAPE_KEY not in shape:
            raise ConfigError(
                f"{source}: device_config.{_SHAPE_KEY}: missing; expected the FMCW shape of the recording"
            )
        shape = shape[_SHAPE_KEY]
    elif _SHAPE_KEY in config:
        shape = config[_SHAPE_KEY]
    if not isinstance(shape, Mapping):
        raise ConfigError(f"{source}: {_SHAPE_KEY}: expected an object, got {type(shape).__name__}")
    prefix = f"device_config.{_SHAPE_KEY}" if "device_config" in config else _SHAPE_KEY
    for key in _REQUIRED_KEYS:
        if key not in shape:
            raise ConfigError(f"{source}: {prefix}.{key}: missing; expected keys {', '.join(_REQUIRED_KEYS)}")

    def number(key: str, positive: bool = True) -> float:
        value = shape[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (positive and not value > 0):
            raise ConfigError(f"{source}: {prefix}.{key}: expected a positive number, got {value!r}")
        return float(value)

    def count(key: str) -> int:
        value = shape[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ConfigError(f"{source}: {prefix}.{key}: expected a positive integer, got {value!r}")
        return value

    def antennas(key: str) -> list[int]:
        value = shape.get(key, [1])
        if not isinstance(value, list) or not value or not all(isinstance(a, int) and a >= 1 for a in value):
            raise ConfigError(
                f"{source}: {prefix}.{key}: expected a non-empty list of antenna numbers, got {value!r}"
            )
        return value

    checked = dict(shape)
    for key in (
        "start_frequency_Hz",
        "end_frequency_Hz",
        "sample_rate_Hz",
        "chirp_repetition_time_s",
        "frame_repetition_time_s",
    ):
        checked[key] = number(key)
    for key in ("num_samples_per_chirp", "num_chirps_per_frame"):
        checked[key] = count(key)
    checked["rx_antennas"] = antennas("rx_antennas")
    checked["tx_antennas"] = antennas("tx_antennas")
    if checked["end_frequency_Hz"] <= checked["start_frequency_Hz"]:
        raise ConfigError(
            f"{source}: {prefix}.end_frequency_Hz: expected above start_frequency_Hz "
            f"({checked['start_frequency_Hz']:.6g} Hz), got {checked['end_frequency_Hz']:.6g} Hz (down-chirps are not supported)"
        )
    ramp_s = checked["num_samples_per_chirp"] / checked["sample_rate_Hz"]
    if ramp_s > checked["chirp_repetition_time_s"]:
        raise ConfigError(
            f"{source}: {prefix}.chirp_repetition_time_s: expected at least the sampling time "
            f"num_samples_per_chirp / sample_rate_Hz = {ramp_s * 1e6:.1f} us, got {checked['chirp_repetition_time_s'] * 1e6:.1f} us"
        )
    frame_busy_s = checked["num_chirps_per_frame"] * checked["chirp_repetition_time_s"]
    if frame_busy_s > checked["frame_repetition_time_s"]:
        raise ConfigError(
            f"{source}: {prefix}.frame_repetition_time_s: expected at least num_chirps_per_frame * "
            f"chirp_repetition_time_s = {frame_busy_s * 1e3:.3f} ms, got {checked['frame_repetition_time_s'] * 1e3:.3f} ms"
        )
    return checked


def radar_config_from_shape(
    shape: Mapping[str, Any],
    model: str = "BGT60TR13C",
    adc_bits: int = 12,
    radar_id: str = "radar0",
    stamp_ns: int = 0,
) -> RadarConfig:
    """The :class:`RadarConfig` of a checked ifxdaq FMCW shape (see the module notes for the slope)."""
    fs = shape["sample_rate_Hz"]
    samples = shape["num_samples_per_chirp"]
    bandwidth = shape["end_frequency_Hz"] - shape["start_frequency_Hz"]
    tdm_mimo = str(shape.get("mimo_mode", "off")).lower() not in ("off", "none", "")
    aaf = shape.get("aaf_cutoff_Hz")
    hpf = shape.get("hp_cutoff_Hz")
    return RadarConfig(
        header=Header(stamp_ns=stamp_ns, frame_id="radar"),
        radar_id=radar_id,
        model=model,
        start_frequency_hz=shape["start_frequency_Hz"],
        slope_hz_per_s=bandwidth * fs / samples,
        sample_rate_hz=fs,
        samples_per_chirp=samples,
        chirps_per_frame=shape["num_chirps_per_frame"],
        chirp_repetition_s=shape["chirp_repetition_time_s"],
        frame_period_s=shape["frame_repetition_time_s"],
        adc_start_s=0.0,
        num_tx=len(shape["tx_antennas"]) if tdm_mimo else 1,
        num_rx=len(shape["rx_antennas"]),
        rx_spacing_m=BGT60TR13C_RX_SPACING_M,
        adc_bits=adc_bits,
        complex_iq=False,
        sample_dtype="uint16",
        aaf_cutoff_hz=float(aaf) if isinstance(aaf, (int, float)) and aaf > 0 else None,
        hpf_cutoff_hz=float(hpf) if isinstance(hpf, (int, float)) and hpf > 0 else None,
    )


def _recording_folder(folder: Path) -> Path:
    if (folder / "radar.npy").exists():
        return folder
    candidates = sorted(p.parent for p in folder.glob("Radar*/radar.npy"))
    if len(candidates) == 1:
        return candidates[0]
    if not folder.is_dir():
        raise DriverError(f"{folder}: not a folder; expected an ifxdaq / Radar Fusion GUI recording folder")
    if len(candidates) > 1:
        names = ", ".join(p.name for p in candidates)
        raise DriverError(f"{folder}: several radar recordings ({names}); expected one, give its folder")
    raise DriverError(
        f"{folder / 'radar.npy'}: missing; expected the raw ADC array (frames, rx, chirps, samples)"
    )


def _meta(folder: Path, top: Path) -> dict[str, Any]:
    for path in (folder / "radar_meta.json", folder / "meta.json", top / "radar_meta.json"):
        if path.exists():
            meta = _load_json(path)
            if "adc_resolution" in meta or "description" in meta:
                return {"_path": str(path), **meta}
    return {}


def read_infineon_recording(
    folder: str | os.PathLike[str], radar_id: str = "radar0", start_ns: int = 0
) -> tuple[RadarConfig, Iterator[RadarFrame]]:
    """Open an Infineon Radar Fusion GUI / ifxdaq recording folder.

    Parameters
    ----------
    folder
        The folder with ``radar.npy`` and ``config.json``, or a recording folder with one
        ``Radar*/`` sub-folder holding them (ifxdaq's ``RadarIfxAvian_00``).
    radar_id
        Name of the radar in the messages.
    start_ns
        [ns] stamp of the first frame.

    Returns
    -------
    (RadarConfig, iterator of RadarFrame)
        Frames are read lazily (memory-mapped); ``adc`` is uint16 ``(rx, chirps, samples)``.

    Raises
    ------
    DriverError, ConfigError
        Naming the file and the field: missing ``radar.npy`` or ``config.json``, missing or invalid
        config keys, an array of the wrong dtype, dimensions or shape for the config, or samples above
        the ADC's range.
    """
    top = Path(folder)
    rec = _recording_folder(top)
    config_path = rec / "config.json"
    if not config_path.exists():
        raise DriverError(
            f"{config_path}: missing; expected the device configuration (device_config.{_SHAPE_KEY})"
        )
    shape = fmcw_shape_from_config(_load_json(config_path), str(config_path))
    meta = _meta(rec, top)
    adc_bits = meta.get("adc_resolution", 12)
    if isinstance(adc_bits, bool) or not isinstance(adc_bits, int) or not 8 <= adc_bits <= 16:
        raise ConfigError(
            f"{meta.get('_path')}: adc_resolution: expected an integer 8..16 bits, got {adc_bits!r}"
        )
    description = str(meta.get("description", "BGT60TR13C")).split()
    model = description[0] if description else "BGT60TR13C"

    radar_path = rec / "radar.npy"
    try:
        cube = np.load(radar_path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise DriverError(f"{radar_path}: not a readable .npy array ({exc})") from exc
    if cube.dtype not in (np.dtype("uint16"), np.dtype("int16")):
        raise DriverError(f"{radar_path}: dtype {cube.dtype}: expected uint16 ADC samples ({adc_bits}-bit)")
    if cube.ndim != 4:
        raise DriverError(
            f"{radar_path}: shape {cube.shape}: expected 4 dimensions (frames, rx, chirps, samples)"
        )
    expected = (len(shape["rx_antennas"]), shape["num_chirps_per_frame"], shape["num_samples_per_chirp"])
    fields = ("rx_antennas", "num_chirps_per_frame", "num_samples_per_chirp")
    for axis, (have, want, key) in enumerate(zip(cube.shape[1:], expected, fields, strict=True), start=1):
        if have != want:
            raise DriverError(
                f"{radar_path}: shape {cube.shape} axis {axis} is {have}: expected {want} from "
                f"{config_path} {_SHAPE_KEY}.{key} (frames, rx, chirps, samples)"
            )
    if cube.shape[0] == 0:
        raise DriverError(
            f"{radar_path}: no frames: expected shape (frames >= 1, {', '.join(map(str, expected))})"
        )
    top_code = 2**adc_bits - 1
    high = int(cube.max())
    if (cube.dtype == np.dtype("int16") and int(cube.min()) < 0) or high > top_code:
        raise DriverError(
            f"{radar_path}: samples span {int(cube.min())}..{high}: expected 0..{top_code} ({adc_bits}-bit ADC, "
            f"adc_resolution in {meta.get('_path', 'the meta file')})"
        )

    config = radar_config_from_shape(
        shape, model=model, adc_bits=adc_bits, radar_id=radar_id, stamp_ns=start_ns
    )
    return config, _recording_frames(cube, config, start_ns)


def _recording_frames(cube: np.ndarray, config: RadarConfig, start_ns: int) -> Iterator[RadarFrame]:
    config_id = config.config_id()
    top_code = 2**config.adc_bits - 1
    for k in range(cube.shape[0]):
        adc = np.ascontiguousarray(cube[k], dtype=np.uint16)
        yield RadarFrame(
            header=Header(
                stamp_ns=start_ns + round(k * config.frame_period_s * 1e9), frame_id="radar", seq=k
            ),
            radar_id=config.radar_id,
            config_id=config_id,
            frame_index=k,
            adc=adc,
            flags=_uint_flags(adc, top_code),
        )


def _uint_flags(adc: np.ndarray, top_code: int) -> int:
    if int(adc.max()) >= top_code or int(adc.min()) <= 0:
        return RadarFrameFlags.SATURATED.value
    return 0


# Default live shape: the one of the shared breathing recording (58-63.5 GHz, 2 MHz, 64 x 8, 12.94 Hz).
DEFAULT_LIVE_SHAPE: dict[str, Any] = {
    "start_frequency_Hz": 58.0e9,
    "end_frequency_Hz": 63.5e9,
    "sample_rate_Hz": 2_000_000,
    "num_samples_per_chirp": 64,
    "num_chirps_per_frame": 8,
    "chirp_repetition_time_s": 591.125e-6,
    "frame_repetition_time_s": 77.26884633302689e-3,
    "rx_antennas": [1, 2, 3],
    "tx_antennas": [1],
    "mimo_mode": "off",
    "tx_power_level": 31,
    "if_gain_dB": 23,
    "hp_cutoff_Hz": 80_000,
    "aaf_cutoff_Hz": 500_000,
}


class InfineonLive:
    """A live BGT60TR13C (or another Avian BGT60) through Infineon's Python Radar SDK (``ifxradarsdk``).

    Parameters
    ----------
    shape
        The FMCW shape, in the keys of an ifxdaq ``config.json`` ``fmcw_single_shape`` (a whole
        ``config.json`` dict works too); defaults to :data:`DEFAULT_LIVE_SHAPE`.
    radar_id
        Name of the radar in the messages.
    uuid
        Open the board with this UUID; ``None`` opens the first one found.

    Raises
    ------
    DriverError
        ``ifxradarsdk`` is not installed (nothing else in ActiveVital needs it), or no board answers.

    Notes
    -----
    The SDK's ``get_next_frame()`` returns one array per shape, ``(rx, chirps, samples)``; float
    arrays are the ADC codes normalised to [0, 1] and are scaled back to uint16 codes
    (x * (2**12 - 1), rounded) [A: SDK 3.x examples treat the data as normalised]; integer arrays pass
    through. Stamps: host wall time at the first frame plus ``frame_index * frame_period`` [A].
    """

    def __init__(
        self, shape: Mapping[str, Any] | None = None, radar_id: str = "radar0", uuid: str | None = None
    ) -> None:
        try:
            from ifxradarsdk.fmcw import DeviceFmcw
            from ifxradarsdk.fmcw.types import FmcwSequenceChirp, FmcwSimpleSequenceConfig
        except ImportError as exc:
            raise DriverError(
                "Infineon live radar: the Python package 'ifxradarsdk' is not installed; "
                "pip install ifxradarsdk (from Infineon's Radar SDK, the wheel in its python/ folder or "
                f"Infineon's Radar Development Kit download) ({exc})"
            ) from exc
        self.shape = fmcw_shape_from_config(dict(shape or DEFAULT_LIVE_SHAPE), "InfineonLive shape")
        s = self.shape
        try:
            self._device = DeviceFmcw(uuid=uuid) if uuid else DeviceFmcw()
        except Exception as exc:  # the SDK raises its own ErrorFmcw family; report it as a driver fault
            raise DriverError(
                f"Infineon live radar: cannot open the board ({exc}); expected it plugged in by USB"
            ) from exc
        rx_mask = sum(1 << (a - 1) for a in s["rx_antennas"])
        tx_mask = sum(1 << (a - 1) for a in s["tx_antennas"])
        sequence_config = FmcwSimpleSequenceConfig(
            frame_repetition_time_s=s["frame_repetition_time_s"],
            chirp_repetition_time_s=s["chirp_repetition_time_s"],
            num_chirps=s["num_chirps_per_frame"],
            tdm_mimo=str(s.get("mimo_mode", "off")).lower() not in ("off", "none", ""),
            chirp=FmcwSequenceChirp(
                start_frequency_Hz=s["start_frequency_Hz"],
                end_frequency_Hz=s["end_frequency_Hz"],
                sample_rate_Hz=s["sample_rate_Hz"],
                num_samples=s["num_samples_per_chirp"],
                rx_mask=rx_mask,
                tx_mask=tx_mask,
                tx_power_level=int(s.get("tx_power_level", 31)),
                lp_cutoff_Hz=int(s.get("aaf_cutoff_Hz", 500_000)),
                hp_cutoff_Hz=int(s.get("hp_cutoff_Hz", 80_000)),
                if_gain_dB=int(s.get("if_gain_dB", 33)),
            ),
        )
        try:
            sequence = self._device.create_simple_sequence(sequence_config)
            self._device.set_acquisition_sequence(sequence)
        except Exception as exc:  # SDK errors carry the device's reason
            self.close()
            raise DriverError(f"Infineon live radar: the board refused the shape ({exc})") from exc
        self.config = radar_config_from_shape(s, radar_id=radar_id)
        self._config_id = self.config.config_id()
        self._top_code = 2**self.config.adc_bits - 1

    def frames(self, stop: threading.Event | None = None, timeout_s: float = 2.0) -> Iterator[RadarFrame]:
        """Yield frames until ``stop`` is set; a frame that does not come within ``timeout_s`` is a DriverError."""
        epoch_ns = None
        index = 0
        while stop is None or not stop.is_set():
            try:
                frame = self._device.get_next_frame(timeout_ms=int(timeout_s * 1000))
            except Exception as exc:  # SDK timeout/FIFO overflow errors
                raise DriverError(f"Infineon live radar: no frame within {timeout_s} s ({exc})") from exc
            if epoch_ns is None:
                epoch_ns = time.time_ns()
            data = np.asarray(frame[0] if isinstance(frame, (list, tuple)) else frame)
            if data.dtype.kind == "f":
                data = np.rint(np.clip(data, 0.0, 1.0) * self._top_code)
            adc = np.ascontiguousarray(data, dtype=np.uint16)
            expected = (self.config.num_rx, self.config.chirps_per_frame, self.config.samples_per_chirp)
            if adc.shape != expected:
                raise DriverError(f"Infineon live radar: frame of shape {adc.shape}: expected {expected}")
            yield RadarFrame(
                header=Header(
                    stamp_ns=epoch_ns + round(index * self.config.frame_period_s * 1e9),
                    frame_id="radar",
                    seq=index,
                ),
                radar_id=self.config.radar_id,
                config_id=self._config_id,
                frame_index=index,
                adc=adc,
                flags=_uint_flags(adc, self._top_code),
            )
            index += 1

    def close(self) -> None:
        """Stop the acquisition and release the board; idempotent."""
        device = getattr(self, "_device", None)
        self._device = None
        if device is not None:
            device.__exit__(None, None, None)

    def __enter__(self) -> InfineonLive:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()
