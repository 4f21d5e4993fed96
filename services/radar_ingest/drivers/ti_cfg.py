"""TI mmWave ``.cfg`` files (the mmWave SDK CLI commands) parsed into a :class:`RadarConfig`.

A ``.cfg`` file is the list of CLI commands that TI's demos and visualisers send to the radar over its
UART: one command per line, space-separated arguments, ``%`` starts a comment. Only the commands that
fix the chirp and the raw-data layout are interpreted (``profileCfg``, ``chirpCfg``, ``frameCfg``,
``channelCfg``, ``adcCfg``, ``adcbufCfg``, ``lvdsStreamCfg``, ``dfeDataOutputMode``); every other command
(``cfarCfg``, ``guiMonitor``, ``vitalSignsCfg``, ...) is kept verbatim in :attr:`TiCfg.other_commands`.

Argument order and units are the mmWave SDK user guide's [S]:

- ``profileCfg <profileId> <startFreq GHz> <idleTime us> <adcStartTime us> <rampEndTime us>
  <txOutPower> <txPhaseShifter> <freqSlopeConst MHz/us> <txStartTime us> <numAdcSamples>
  <digOutSampleRate ksps> <hpfCornerFreq1> <hpfCornerFreq2> <rxGain dB>``
- ``chirpCfg <startIdx> <endIdx> <profileId> <startFreqVar MHz> <freqSlopeVar kHz/us> <idleTimeVar us>
  <adcStartTimeVar us> <txEnableMask>``
- ``frameCfg <chirpStartIdx> <chirpEndIdx> <numLoops> <numFrames> <framePeriodicity ms>
  <triggerSelect> <frameTriggerDelay ms>``
- ``channelCfg <rxChannelEn> <txChannelEn> <cascading>``
- ``adcCfg <numADCBits: 0=12, 1=14, 2=16> <adcOutputFmt: 0=real, 1=complex1x, 2=complex2x>``
- ``adcbufCfg [<subFrameIdx>] <adcOutputFmt: 0=complex, 1=real> <SampleSwap: 0=I in LSB, 1=Q in LSB>
  <ChanInterleave: 0=interleaved, 1=non-interleaved> <ChirpThreshold>`` (xWR14xx SDK 1.x has no
  ``subFrameIdx``)
- ``lvdsStreamCfg <subFrameIdx> <enableHeader> <dataFmt: 0=off, 1=ADC, 4=CP_ADC_CQ> <enableSW>``
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from activevital.common.errors import ConfigError
from activevital.common.messages import SPEED_OF_LIGHT_M_S, Header, RadarConfig

TiDevice = Literal["xwr14xx", "xwr16xx", "xwr18xx", "xwr68xx"]
TI_DEVICES: tuple[str, ...] = ("xwr14xx", "xwr16xx", "xwr18xx", "xwr68xx")

# adcCfg <numADCBits> code -> bits [S: mmWave SDK user guide]
_ADC_BITS = {0: 12, 1: 14, 2: 16}
# profileCfg <hpfCornerFreq1> code -> [Hz] [S: mmWave SDK user guide, "HPF1 corner frequency"]
_HPF1_HZ = {0: 175e3, 1: 235e3, 2: 350e3, 3: 700e3}


@dataclass(frozen=True)
class ProfileCfg:
    """One ``profileCfg`` line: the chirp ramp shared by every chirp that names this profile."""

    profile_id: int
    start_freq_ghz: float
    idle_time_us: float
    adc_start_time_us: float
    ramp_end_time_us: float
    tx_out_power: int
    tx_phase_shifter: int
    freq_slope_mhz_per_us: float
    tx_start_time_us: float
    num_adc_samples: int
    dig_out_sample_rate_ksps: float
    hpf_corner_freq1: int
    hpf_corner_freq2: int
    rx_gain_db: float
    line: int


@dataclass(frozen=True)
class ChirpCfg:
    """One ``chirpCfg`` line: chirps ``start_idx..end_idx`` use ``profile_id`` with ``tx_enable``."""

    start_idx: int
    end_idx: int
    profile_id: int
    start_freq_var_mhz: float
    freq_slope_var_khz_per_us: float
    idle_time_var_us: float
    adc_start_time_var_us: float
    tx_enable: int
    line: int


@dataclass(frozen=True)
class FrameCfg:
    """The ``frameCfg`` line: chirps ``chirp_start_idx..chirp_end_idx`` looped ``num_loops`` times."""

    chirp_start_idx: int
    chirp_end_idx: int
    num_loops: int
    num_frames: int
    frame_periodicity_ms: float
    trigger_select: int
    frame_trigger_delay_ms: float
    line: int


@dataclass(frozen=True)
class ChannelCfg:
    """The ``channelCfg`` line: bit masks of the enabled receivers and transmitters."""

    rx_channel_en: int
    tx_channel_en: int
    cascading: int
    line: int


@dataclass(frozen=True)
class AdcCfg:
    """The ``adcCfg`` line: ADC resolution code and output format (0 real, 1 complex1x, 2 complex2x)."""

    num_adc_bits: int
    adc_output_fmt: int
    line: int


@dataclass(frozen=True)
class AdcbufCfg:
    """The ``adcbufCfg`` line (ADC buffer format; its ``sample_swap`` sets the I/Q order on LVDS)."""

    sub_frame_idx: int | None
    adc_output_fmt: int
    sample_swap: int
    chan_interleave: int
    chirp_threshold: int
    line: int


@dataclass(frozen=True)
class LvdsStreamCfg:
    """The ``lvdsStreamCfg`` line: what the radar streams to the DCA1000 over LVDS."""

    sub_frame_idx: int
    enable_header: int
    data_fmt: int
    enable_sw: int
    line: int


@dataclass(frozen=True)
class TiCfg:
    """A parsed TI mmWave ``.cfg`` file.

    ``profiles`` maps profile id to its ``profileCfg``; ``chirps`` are the ``chirpCfg`` lines in file
    order; ``adcbuf`` and ``lvds`` are ``None`` when the file has no such line (mmWave Studio users).
    """

    source: str
    profiles: dict[int, ProfileCfg]
    chirps: tuple[ChirpCfg, ...]
    frame: FrameCfg
    channel: ChannelCfg
    adc: AdcCfg
    adcbuf: AdcbufCfg | None = None
    lvds: LvdsStreamCfg | None = None
    dfe_output_mode: int = 1
    other_commands: tuple[str, ...] = field(default_factory=tuple)

    @property
    def num_rx(self) -> int:
        """[-] receivers enabled in ``channelCfg``."""
        return bin(self.channel.rx_channel_en).count("1")

    @property
    def rx_indices(self) -> tuple[int, ...]:
        """[-] indices (0-based) of the enabled receivers, ascending."""
        return tuple(i for i in range(4) if self.channel.rx_channel_en >> i & 1)

    @property
    def complex_iq(self) -> bool:
        """[-] true when the ADC delivers complex (I/Q) samples (``adcCfg`` format 1 or 2)."""
        return self.adc.adc_output_fmt != 0

    @property
    def chirps_per_frame(self) -> int:
        """[-] chirps in one frame: (chirpEndIdx - chirpStartIdx + 1) * numLoops."""
        return (self.frame.chirp_end_idx - self.frame.chirp_start_idx + 1) * self.frame.num_loops

    @property
    def frame_chirps(self) -> tuple[ChirpCfg, ...]:
        """The ``chirpCfg`` entry of every chirp index used by the frame, in chirp order."""
        return tuple(
            self.chirp_at(i) for i in range(self.frame.chirp_start_idx, self.frame.chirp_end_idx + 1)
        )

    @property
    def profile(self) -> ProfileCfg:
        """The single profile that every chirp of the frame uses."""
        return self.profiles[self.frame_chirps[0].profile_id]

    @property
    def samples_per_chirp(self) -> int:
        """[-] ADC samples per chirp per receiver."""
        return self.profile.num_adc_samples

    @property
    def sample_swap(self) -> int:
        """[-] ``adcbufCfg <SampleSwap>``: 0 = I in the LSB (first on the wire), 1 = Q first; 0 when absent [A]."""
        return 0 if self.adcbuf is None else self.adcbuf.sample_swap

    def chirp_at(self, index: int) -> ChirpCfg:
        """The ``chirpCfg`` line that covers chirp ``index`` (the last one wins, as on the device)."""
        found = [c for c in self.chirps if c.start_idx <= index <= c.end_idx]
        if not found:
            raise ConfigError(
                f"{self.source}:{self.frame.line}: frameCfg uses chirp {index} but no chirpCfg line covers it; "
                f"expected a 'chirpCfg {index} {index} <profileId> ...' line"
            )
        return found[-1]


# Every interpreted command: its argument names (TI's words, for error messages) and parsers.
_INT = int
_FLOAT = float
_COMMANDS: dict[str, tuple[tuple[str, type], ...]] = {
    "profileCfg": (
        ("profileId", _INT),
        ("startFreq", _FLOAT),
        ("idleTime", _FLOAT),
        ("adcStartTime", _FLOAT),
        ("rampEndTime", _FLOAT),
        ("txOutPower", _INT),
        ("txPhaseShifter", _INT),
        ("freqSlopeConst", _FLOAT),
        ("txStartTime", _FLOAT),
        ("numAdcSamples", _INT),
        ("digOutSampleRate", _FLOAT),
        ("hpfCornerFreq1", _INT),
        ("hpfCornerFreq2", _INT),
        ("rxGain", _FLOAT),
    ),
    "chirpCfg": (
        ("startIdx", _INT),
        ("endIdx", _INT),
        ("profileId", _INT),
        ("startFreqVar", _FLOAT),
        ("freqSlopeVar", _FLOAT),
        ("idleTimeVar", _FLOAT),
        ("adcStartTimeVar", _FLOAT),
        ("txEnable", _INT),
    ),
    "frameCfg": (
        ("chirpStartIdx", _INT),
        ("chirpEndIdx", _INT),
        ("numLoops", _INT),
        ("numFrames", _INT),
        ("framePeriodicity", _FLOAT),
        ("triggerSelect", _INT),
        ("frameTriggerDelay", _FLOAT),
    ),
    "channelCfg": (("rxChannelEn", _INT), ("txChannelEn", _INT), ("cascading", _INT)),
    "adcCfg": (("numADCBits", _INT), ("adcOutputFmt", _INT)),
    "adcbufCfg": (
        ("subFrameIdx", _INT),
        ("adcOutputFmt", _INT),
        ("SampleSwap", _INT),
        ("ChanInterleave", _INT),
        ("ChirpThreshold", _INT),
    ),
    "lvdsStreamCfg": (("subFrameIdx", _INT), ("enableHeader", _INT), ("dataFmt", _INT), ("enableSW", _INT)),
    "dfeDataOutputMode": (("modeType", _INT),),
}
_REQUIRED = ("profileCfg", "chirpCfg", "frameCfg", "channelCfg", "adcCfg")


def _parse_args(source: str, lineno: int, command: str, tokens: list[str]) -> list[int | float]:
    spec = _COMMANDS[command]
    if command == "adcbufCfg" and len(tokens) == len(spec) - 1:
        spec = spec[1:]  # xWR14xx SDK 1.x form without <subFrameIdx>
    if len(tokens) != len(spec):
        names = " ".join(f"<{name}>" for name, _ in spec)
        raise ConfigError(
            f"{source}:{lineno}: {command}: expected {len(spec)} values ({names}), got {len(tokens)}: {' '.join(tokens)!r}"
        )
    values: list[int | float] = []
    for (name, kind), token in zip(spec, tokens, strict=True):
        try:
            value: int | float = int(token, 0) if kind is int else float(token)
        except ValueError:
            what = "an integer" if kind is int else "a number"
            raise ConfigError(
                f"{source}:{lineno}: {command} <{name}>: expected {what}, got {token!r}"
            ) from None
        if kind is float and not math.isfinite(value):
            raise ConfigError(
                f"{source}:{lineno}: {command} <{name}>: expected a finite number, got {token!r}"
            )
        values.append(value)
    if command == "adcbufCfg" and len(values) == 4:
        values.insert(0, -1)
    return values


def parse_ti_cfg(text: str, source: str = "<cfg>") -> TiCfg:
    """Parse the text of a TI mmWave ``.cfg`` file.

    Parameters
    ----------
    text
        The file's contents.
    source
        The file name, used in every error message.

    Returns
    -------
    TiCfg
        The interpreted commands. Repeated ``frameCfg``/``channelCfg``/``adcCfg``/... lines: the last one
        wins, as when the commands are sent to the device one after another.

    Raises
    ------
    ConfigError
        Naming the file, the line number, the command and what was expected, for a line with the wrong
        number of values or a value that is not a number, a missing required command, a frame that uses
        an undefined chirp or profile, several profiles or per-chirp variations in one frame (a
        :class:`RadarConfig` has one ramp), or the advanced frame mode (``dfeDataOutputMode 3``).
    """
    profiles: dict[int, ProfileCfg] = {}
    chirps: list[ChirpCfg] = []
    singles: dict[str, tuple[int, list[int | float]]] = {}
    other: list[str] = []
    for lineno, raw_line in enumerate(text.splitlines(), start=1):
        line = raw_line.split("%", 1)[0].strip()
        if not line:
            continue
        command, *tokens = line.split()
        if command not in _COMMANDS:
            other.append(line)
            continue
        values = _parse_args(source, lineno, command, tokens)
        if command == "profileCfg":
            profile = ProfileCfg(*values, line=lineno)  # type: ignore[arg-type, misc]
            profiles[profile.profile_id] = profile
        elif command == "chirpCfg":
            chirp = ChirpCfg(*values, line=lineno)  # type: ignore[arg-type, misc]
            if chirp.end_idx < chirp.start_idx:
                raise ConfigError(
                    f"{source}:{lineno}: chirpCfg: expected <endIdx> >= <startIdx>, got {chirp.start_idx} {chirp.end_idx}"
                )
            chirps.append(chirp)
        else:
            singles[command] = (lineno, values)

    present = set(singles) | ({"profileCfg"} if profiles else set()) | ({"chirpCfg"} if chirps else set())
    for command in _REQUIRED:
        if command not in present:
            raise ConfigError(f"{source}: no {command} line; a TI .cfg needs {', '.join(_REQUIRED)}")

    def single(command: str, kind: type) -> object:
        lineno, values = singles[command]
        return kind(*values, line=lineno)

    frame = single("frameCfg", FrameCfg)
    channel = single("channelCfg", ChannelCfg)
    adc = single("adcCfg", AdcCfg)
    adcbuf = single("adcbufCfg", AdcbufCfg) if "adcbufCfg" in singles else None
    lvds = single("lvdsStreamCfg", LvdsStreamCfg) if "lvdsStreamCfg" in singles else None
    dfe_mode = int(singles["dfeDataOutputMode"][1][0]) if "dfeDataOutputMode" in singles else 1
    cfg = TiCfg(
        source=source,
        profiles=profiles,
        chirps=tuple(chirps),
        frame=frame,  # type: ignore[arg-type]
        channel=channel,  # type: ignore[arg-type]
        adc=adc,  # type: ignore[arg-type]
        adcbuf=adcbuf,  # type: ignore[arg-type]
        lvds=lvds,  # type: ignore[arg-type]
        dfe_output_mode=dfe_mode,
        other_commands=tuple(other),
    )
    _check(cfg)
    return cfg


def _check(cfg: TiCfg) -> None:
    src = cfg.source
    if cfg.dfe_output_mode != 1:
        raise ConfigError(
            f"{src}: dfeDataOutputMode {cfg.dfe_output_mode}: expected 1 (frame mode); the continuous (2) and "
            "advanced frame (3) modes are not supported"
        )
    f = cfg.frame
    if f.chirp_end_idx < f.chirp_start_idx or f.num_loops < 1 or f.frame_periodicity_ms <= 0:
        raise ConfigError(
            f"{src}:{f.line}: frameCfg: expected <chirpEndIdx> >= <chirpStartIdx>, <numLoops> >= 1 and "
            f"<framePeriodicity> > 0 ms, got {f.chirp_start_idx} {f.chirp_end_idx} {f.num_loops} ... {f.frame_periodicity_ms}"
        )
    if cfg.num_rx == 0 or cfg.channel.rx_channel_en > 0xF:
        raise ConfigError(
            f"{src}:{cfg.channel.line}: channelCfg <rxChannelEn>: expected a bit mask of 1..4 receivers (1..15), "
            f"got {cfg.channel.rx_channel_en}"
        )
    if cfg.adc.num_adc_bits not in _ADC_BITS:
        raise ConfigError(
            f"{src}:{cfg.adc.line}: adcCfg <numADCBits>: expected 0 (12), 1 (14) or 2 (16 bits), got {cfg.adc.num_adc_bits}"
        )
    if cfg.adc.adc_output_fmt not in (0, 1, 2):
        raise ConfigError(
            f"{src}:{cfg.adc.line}: adcCfg <adcOutputFmt>: expected 0 (real), 1 (complex1x) or 2 (complex2x), "
            f"got {cfg.adc.adc_output_fmt}"
        )
    frame_chirps = cfg.frame_chirps  # raises when a chirp index is not covered
    profile_ids = {c.profile_id for c in frame_chirps}
    for pid in profile_ids:
        if pid not in cfg.profiles:
            line = next(c.line for c in frame_chirps if c.profile_id == pid)
            raise ConfigError(f"{src}:{line}: chirpCfg <profileId>: profile {pid} has no profileCfg line")
    if len(profile_ids) > 1:
        raise ConfigError(
            f"{src}:{f.line}: frameCfg: the frame mixes profiles {sorted(profile_ids)}; expected one profile "
            "(a RadarConfig describes a single chirp ramp)"
        )
    for c in frame_chirps:
        if (
            c.start_freq_var_mhz
            or c.freq_slope_var_khz_per_us
            or c.idle_time_var_us
            or c.adc_start_time_var_us
        ):
            raise ConfigError(
                f"{src}:{c.line}: chirpCfg: expected <startFreqVar> <freqSlopeVar> <idleTimeVar> <adcStartTimeVar> "
                "all 0 (per-chirp variations cannot be expressed in one RadarConfig)"
            )
        if c.tx_enable & ~cfg.channel.tx_channel_en:
            raise ConfigError(
                f"{src}:{c.line}: chirpCfg <txEnable>: {c.tx_enable} uses a transmitter not enabled by "
                f"channelCfg <txChannelEn> {cfg.channel.tx_channel_en}"
            )
    p = cfg.profile
    if p.num_adc_samples < 1 or p.dig_out_sample_rate_ksps <= 0 or p.freq_slope_mhz_per_us <= 0:
        raise ConfigError(
            f"{src}:{p.line}: profileCfg: expected <numAdcSamples> >= 1, <digOutSampleRate> > 0 ksps and "
            f"<freqSlopeConst> > 0 MHz/us, got {p.num_adc_samples}, {p.dig_out_sample_rate_ksps}, {p.freq_slope_mhz_per_us}"
        )
    sampling_us = p.num_adc_samples / (p.dig_out_sample_rate_ksps * 1e-3)
    if p.adc_start_time_us + sampling_us > p.ramp_end_time_us + 1e-9:
        raise ConfigError(
            f"{src}:{p.line}: profileCfg: expected <adcStartTime> + <numAdcSamples>/<digOutSampleRate> "
            f"({p.adc_start_time_us} + {sampling_us:.3f} us) <= <rampEndTime> ({p.ramp_end_time_us} us)"
        )


def radar_config_from_cfg(
    cfg: TiCfg, device: str, radar_id: str = "radar0", stamp_ns: int = 0
) -> RadarConfig:
    """The :class:`RadarConfig` of a parsed TI ``.cfg``.

    Parameters
    ----------
    cfg
        From :func:`parse_ti_cfg`.
    device
        Device family: ``"xwr14xx"``, ``"xwr16xx"``, ``"xwr18xx"`` or ``"xwr68xx"``.
    radar_id
        Name of the radar on the robot.
    stamp_ns
        [ns] header stamp of the configuration message.

    Notes
    -----
    - slope = ``freqSlopeConst`` [MHz/us] * 1e12 -> [Hz/s]; sample rate = ``digOutSampleRate`` [ksps] * 1e3.
    - chirp repetition = ``idleTime + rampEndTime`` [S: TI's chirp timing, one chirp from idle start to
      ramp end]; frame period = ``framePeriodicity`` [ms].
    - ``chirps_per_frame`` counts every chirp of the frame, all transmitters together (TDM-MIMO chirps
      stay in transmit order on the chirp axis); ``num_tx`` counts the transmitters the frame uses.
    - complex1x and complex2x both give ``complex_iq=True``; samples are 16-bit words whatever
      ``numADCBits`` (the DCA1000 receives sign-extended int16) [S: TI readDCA1000].
    - ``rx_spacing_m`` = lambda/2 at the centre of the sampled sweep [A: TI EVM antennas are half-wave spaced].
    - ``hpf_cutoff_hz`` is the HPF1 corner (``hpfCornerFreq1``: 175/235/350/700 kHz) [S]; the anti-alias
      filter is not configured by the ``.cfg`` (``aaf_cutoff_hz=None``).
    """
    if device not in TI_DEVICES:
        raise ConfigError(f"{cfg.source}: device {device!r}: expected one of {', '.join(TI_DEVICES)}")
    p = cfg.profile
    tx_mask = 0
    for c in cfg.frame_chirps:
        tx_mask |= c.tx_enable
    num_tx = max(1, bin(tx_mask).count("1"))
    slope = p.freq_slope_mhz_per_us * 1e12
    sample_rate = p.dig_out_sample_rate_ksps * 1e3
    start = p.start_freq_ghz * 1e9
    centre = start + slope * (p.adc_start_time_us * 1e-6 + 0.5 * p.num_adc_samples / sample_rate)
    return RadarConfig(
        header=Header(stamp_ns=stamp_ns, frame_id="radar"),
        radar_id=radar_id,
        model=device.replace("xwr", "xWR"),
        start_frequency_hz=start,
        slope_hz_per_s=slope,
        sample_rate_hz=sample_rate,
        samples_per_chirp=p.num_adc_samples,
        chirps_per_frame=cfg.chirps_per_frame,
        chirp_repetition_s=(p.idle_time_us + p.ramp_end_time_us) * 1e-6,
        frame_period_s=cfg.frame.frame_periodicity_ms * 1e-3,
        adc_start_s=p.adc_start_time_us * 1e-6,
        num_tx=num_tx,
        num_rx=cfg.num_rx,
        rx_spacing_m=SPEED_OF_LIGHT_M_S / centre / 2.0,
        adc_bits=_ADC_BITS[cfg.adc.num_adc_bits],
        complex_iq=cfg.complex_iq,
        sample_dtype="int16",
        aaf_cutoff_hz=None,
        hpf_cutoff_hz=_HPF1_HZ.get(p.hpf_corner_freq1),
    )


def read_ti_cfg(path: str | os.PathLike[str]) -> TiCfg:
    """Read and parse a ``.cfg`` file; a missing or unreadable file is a :class:`ConfigError`."""
    file = Path(path)
    try:
        text = file.read_text(encoding="utf-8", errors="replace")
    except OSError as exc:
        raise ConfigError(f"{file}: cannot read the TI .cfg file ({exc.strerror or exc})") from exc
    return parse_ti_cfg(text, source=str(file))
