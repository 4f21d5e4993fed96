"""Recordings from real radars -> (RadarConfig, RadarFrame iterator), for ``activevital import``.

The CLI writes what :func:`import_source` returns to MCAP; nothing here touches the bus or MCAP.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path
from typing import Literal

import numpy as np

from activevital.common.errors import ConfigError
from activevital.common.messages import Header, RadarConfig, RadarFrame, RadarFrameFlags
from activevital.services.radar_ingest.drivers.dca1000 import read_dca1000_bin
from activevital.services.radar_ingest.drivers.infineon import read_infineon_recording
from activevital.services.radar_ingest.drivers.ti_cfg import TI_DEVICES, radar_config_from_cfg, read_ti_cfg

ImportKind = Literal["dca1000", "infineon"]


def import_source(
    kind: ImportKind,
    path: str | os.PathLike[str],
    cfg_path: str | os.PathLike[str] | None = None,
    device: str | None = None,
    radar_id: str = "radar0",
    start_ns: int = 0,
) -> tuple[RadarConfig, Iterator[RadarFrame]]:
    """Open a real-radar recording as the messages the radar_ingest service would publish.

    Parameters
    ----------
    kind
        ``"dca1000"``: a DCA1000 ``.bin`` capture (needs ``cfg_path`` and ``device``);
        ``"infineon"``: a Radar Fusion GUI / ifxdaq recording folder.
    path
        The ``.bin`` file (``..._Raw_0.bin`` takes its continuation files) or the recording folder.
    cfg_path
        The TI mmWave ``.cfg`` the capture was made with (``dca1000`` only).
    device
        TI family ``"xwr14xx"``, ``"xwr16xx"``, ``"xwr18xx"`` or ``"xwr68xx"`` (``dca1000`` only).
    radar_id
        Name of the radar in the messages.
    start_ns
        [ns] stamp of the first frame; frame k is at ``start_ns + round(k * frame_period * 1e9)``.

    Returns
    -------
    (RadarConfig, iterator of RadarFrame)
        The frames are produced lazily; the errors about the files come before the first frame.

    Raises
    ------
    ConfigError
        Unknown kind, missing ``cfg_path``/``device`` for a DCA1000 capture, a bad ``.cfg`` line.
    DriverError
        Missing, truncated or inconsistent recording files.
    """
    if start_ns < 0:
        raise ConfigError(f"start_ns must be >= 0, got {start_ns}")
    if kind == "infineon":
        return read_infineon_recording(path, radar_id=radar_id, start_ns=start_ns)
    if kind == "dca1000":
        if cfg_path is None:
            raise ConfigError(f"{path}: a DCA1000 capture needs the radar's .cfg file (--cfg FILE)")
        if device not in TI_DEVICES:
            raise ConfigError(
                f"{path}: device {device!r}: expected one of {', '.join(TI_DEVICES)} (--device)"
            )
        cfg = read_ti_cfg(cfg_path)
        config = radar_config_from_cfg(cfg, device, radar_id=radar_id, stamp_ns=start_ns)
        cubes = read_dca1000_bin(Path(path), cfg, device)
        return config, _dca1000_frames(cubes, config, start_ns)
    raise ConfigError(f"import kind {kind!r}: expected 'dca1000' or 'infineon'")


def _dca1000_frames(cubes: Iterator[np.ndarray], config: RadarConfig, start_ns: int) -> Iterator[RadarFrame]:
    config_id = config.config_id()
    limit = 2 ** (config.adc_bits - 1) - 1
    for k, adc in enumerate(cubes):
        saturated = int(adc.max()) >= limit or int(adc.min()) <= -limit - 1
        yield RadarFrame(
            header=Header(
                stamp_ns=start_ns + round(k * config.frame_period_s * 1e9), frame_id="radar", seq=k
            ),
            radar_id=config.radar_id,
            config_id=config_id,
            frame_index=k,
            adc=adc,
            flags=RadarFrameFlags.SATURATED.value if saturated else 0,
        )
