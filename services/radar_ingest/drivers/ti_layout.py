"""Sample layouts of the DCA1000 LVDS byte stream for the TI xWR14xx/16xx/18xx/68xx families.

The DCA1000 writes the radar's LVDS lanes to one stream of little-endian 16-bit words. How the words
map to (receiver, chirp, sample, I/Q) depends on the family [S: TI "mmWave Radar Device ADC Raw Data
Capture" (swra581) and its ``readDCA1000`` MATLAB readers; OpenRadar's ``organize``]:

- **xWR14xx** (4 LVDS lanes, one receiver per lane, lanes always 4 wide, unused lanes zero): the lanes
  interleave word by word. Real: ``[L0 L1 L2 L3]`` per sample time; complex:
  ``[I_L0 I_L1 I_L2 I_L3 Q_L0 Q_L1 Q_L2 Q_L3]`` per sample time. Sample times run chirp by chirp.
- **xWR16xx / xWR18xx / xWR68xx** (2 LVDS lanes, non-interleaved ADC buffer): each chirp holds the
  receivers one after another, each receiver's samples in order. Real: plain int16 words. Complex:
  every two samples travel as four words ``[I(n) I(n+1) Q(n) Q(n+1)]`` ("2 I followed by 2 Q").

I/Q order: TI's readers assume I first. The mmWave SDK's ``adcbufCfg <SampleSwap>`` 1 ("Q in LSB", the
value in most SDK demo ``.cfg`` files) puts Q where the readers expect I; users of the SDK demos with
a DCA1000 report exactly that swap (a mirrored range profile). So the word order here is I-first
for ``SampleSwap`` 0 (or no ``adcbufCfg``, as with mmWave Studio) and Q-first for ``SampleSwap`` 1 [S, A].

Output convention (:class:`RadarFrame.adc`): real data ``(rx, chirps, samples)`` int16; complex data
``(rx, chirps, 2 * samples)`` int16 with I and Q interleaved on the last axis, ``[I0, Q0, I1, Q1, ...]``,
so that ``adc.astype(np.float32).view(np.complex64)`` is the ``(rx, chirps, samples)`` complex cube.
"""

from __future__ import annotations

import numpy as np

from activevital.common.errors import ConfigError, DriverError
from activevital.services.radar_ingest.drivers.ti_cfg import TI_DEVICES, TiCfg

XWR14XX_LANES = 4


def _check_device(cfg: TiCfg, device: str) -> None:
    if device not in TI_DEVICES:
        raise ConfigError(f"{cfg.source}: device {device!r}: expected one of {', '.join(TI_DEVICES)}")


def check_lvds_cfg(cfg: TiCfg, device: str) -> None:
    """Refuse a ``.cfg`` whose LVDS stream cannot be read as plain ADC samples.

    Raises
    ------
    ConfigError
        ``lvdsStreamCfg`` with ``<dataFmt>`` other than 1 (ADC) or with ``<enableHeader>`` 1 (HSI headers
        interleaved with the samples); an ``adcbufCfg`` whose real/complex choice contradicts ``adcCfg``;
        an interleaved ADC buffer (``<ChanInterleave>`` 0) on xWR16xx/18xx/68xx.
    """
    _check_device(cfg, device)
    src = cfg.source
    if cfg.lvds is not None:
        if cfg.lvds.data_fmt != 1:
            raise ConfigError(
                f"{src}:{cfg.lvds.line}: lvdsStreamCfg <dataFmt>: expected 1 (ADC samples to the DCA1000), "
                f"got {cfg.lvds.data_fmt} ({'LVDS streaming off' if cfg.lvds.data_fmt == 0 else 'not plain ADC data'})"
            )
        if cfg.lvds.enable_header:
            raise ConfigError(
                f"{src}:{cfg.lvds.line}: lvdsStreamCfg <enableHeader>: expected 0 (no HSI header between "
                "chirps), got 1"
            )
    if (
        device != "xwr14xx"
        and cfg.complex_iq
        and (cfg.chirps_per_frame * cfg.num_rx * cfg.samples_per_chirp) % 2
    ):
        raise ConfigError(
            f"{src}:{cfg.profile.line}: profileCfg <numAdcSamples>: expected an even number of complex samples "
            "per frame (the 2-lane layout carries samples in pairs)"
        )
    if cfg.adcbuf is not None:
        buffer_complex = cfg.adcbuf.adc_output_fmt == 0
        if buffer_complex != cfg.complex_iq:
            raise ConfigError(
                f"{src}:{cfg.adcbuf.line}: adcbufCfg <adcOutputFmt>: expected {0 if cfg.complex_iq else 1} "
                f"({'complex' if cfg.complex_iq else 'real'}, as adcCfg on line {cfg.adc.line}), got {cfg.adcbuf.adc_output_fmt}"
            )
        if device != "xwr14xx" and cfg.adcbuf.chan_interleave == 0:
            raise ConfigError(
                f"{src}:{cfg.adcbuf.line}: adcbufCfg <ChanInterleave>: expected 1 (non-interleaved) on {device}, got 0"
            )


def frame_bytes(cfg: TiCfg, device: str) -> int:
    """[B] bytes of one frame in the DCA1000 stream.

    ``2 B * words``, with words = lanes * chirps * samples * (2 if complex); lanes is 4 on xWR14xx
    whatever the receivers enabled, else the number of receivers.
    """
    _check_device(cfg, device)
    lanes = XWR14XX_LANES if device == "xwr14xx" else cfg.num_rx
    iq = 2 if cfg.complex_iq else 1
    return 2 * lanes * cfg.chirps_per_frame * cfg.samples_per_chirp * iq


def _words(raw: bytes | bytearray | memoryview | np.ndarray, expected_bytes: int, source: str) -> np.ndarray:
    if isinstance(raw, np.ndarray):
        if raw.dtype not in (np.dtype("<i2"), np.dtype("uint8")):
            raise DriverError(f"{source}: frame array dtype {raw.dtype}: expected int16 words or uint8 bytes")
        buffer = np.ascontiguousarray(raw).view(np.uint8).reshape(-1)
    else:
        buffer = np.frombuffer(raw, dtype=np.uint8)
    if buffer.size != expected_bytes:
        raise DriverError(
            f"{source}: frame of {buffer.size} bytes: expected {expected_bytes} bytes for this .cfg"
        )
    return buffer.view("<i2")


def unpack_frame(raw: bytes | bytearray | memoryview | np.ndarray, cfg: TiCfg, device: str) -> np.ndarray:
    """One frame of the DCA1000 LVDS stream -> the ADC cube.

    Parameters
    ----------
    raw
        Exactly :func:`frame_bytes` bytes (bytes, or an int16/uint8 array).
    cfg
        The radar's parsed ``.cfg``.
    device
        Family: ``"xwr14xx"``, ``"xwr16xx"``, ``"xwr18xx"`` or ``"xwr68xx"``.

    Returns
    -------
    numpy.ndarray
        int16, shape ``(rx, chirps, samples)`` for real data or ``(rx, chirps, 2 * samples)`` with
        ``[I0, Q0, I1, Q1, ...]`` on the last axis for complex data.
    """
    check_lvds_cfg(cfg, device)
    words = _words(raw, frame_bytes(cfg, device), cfg.source)
    chirps, samples, num_rx = cfg.chirps_per_frame, cfg.samples_per_chirp, cfg.num_rx
    q_first = cfg.sample_swap == 1
    if device == "xwr14xx":
        lanes = list(cfg.rx_indices)
        if not cfg.complex_iq:
            cube = words.reshape(chirps, samples, XWR14XX_LANES)[:, :, lanes]
            return np.ascontiguousarray(cube.transpose(2, 0, 1))
        groups = words.reshape(chirps, samples, 2, XWR14XX_LANES)[:, :, :, lanes]  # (c, n, first/second, rx)
        first, second = groups[:, :, 0, :], groups[:, :, 1, :]
        i_part, q_part = (second, first) if q_first else (first, second)
        out = np.empty((num_rx, chirps, 2 * samples), dtype=np.int16)
        out[:, :, 0::2] = i_part.transpose(2, 0, 1)
        out[:, :, 1::2] = q_part.transpose(2, 0, 1)
        return out
    if not cfg.complex_iq:
        return np.ascontiguousarray(words.reshape(chirps, num_rx, samples).transpose(1, 0, 2))
    quads = words.reshape(-1, 2, 2)  # (pair of samples, first/second half, sample in pair)
    first, second = quads[:, 0, :].reshape(-1), quads[:, 1, :].reshape(-1)
    i_part, q_part = (second, first) if q_first else (first, second)
    out = np.empty((chirps, num_rx, 2 * samples), dtype=np.int16)
    out[:, :, 0::2] = i_part.reshape(chirps, num_rx, samples)
    out[:, :, 1::2] = q_part.reshape(chirps, num_rx, samples)
    return np.ascontiguousarray(out.transpose(1, 0, 2))


def pack_frame(adc: np.ndarray, cfg: TiCfg, device: str) -> bytes:
    """The inverse of :func:`unpack_frame`: an ADC cube -> the frame's bytes as the DCA1000 sends them.

    ``adc`` is int16 of the shape :func:`unpack_frame` returns. Used by the loopback test sender and by
    tools that replay a cube into a DCA1000 consumer.
    """
    check_lvds_cfg(cfg, device)
    chirps, samples, num_rx = cfg.chirps_per_frame, cfg.samples_per_chirp, cfg.num_rx
    iq = 2 if cfg.complex_iq else 1
    expected = (num_rx, chirps, samples * iq)
    if adc.shape != expected or adc.dtype != np.int16:
        raise ValueError(f"adc must be int16 of shape {expected}, got {adc.dtype} {adc.shape}")
    q_first = cfg.sample_swap == 1
    if cfg.complex_iq:
        i_part, q_part = adc[:, :, 0::2], adc[:, :, 1::2]
        first, second = (q_part, i_part) if q_first else (i_part, q_part)
    if device == "xwr14xx":
        lanes = list(cfg.rx_indices)
        if not cfg.complex_iq:
            words = np.zeros((chirps, samples, XWR14XX_LANES), dtype="<i2")
            words[:, :, lanes] = adc.transpose(1, 2, 0)
        else:
            words = np.zeros((chirps, samples, 2, XWR14XX_LANES), dtype="<i2")
            words[:, :, 0, lanes] = first.transpose(1, 2, 0)
            words[:, :, 1, lanes] = second.transpose(1, 2, 0)
        return words.tobytes()
    if not cfg.complex_iq:
        return np.ascontiguousarray(adc.transpose(1, 0, 2), dtype="<i2").tobytes()
    first_seq = first.transpose(1, 0, 2).reshape(-1, 2)
    second_seq = second.transpose(1, 0, 2).reshape(-1, 2)
    quads = np.stack([first_seq, second_seq], axis=1).astype("<i2")
    return quads.tobytes()
