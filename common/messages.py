"""Every message that crosses the bus, as pydantic v2 models.

Conventions (ROS 2 ``common_interfaces`` style):

- every field's description starts with its unit in brackets (``[m]``, ``[rad]``, ``[bpm]``, ``[ns]``);
  ``[-]`` marks a dimensionless value, ``[enum]`` a string from a fixed set;
- every message has a :class:`Header` with the *sensor* time ``stamp_ns`` (integer nanoseconds), the
  ``frame_id`` of the coordinate frame its geometry is expressed in, and a per-publisher ``seq``;
- large arrays are :data:`numpy.ndarray` fields declared with :class:`ArraySpec`; the codec sends them as
  raw bytes with dtype and shape in the metadata, never as JSON lists;
- floats must be finite: a NaN or infinity is a validation error, a missing value is ``None``.

Frames: ``base`` is the robot base frame (x forward, y left, z up). ``radar`` is the radar mount
(boresight +x). ``camera_optical`` is the camera's optical frame (x right, y down, z forward).
Pixel coordinates are OpenCV's: ``u`` to the right, ``v`` down, origin at the top-left pixel centre.
"""

from __future__ import annotations

from enum import Enum, StrEnum
from typing import Annotated, Any, ClassVar, Literal

import numpy as np
from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    GetCoreSchemaHandler,
    GetJsonSchemaHandler,
    field_validator,
)
from pydantic.json_schema import JsonSchemaValue
from pydantic_core import core_schema

Vec3 = tuple[float, float, float]


def vec3(values: Any) -> Vec3:
    """A :data:`Vec3` of Python floats from any length-3 sequence or array (raises ValueError otherwise)."""
    x, y, z = (float(v) for v in values)
    return (x, y, z)


class ArraySpec:
    """Pydantic metadata for an ndarray field: allowed dtypes and number of dimensions.

    Used as ``Annotated[np.ndarray, ArraySpec(("int16",), ndim=3)]``. Validation accepts only an
    ndarray of one of the dtypes with that many dimensions; the JSON Schema written to recordings
    describes the field as a raw-bytes array (``x-activevital-array``).
    """

    def __init__(self, dtypes: tuple[str, ...], ndim: int | None = None) -> None:
        self.dtypes = tuple(np.dtype(d).str for d in dtypes)
        self.dtype_names = tuple(np.dtype(d).name for d in dtypes)
        self.ndim = ndim

    def __get_pydantic_core_schema__(
        self, source: Any, handler: GetCoreSchemaHandler
    ) -> core_schema.CoreSchema:
        return core_schema.with_info_plain_validator_function(
            self._validate, serialization=core_schema.plain_serializer_function_ser_schema(_array_summary)
        )

    def __get_pydantic_json_schema__(
        self, schema: core_schema.CoreSchema, handler: GetJsonSchemaHandler
    ) -> JsonSchemaValue:
        return {
            "type": "object",
            "x-activevital-array": {"dtypes": list(self.dtype_names), "ndim": self.ndim},
            "description": "raw little-endian array bytes; dtype and shape travel in the codec metadata",
        }

    def _validate(self, value: Any, info: core_schema.ValidationInfo) -> np.ndarray:
        # The codec validates the JSON metadata in one pass and passes the decoded arrays in the
        # context; the JSON then holds the array's index in that list instead of the array.
        if type(value) is int and info.context is not None and "arrays" in info.context:
            arrays = info.context["arrays"]
            if not 0 <= value < len(arrays):
                raise ValueError(f"array placeholder {value} refers to no decoded array")
            # (array, dtype str, ndim) as the codec read them from the payload's descriptor: checked as
            # Python values, since each numpy attribute costs microseconds on a cold core (bench bus)
            array, dtype_str, ndim = arrays[value]
            if dtype_str not in self.dtypes and array.dtype.name not in self.dtype_names:
                raise ValueError(f"dtype {array.dtype.name} not allowed; expected one of {self.dtype_names}")
            if self.ndim is not None and ndim != self.ndim:
                raise ValueError(f"expected {self.ndim} dimensions, got shape {array.shape}")
            if dtype_str[1] == "f" and not np.isfinite(array).all():
                raise ValueError("array holds NaN or infinite values")
            return array
        if not isinstance(value, np.ndarray):
            raise ValueError(f"expected a numpy array, got {type(value).__name__}")
        # dtype.str first: dtype.name builds a new string each call (about 2 us, a third of decoding a
        # RadarFrame); the name still admits the same dtype in the other byte order.
        if value.dtype.str not in self.dtypes and value.dtype.name not in self.dtype_names:
            raise ValueError(f"dtype {value.dtype.name} not allowed; expected one of {self.dtype_names}")
        if self.ndim is not None and value.ndim != self.ndim:
            raise ValueError(f"expected {self.ndim} dimensions, got shape {value.shape}")
        if value.dtype.kind == "f" and not np.isfinite(value).all():
            raise ValueError("array holds NaN or infinite values")
        return value


def _array_summary(value: np.ndarray) -> dict[str, Any]:
    return {"dtype": value.dtype.name, "shape": list(value.shape)}


def array_fields(model: type[BaseModel]) -> tuple[str, ...]:
    """Names of the fields of ``model`` that are ndarrays (declared with :class:`ArraySpec`)."""
    cached = model.__dict__.get("_array_field_names")
    if cached is not None:
        return cached
    names = tuple(
        name
        for name, info in model.model_fields.items()
        if any(isinstance(m, ArraySpec) for m in info.metadata)
    )
    model._array_field_names = names  # type: ignore[attr-defined]
    return names


class Header(BaseModel):
    """Sensor time, coordinate frame and sequence number carried by every message."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    stamp_ns: int = Field(
        ge=0,
        le=2**63 - 1,  # int64 like every stamp array and MCAP's times: a larger one is not a time
        description="[ns] sensor time of the measurement (simulated or hardware clock)",
    )
    frame_id: str = Field(
        default="", max_length=64, description="[-] coordinate frame of the geometry fields"
    )
    seq: int = Field(default=0, ge=0, description="[-] per-publisher sequence number, +1 per message")


class Message(BaseModel):
    """Base of every bus message: a header plus a schema name and version known to the codec."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, arbitrary_types_allowed=True)

    schema_name: ClassVar[str] = ""
    schema_version: ClassVar[int] = 1

    header: Header


# --------------------------------------------------------------------------------------------------
# Radar


class RadarConfig(Message):
    """The FMCW chirp configuration of one radar; every quantity the signal chain needs derives from it."""

    schema_name: ClassVar[str] = "activevital.RadarConfig"

    radar_id: str = Field(default="radar0", description="[-] name of the radar on this robot")
    model: str = Field(
        default="sim", description="[-] radar part or source, e.g. 'BGT60TR13C', 'IWR6843', 'sim'"
    )
    start_frequency_hz: float = Field(gt=1e9, description="[Hz] carrier frequency at the start of the ramp")
    slope_hz_per_s: float = Field(gt=0, description="[Hz/s] chirp slope S")
    sample_rate_hz: float = Field(gt=0, description="[Hz] ADC sample rate fs")
    samples_per_chirp: int = Field(ge=8, le=4096, description="[-] ADC samples per chirp per receiver")
    chirps_per_frame: int = Field(ge=1, le=1024, description="[-] chirps per frame")
    chirp_repetition_s: float = Field(gt=0, description="[s] time from one chirp start to the next")
    frame_period_s: float = Field(gt=0, description="[s] time from one frame start to the next (slow time)")
    adc_start_s: float = Field(default=0.0, ge=0, description="[s] delay from ramp start to the first sample")
    num_tx: int = Field(default=1, ge=1, le=4, description="[-] transmitters active per frame")
    num_rx: int = Field(ge=1, le=16, description="[-] receivers")
    rx_spacing_m: float = Field(default=0.0025, ge=0, description="[m] spacing of the receive antennas")
    adc_bits: int = Field(default=16, ge=8, le=16, description="[-] ADC resolution")
    complex_iq: bool = Field(default=False, description="[-] true for complex (I/Q) ADC samples")
    sample_dtype: Literal["int16", "uint16"] = Field(
        default="int16", description="[enum] dtype of RadarFrame.adc; uint16 samples are offset binary"
    )
    aaf_cutoff_hz: float | None = Field(default=None, gt=0, description="[Hz] anti-alias low-pass cut-off")
    hpf_cutoff_hz: float | None = Field(default=None, gt=0, description="[Hz] IF high-pass cut-off")

    @property
    def sampled_bandwidth_hz(self) -> float:
        """[Hz] bandwidth swept while the ADC samples: S * N / fs."""
        return self.slope_hz_per_s * self.samples_per_chirp / self.sample_rate_hz

    @property
    def center_frequency_hz(self) -> float:
        """[Hz] centre frequency of the *sampled* part of the sweep (sets lambda for phase to metres)."""
        first = self.start_frequency_hz + self.slope_hz_per_s * self.adc_start_s
        return first + 0.5 * self.sampled_bandwidth_hz

    @property
    def wavelength_m(self) -> float:
        """[m] wavelength at :attr:`center_frequency_hz`."""
        return SPEED_OF_LIGHT_M_S / self.center_frequency_hz

    @property
    def range_bin_m(self) -> float:
        """[m] spacing of range-FFT bins for an FFT of ``samples_per_chirp`` points: c / (2 B_sampled)."""
        return SPEED_OF_LIGHT_M_S / (2.0 * self.sampled_bandwidth_hz)

    @property
    def max_range_m(self) -> float:
        """[m] unambiguous range: fs c / (4 S) for real samples, twice that for complex."""
        real = self.sample_rate_hz * SPEED_OF_LIGHT_M_S / (4.0 * self.slope_hz_per_s)
        return 2.0 * real if self.complex_iq else real

    @property
    def frame_rate_hz(self) -> float:
        """[Hz] slow-time sample rate."""
        return 1.0 / self.frame_period_s

    def config_id(self) -> str:
        """A short digest of the chirp configuration; frames carry it to detect a changed config."""
        import hashlib

        text = self.model_dump_json(exclude={"header"})
        return hashlib.blake2s(text.encode(), digest_size=6).hexdigest()


SPEED_OF_LIGHT_M_S = 299_792_458.0


class RadarFrameFlags(int, Enum):
    """Bits of :attr:`RadarFrame.flags`."""

    INCOMPLETE = 1  # bytes were missing and are zero-filled
    SATURATED = 2  # samples at the ADC rails
    OUT_OF_ORDER = 4  # reassembled from reordered packets


class MountImu(BaseModel):
    """What an accelerometer on the radar board measured between the previous frame's stamp and this one.

    In the radar's axes at this frame (x along the boresight, y to its left, z up), gravity removed by
    the source. The increments are "preintegrated" (Forster et al., IEEE T-RO 33(1), 2017): from them
    and the previous frames' a chain rebuilds the mount's path up to a constant velocity
    (``services/vitals/dsp/egomotion.py``), the motion the radar added to every range.
    """

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    delta_v_m_s: Vec3 = Field(description="[m/s] v(t_k) - v(t_k-1): the specific force integrated once")
    delta_p_m: Vec3 = Field(
        description="[m] p(t_k) - p(t_k-1) - v(t_k-1) T: the specific force integrated twice over the interval"
    )
    interval_ns: int = Field(
        ge=0, le=10**10, description="[ns] T, from the previous frame's stamp; 0: a new path"
    )
    accel_noise_ug_rthz: float = Field(
        ge=0.0, le=1e4, description="[ug/sqrt(Hz)] the accelerometer's white noise per axis (its datasheet)"
    )


class RadarFrame(Message):
    """One frame of raw ADC samples from every receiver."""

    schema_name: ClassVar[str] = "activevital.RadarFrame"

    radar_id: str = Field(default="radar0", description="[-] radar that produced the frame")
    config_id: str = Field(description="[-] RadarConfig.config_id() of the configuration in force")
    frame_index: int = Field(ge=0, description="[-] frame counter of the source, gaps mean lost frames")
    adc: Annotated[np.ndarray, ArraySpec(("int16", "uint16"), ndim=3)] = Field(
        description="[ADC counts] samples, shape (rx, chirps, samples); complex sources interleave I/Q on the last axis"
    )
    flags: int = Field(default=0, ge=0, description="[-] RadarFrameFlags bits")
    missing_bytes: int = Field(
        default=0, ge=0, description="[B] bytes of the frame that never arrived (zero-filled)"
    )
    imu: MountImu | None = Field(
        default=None, description="[-] the radar board's accelerometer increments; None: no IMU on the board"
    )


class SlowTimeIQ(Message):
    """A block of complex slow-time samples of the chest, from a radar that delivers no ADC cube.

    Continuous-wave, six-port and Doppler radars (and most public datasets) give the slow-time signal
    itself: one complex I/Q sample per sample period at the chest (the chest range bin of an FMCW radar
    whose processing happened elsewhere). Sample ``k`` of the block is at
    ``header.stamp_ns + round(k * 1e9 / sample_rate_hz)``; the vitals chain runs on it from the phase
    step on.
    """

    schema_name: ClassVar[str] = "activevital.SlowTimeIQ"

    radar_id: str = Field(default="radar0", description="[-] radar that produced the samples")
    model: str = Field(
        default="unknown", max_length=128, description="[-] radar or source, e.g. 'six-port 24 GHz', 'csv'"
    )
    carrier_frequency_hz: float = Field(
        gt=1e9, description="[Hz] carrier frequency; sets the wavelength that turns phase into displacement"
    )
    sample_rate_hz: float = Field(gt=0, le=1e6, description="[Hz] slow-time sample rate")
    first_index: int = Field(
        ge=0, description="[-] index of the block's first sample in the source; a jump means lost samples"
    )
    iq: Annotated[np.ndarray, ArraySpec(("complex64", "complex128"), ndim=1)] = Field(
        description="[ADC units] complex samples I + jQ, shape (samples,)"
    )
    range_m: float | None = Field(
        default=None, ge=0, description="[m] range of the chest bin, when the source knows it"
    )
    range_bin: int | None = Field(
        default=None, ge=0, description="[-] chest range bin of the source, when it has one"
    )

    @field_validator("iq")
    @classmethod
    def _finite_samples(cls, value: np.ndarray) -> np.ndarray:
        # ArraySpec checks finiteness for float arrays only; a NaN here would poison a whole window
        if value.size == 0 or value.size > 1_000_000:
            raise ValueError(f"iq must hold 1 to 1000000 samples, got {value.size}")
        if not np.isfinite(value).all():
            raise ValueError("iq holds NaN or infinite values")
        return value


# --------------------------------------------------------------------------------------------------
# Camera and vision


class CameraInfo(Message):
    """Pinhole intrinsics of the colour camera; depth is registered to colour."""

    schema_name: ClassVar[str] = "activevital.CameraInfo"

    width: int = Field(gt=0, le=8192, description="[px] image width")
    height: int = Field(gt=0, le=8192, description="[px] image height")
    fx: float = Field(gt=0, description="[px] focal length along u")
    fy: float = Field(gt=0, description="[px] focal length along v")
    cx: float = Field(description="[px] principal point u")
    cy: float = Field(description="[px] principal point v")
    depth_scale_m: float = Field(default=0.001, gt=0, description="[m] metres per depth-image unit")
    distortion: list[float] = Field(
        default_factory=list, max_length=14, description="[-] OpenCV distortion coefficients"
    )


ImageEncoding = Literal["rgb8", "bgr8", "mono16", "jpeg", "png", "zstd16", "jxl"]


class Image(Message):
    """A colour or depth image, raw or encoded."""

    schema_name: ClassVar[str] = "activevital.Image"

    encoding: ImageEncoding = Field(description="[enum] raw pixel layout, or the codec of an encoded payload")
    width: int = Field(gt=0, le=8192, description="[px] image width")
    height: int = Field(gt=0, le=8192, description="[px] image height")
    data: Annotated[np.ndarray, ArraySpec(("uint8", "uint16"))] = Field(
        description="[-] raw pixels (H, W[, C]) or the encoded bytes (N,) uint8"
    )


class Keypoints2D(Message):
    """The 17 COCO body keypoints of one person in image coordinates."""

    schema_name: ClassVar[str] = "activevital.Keypoints2D"

    image_width: int = Field(gt=0, description="[px] width of the image the keypoints refer to")
    image_height: int = Field(gt=0, description="[px] height of the image the keypoints refer to")
    points_px: Annotated[np.ndarray, ArraySpec(("float32",), ndim=2)] = Field(
        description="[px] (17, 2) keypoint (u, v) in COCO order"
    )
    scores: Annotated[np.ndarray, ArraySpec(("float32",), ndim=1)] = Field(
        description="[-] (17,) confidence 0..1"
    )
    box_px: tuple[float, float, float, float] = Field(description="[px] person box (u0, v0, u1, v1)")
    source: str = Field(default="sim", description="[-] keypoint source, e.g. 'sim', 'vitpose'")


class ChestAnchor(Message):
    """The chest anchor P_ref of the paper, with depth, 3-D point and surface normal."""

    schema_name: ClassVar[str] = "activevital.ChestAnchor"

    valid: bool = Field(description="[-] true when pixel and depth can be trusted")
    u_px: float = Field(description="[px] anchor column (OpenCV u)")
    v_px: float = Field(description="[px] anchor row (OpenCV v, down)")
    depth_m: float | None = Field(default=None, ge=0, description="[m] median depth around the anchor")
    point_m: Vec3 | None = Field(default=None, description="[m] anchor in the camera optical frame")
    normal: Vec3 | None = Field(
        default=None, description="[-] unit chest surface normal, camera optical frame, toward the camera"
    )
    shoulder_width_px: float = Field(default=0.0, ge=0, description="[px] |x_ls - x_rs|")
    image_width: int = Field(gt=0, description="[px] width of the image")
    image_height: int = Field(gt=0, description="[px] height of the image")
    flags: list[str] = Field(
        default_factory=list,
        description="[-] quality flags: keypoint_missing, low_score, back_view, depth_invalid, normal_invalid",
    )


# --------------------------------------------------------------------------------------------------
# Arm and controller


class ArmCommand(Message):
    """A target pose for the radar mount, in the robot base frame."""

    schema_name: ClassVar[str] = "activevital.ArmCommand"

    position_m: Vec3 = Field(description="[m] target radar position, base frame")
    yaw_rad: float = Field(default=0.0, description="[rad] target boresight yaw about base z")
    pitch_rad: float = Field(
        default=0.0, description="[rad] target boresight pitch (positive tilts boresight down)"
    )
    max_speed_m_s: float = Field(default=0.10, gt=0, description="[m/s] speed limit for this move")
    stop: bool = Field(default=False, description="[-] true: hold the current pose, ignore the target")


class ArmState(Message):
    """The measured pose of the radar mount."""

    schema_name: ClassVar[str] = "activevital.ArmState"

    position_m: Vec3 = Field(description="[m] radar position, base frame")
    yaw_rad: float = Field(description="[rad] boresight yaw about base z")
    pitch_rad: float = Field(description="[rad] boresight pitch (positive tilts boresight down)")
    speed_m_s: float = Field(default=0.0, ge=0, description="[m/s] translational speed")
    moving: bool = Field(default=False, description="[-] true while the mount moves")
    estopped: bool = Field(default=False, description="[-] true while the emergency stop holds")
    last_command_seq: int = Field(default=-1, description="[-] seq of the last accepted command")
    rejected_commands: int = Field(
        default=0, ge=0, description="[-] commands refused (stale, estop, out of bounds)"
    )


class ControllerState(StrEnum):
    """States of the alignment state machine."""

    IDLE = "idle"
    ACQUIRE = "acquire"
    APPROACH = "approach"
    ALIGN = "align"
    HOLD = "hold"
    REALIGN = "realign"
    LOST = "lost"


class ControllerStatus(Message):
    """One control step: state, errors, incidence estimate and what the safety layer did."""

    schema_name: ClassVar[str] = "activevital.ControllerStatus"

    state: ControllerState = Field(description="[enum] alignment state")
    paradigm: Literal["static", "proximity", "active"] = Field(description="[enum] controller mode")
    error_px: tuple[float, float] | None = Field(
        default=None, description="[px] (e_x, e_y) with e_y positive up"
    )
    lateral_error_m: float | None = Field(
        default=None, description="[m] chest anchor offset across the boresight, left positive"
    )
    vertical_error_m: float | None = Field(
        default=None, description="[m] chest anchor offset across the boresight, up positive"
    )
    depth_error_m: float | None = Field(default=None, description="[m] D_t - D_ref")
    incidence_deg: float | None = Field(
        default=None, ge=0, le=180, description="[deg] estimated angle between boresight and chest normal"
    )
    aligned: bool = Field(default=False, description="[-] inside the dead band on every axis")
    arm_moving: bool = Field(
        default=False, description="[-] a move was commanded in this step or the arm reports motion"
    )
    clipped: list[str] = Field(
        default_factory=list, description="[-] safety limits that clipped this step's command"
    )


class EStop(Message):
    """Emergency stop: while ``engaged`` the arm driver refuses every command and holds its pose."""

    schema_name: ClassVar[str] = "activevital.EStop"

    engaged: bool = Field(description="[-] true stops the arm until a message with false clears it")
    reason: str = Field(default="", max_length=256, description="[-] who or what engaged it")


# --------------------------------------------------------------------------------------------------
# Vitals


class VitalsEstimate(Message):
    """Breathing and heart-rate estimates over one sliding window; header.stamp_ns is the window end."""

    schema_name: ClassVar[str] = "activevital.VitalsEstimate"

    algorithm: str = Field(description="[-] algorithm name, e.g. 'activevital', 'bandpass'")
    radar_id: str = Field(default="radar0", description="[-] radar whose frames the window holds")
    window_start_ns: int = Field(ge=0, description="[ns] stamp of the first frame in the window")
    window_end_ns: int = Field(ge=0, description="[ns] stamp of the last frame in the window")
    hr_bpm: float | None = Field(default=None, ge=0, description="[bpm] heart rate, None when not valid")
    hr_ungated_bpm: float | None = Field(
        default=None,
        ge=0,
        description="[bpm] the algorithm's heart rate before any validity gate; None only when it gave none",
    )
    br_ungated_bpm: float | None = Field(
        default=None,
        ge=0,
        description="[breaths/min] the breathing rate before any validity gate; None only when none",
    )
    br_bpm: float | None = Field(
        default=None, ge=0, description="[breaths/min] breathing rate, None when not valid"
    )
    breath_peak_times_ns: list[int] = Field(
        default_factory=list, description="[ns] detected breath peak stamps in the window"
    )
    breath_intervals_s: list[float] = Field(
        default_factory=list, description="[s] intervals between consecutive breath peaks"
    )
    range_bin: int = Field(ge=0, description="[-] chest range bin used")
    range_m: float = Field(ge=0, description="[m] range of the chest bin")
    hr_quality_db: float | None = Field(default=None, description="[dB] heart spectral peak-to-floor ratio")
    br_quality_db: float | None = Field(
        default=None, description="[dB] respiration spectral peak-to-floor ratio"
    )
    hr_valid: bool = Field(default=False, description="[-] HR can be trusted")
    br_valid: bool = Field(default=False, description="[-] BR can be trusted")
    motion: bool = Field(default=False, description="[-] body or arm motion corrupted part of the window")
    motion_end_ns: int | None = Field(
        default=None,
        ge=0,
        description="[ns] when the window's last body or arm motion ended (None: no motion); the stretch "
        "after it shows the chest again (the apnea alarm reads breaths there)",
    )
    flags: list[str] = Field(
        default_factory=list,
        description="[-] reasons for invalidity: low_quality, motion, arm_motion, gap, zeros, saturated, stuck_rx",
    )
    frames: int = Field(ge=0, description="[-] frames in the window")


class VitalsWaveform(Message):
    """Breath and heart waveforms of one window (band-passed displacement)."""

    schema_name: ClassVar[str] = "activevital.VitalsWaveform"

    algorithm: str = Field(description="[-] algorithm that produced the waveform")
    window_start_ns: int = Field(ge=0, description="[ns] stamp of the first sample")
    sample_rate_hz: float = Field(gt=0, description="[Hz] waveform sample rate")
    breath_mm: Annotated[np.ndarray, ArraySpec(("float32",), ndim=1)] = Field(
        description="[mm] respiration waveform"
    )
    heart_mm: Annotated[np.ndarray, ArraySpec(("float32",), ndim=1)] = Field(
        description="[mm] cardiac waveform"
    )


class SimTruth(Message):
    """Exact ground truth from the simulator at header.stamp_ns, with the events since the last message."""

    schema_name: ClassVar[str] = "activevital.SimTruth"

    scenario: str = Field(description="[-] scenario name")
    seed: int = Field(description="[-] scenario seed")
    br_bpm: float = Field(
        ge=0, description="[breaths/min] instantaneous breathing rate (60 / current breath interval)"
    )
    hr_bpm: float = Field(
        ge=0, description="[bpm] instantaneous heart rate (60 / current inter-beat interval)"
    )
    breath_peak_times_ns: list[int] = Field(
        default_factory=list,
        description="[ns] breath peaks (end of inhalation) since the previous truth message",
    )
    beat_times_ns: list[int] = Field(
        default_factory=list, description="[ns] heartbeats since the previous truth message"
    )
    chest_point_m: Vec3 = Field(
        description="[m] true chest point, base frame: the simulator's anatomical one (sternum, fourth "
        "costal cartilages), not the paper's anchor of the keypoints"
    )
    chest_normal: Vec3 = Field(description="[-] true outward chest normal, base frame")
    radar_position_m: Vec3 = Field(description="[m] radar position used for this instant, base frame")
    range_m: float = Field(ge=0, description="[m] radar to chest anchor distance")
    incidence_deg: float = Field(
        ge=0, le=180, description="[deg] angle between boresight and the chest normal (reversed)"
    )
    off_axis_deg: float = Field(
        default=0.0, ge=0, le=180, description="[deg] angle between boresight and the line to the chest"
    )
    body_moving: bool = Field(default=False, description="[-] a random body movement is in progress")


class SimClock(Message):
    """The simulated world's clock: sensor time t [s] = (wall_ns - epoch_wall_ns) * speed / 1e9.

    Owned by the simulated radar driver; the other simulated drivers ask for it before they start so
    that every process evaluates the same scenario at the same sensor times.
    """

    schema_name: ClassVar[str] = "activevital.SimClock"

    epoch_wall_ns: int = Field(ge=0, description="[ns] wall-clock (Unix) time at which sensor time is 0")
    speed: float = Field(gt=0, le=1000, description="[-] simulated seconds per wall-clock second")
    duration_s: float = Field(gt=0, description="[s] scenario duration; drivers stop producing after it")
    scenario: str = Field(description="[-] scenario name")
    scenario_json: str = Field(
        description="[-] the scenario, as JSON, so that every driver simulates the same world"
    )
    lockstep_step_s: float | None = Field(
        default=None,
        gt=0,
        description="[s] lock-step: sensor time advances in steps of this length, each only when every "
        "participant handled the previous one (sim/step, sim/ack); None: paced by the wall clock",
    )


class SimStep(Message):
    """Lock-step: the simulated clock may advance through step ``index``, sensor time
    (``start_ns``, ``end_ns``]; published by the simulated radar when every participant acknowledged
    the step before (see ``activevital.common.lockstep``)."""

    schema_name: ClassVar[str] = "activevital.SimStep"

    index: int = Field(ge=0, description="[-] step number, from 0")
    start_ns: int = Field(description="[ns] sensor time the step starts after (exclusive; -1 for step 0)")
    end_ns: int = Field(ge=0, description="[ns] sensor time the step ends at (inclusive)")
    participants: list[str] = Field(
        description="[-] services that acknowledge every step, in the order data flows through a step"
    )


class SimAck(Message):
    """Lock-step: ``service`` has handled every step up to ``index`` and published what they produced."""

    schema_name: ClassVar[str] = "activevital.SimAck"

    service: str = Field(description="[-] the acknowledging service")
    index: int = Field(ge=0, description="[-] last step handled (acknowledgements are cumulative)")
    published: dict[str, int] = Field(
        default_factory=dict,
        description="[-] messages the service has published so far, per stream (cumulative counts)",
    )


class AlarmKind(StrEnum):
    """What an alarm is about (README "Alarms" says what each means and its defaults)."""

    APNEA = "apnea"
    HR_HIGH = "hr_high"
    HR_LOW = "hr_low"
    BR_HIGH = "br_high"
    BR_LOW = "br_low"
    SIGNAL_LOST = "signal_lost"
    SUBJECT_LOST = "subject_lost"
    SENSOR_FAULT = "sensor_fault"


class VitalsAlarm(Message):
    """One alarm's state after an event; header.stamp_ns is the sensor time of the event.

    An alarm is latched: it stays on the active list after its condition ends until someone
    acknowledges it, and the ``cleared`` event (condition ended and acknowledged) closes it.
    """

    schema_name: ClassVar[str] = "activevital.VitalsAlarm"

    alarm_id: str = Field(min_length=1, max_length=32, description="[-] id to acknowledge it by")
    kind: AlarmKind = Field(description="[enum] what the alarm is about")
    severity: Literal["high", "medium", "low"] = Field(description="[enum] alarm priority")
    event: Literal["raised", "acknowledged", "ended", "cleared"] = Field(
        description="[enum] what just happened: raised (also re-raised after a restart), acknowledged, "
        "ended (the condition no longer holds, still latched), cleared (ended and acknowledged)"
    )
    radar_id: str = Field(default="radar0", description="[-] radar whose data raised it")
    message: str = Field(max_length=256, description="[-] what a caregiver reads")
    started_ns: int = Field(ge=0, description="[ns] sensor time the condition began to hold")
    raised_ns: int = Field(ge=0, description="[ns] sensor time the alarm was raised")
    condition_active: bool = Field(description="[-] the condition still holds")
    acknowledged: bool = Field(default=False, description="[-] someone acknowledged it")
    acknowledged_ns: int | None = Field(
        default=None, ge=0, description="[ns] sensor time of the acknowledgement"
    )
    ended_ns: int | None = Field(default=None, ge=0, description="[ns] sensor time the condition ended")
    cleared_ns: int | None = Field(default=None, ge=0, description="[ns] sensor time it was cleared")
    evidence: dict[str, float] = Field(
        default_factory=dict,
        description="[-] last values and durations, the unit in each key's suffix (_s, _bpm, _ns, _fraction)",
    )
    restored: bool = Field(default=False, description="[-] re-raised from the store after a service restart")


class VitalsTrend(Message):
    """HR and BR summarised per time bucket (the caregiver page's 24 h trend); header.stamp_ns: newest data."""

    schema_name: ClassVar[str] = "activevital.VitalsTrend"

    bucket_s: float = Field(gt=0, description="[s] length of one bucket")
    bucket_start_ns: Annotated[np.ndarray, ArraySpec(("int64",), ndim=1)] = Field(
        description="[ns] (B,) sensor time at which each bucket starts"
    )
    hr_bpm: Annotated[np.ndarray, ArraySpec(("float32",), ndim=1)] = Field(
        description="[bpm] (B,) median of the bucket's valid HR; 0 where hr_count is 0"
    )
    hr_count: Annotated[np.ndarray, ArraySpec(("int32",), ndim=1)] = Field(
        description="[-] (B,) valid HR windows in each bucket"
    )
    br_bpm: Annotated[np.ndarray, ArraySpec(("float32",), ndim=1)] = Field(
        description="[breaths/min] (B,) median of the bucket's valid BR; 0 where br_count is 0"
    )
    br_count: Annotated[np.ndarray, ArraySpec(("int32",), ndim=1)] = Field(
        description="[-] (B,) valid BR windows in each bucket"
    )


class BreathStats(Message):
    """Breath intervals of a time range and their statistics; header.stamp_ns: end of the range."""

    schema_name: ClassVar[str] = "activevital.BreathStats"

    start_ns: int = Field(ge=0, description="[ns] sensor time of the first breath counted")
    end_ns: int = Field(ge=0, description="[ns] sensor time of the last breath counted")
    peak_times_ns: Annotated[np.ndarray, ArraySpec(("int64",), ndim=1)] = Field(
        description="[ns] (K,) breath peaks (end of inhalation), each breath once"
    )
    intervals_s: Annotated[np.ndarray, ArraySpec(("float64",), ndim=1)] = Field(
        description="[s] (K-1,) intervals between consecutive breaths"
    )
    stats: dict[str, float] = Field(
        default_factory=dict,
        description="[-] breath-interval statistics and breath-rate variability (neurokit2 RRV_* indices "
        "in their own units: ms for intervals and their spread, - for ratios); empty below 3 breaths",
    )


# --------------------------------------------------------------------------------------------------
# Services


class Status(Message):
    """What a service answers on its ``{service}/status`` queryable."""

    schema_name: ClassVar[str] = "activevital.Status"

    service: str = Field(description="[-] service name")
    state: Literal["starting", "running", "stopping", "error"] = Field(description="[enum] life-cycle state")
    uptime_s: float = Field(ge=0, description="[s] wall time since start")
    counters: dict[str, int] = Field(
        default_factory=dict, description="[-] counters: received, published, rejected_<key>, ..."
    )
    last_error: str | None = Field(default=None, description="[-] the last error, if any")
    detail: dict[str, str] = Field(
        default_factory=dict, description="[-] service-specific facts (driver, algorithm, ...)"
    )


ALL_MESSAGES: tuple[type[Message], ...] = (
    RadarConfig,
    RadarFrame,
    CameraInfo,
    Image,
    Keypoints2D,
    ChestAnchor,
    ArmCommand,
    ArmState,
    EStop,
    ControllerStatus,
    VitalsEstimate,
    VitalsWaveform,
    SimTruth,
    SimClock,
    SimStep,
    SimAck,
    Status,
    VitalsAlarm,
    VitalsTrend,
    BreathStats,
    SlowTimeIQ,
)

MESSAGES_BY_SCHEMA: dict[str, type[Message]] = {m.schema_name: m for m in ALL_MESSAGES}
