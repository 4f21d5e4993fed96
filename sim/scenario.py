"""Scenario files: the simulated world as a JSON document, built-in scenarios, random subjects, radar presets.

A scenario describes one subject in front of the robot for ``duration_s`` seconds: where the chest is, how
the torso is turned, how the subject breathes and how the heart moves the chest wall, random body
movements, the radar preset and its SNR, the arm's start pose and limits, camera and noise settings, and
the static clutter of the room. Every key is optional and has a default; an unknown key at any level is an
error that names it. Units are in the key names (``_m``, ``_deg``, ``_mm``, ``_bpm``, ``_s``).

Frames: positions are in the robot base frame (x forward, y left, z up). ``subject.yaw_deg`` rotates the
torso about +z; 0 means the subject faces the robot (chest normal along -x). ``subject.pitch_deg`` is a
lean back (positive tilts the chest normal up). ``arm.start_yaw_deg`` is the radar boresight yaw about +z;
0 points the boresight along +x.

Provenance: the FMCW numbers of the presets are the paper's [P] as derived in dsp-and-sim.md 1.3 [V];
32 chirps per frame, the filter cut-offs, every default of the body, noise, arm and clutter are ours [A]
unless the field description says otherwise.
"""

from __future__ import annotations

import json
import pathlib
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from activevital.common.errors import ConfigError
from activevital.common.messages import SPEED_OF_LIGHT_M_S, Header, RadarConfig

Vec3 = tuple[float, float, float]


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


class Breathing(_Section):
    """Respiratory chest motion; the waveform is non-sinusoidal and varies from breath to breath."""

    rate_bpm: float = Field(default=12.0, gt=2.0, le=60.0, description="[breaths/min] mean breathing rate")
    depth_mm: float = Field(
        default=5.0, ge=0.0, le=30.0, description="[mm] peak-to-peak anterior-posterior motion at the sternum"
    )
    rate_variability: float = Field(
        default=0.21,
        ge=0.0,
        le=0.5,
        description="[-] coefficient of variation of the breath intervals [S: Tobin 1988, 20.8 +- 11.5 %]",
    )
    depth_variability: float = Field(
        default=0.33,
        ge=0.0,
        le=0.5,
        description="[-] coefficient of variation of the per-breath depth [S: Tobin 1988, VT 33 +- 15 %]",
    )
    inhale_fraction: float = Field(
        default=0.4,
        gt=0.1,
        lt=0.9,
        description="[-] mean fraction of a breath spent inhaling [S: Tobin 1983]",
    )
    inhale_fraction_sd: float = Field(
        default=0.072,
        ge=0.0,
        le=0.2,
        description="[-] per-breath standard deviation of the inhale fraction [S: Tobin 1988, CV 17.9 %]",
    )
    exhale_time_constant: float = Field(
        default=0.3,
        ge=0.05,
        le=2.0,
        description="[-] passive-exhalation time constant as a fraction of the exhale time; large is linear",
    )
    sinusoidal_above_bpm: float = Field(
        default=20.0,
        gt=2.0,
        le=60.0,
        description="[breaths/min] above this mean rate the breath shape is mostly sinusoidal [A]",
    )
    rib_cage_lag_s: float = Field(
        default=0.2,
        ge=-1.0,
        le=1.0,
        description="[s] the rib cage's motion lags the abdomen's by this much [S: De Groote 1997]",
    )
    cranial_fraction: float = Field(
        default=0.3,
        ge=0.0,
        le=1.0,
        description="[-] cranial motion of the upper rib cage per unit of its ventral motion [S: Wade 1954]",
    )
    lateral_mm: float = Field(
        default=1.5,
        ge=0.0,
        le=10.0,
        description="[mm] peak-to-peak lateral expansion of each side of the lower rib cage [S: Wade 1954]",
    )


class Heart(_Section):
    """Cardiac chest-wall motion: a localised pulse at the precordium plus a whole-body ballistic term."""

    rate_bpm: float = Field(default=72.0, ge=30.0, le=200.0, description="[bpm] mean heart rate")
    displacement_mm: float = Field(
        default=0.3, ge=0.0, le=3.0, description="[mm] peak-to-peak chest-wall motion at the precordium"
    )
    hrv_sdnn_ms: float = Field(
        default=40.0, ge=0.0, le=200.0, description="[ms] standard deviation of the inter-beat intervals"
    )
    bcg_mm: float = Field(
        default=0.04,
        ge=0.0,
        le=1.0,
        description="[mm] peak-to-peak whole-body ballistocardiographic motion [A]",
    )
    present: bool = Field(
        default=True,
        description="[-] false removes every cardiac motion (heart-free control windows); beats stay in truth",
    )
    second_harmonic_db: float = Field(
        default=-6.0,
        ge=-40.0,
        le=6.0,
        description="[dB] amplitude of the template's 2nd beat harmonic relative to its fundamental",
    )
    rsa_bpm: float = Field(
        default=4.0,
        ge=0.0,
        le=30.0,
        description="[bpm] peak-to-peak swing of the heart rate with each breath (respiratory sinus arrhythmia)",
    )


class Movement(_Section):
    """One random body movement: a raised-cosine step of the whole body."""

    start_s: float = Field(ge=0.0, description="[s] start of the movement")
    duration_s: float = Field(gt=0.0, le=60.0, description="[s] duration of the movement")
    amplitude_mm: float = Field(ge=-500.0, le=500.0, description="[mm] size of the step")
    direction: Vec3 | None = Field(
        default=None,
        description="[-] step direction in the base frame; None draws one from the seed (mostly anterior-posterior)",
    )


class Apnea(_Section):
    """A breath hold: the chest stops breathing for ``duration_s`` (breath peaks after it move later)."""

    start_s: float = Field(ge=0.0, description="[s] start of the breath hold")
    duration_s: float = Field(gt=0.0, le=600.0, description="[s] length of the breath hold")


class Sigh(_Section):
    """A sigh: the breath whose peak is nearest ``start_s`` is ``depth_factor`` times deeper."""

    start_s: float = Field(ge=0.0, description="[s] time of the sigh's peak (nearest breath)")
    depth_factor: float = Field(
        default=2.5, gt=1.0, le=6.0, description="[-] depth relative to a normal breath [S: Ramirez 2014]"
    )


class Subject(_Section):
    """The person: chest anchor, torso orientation and size, breathing, heart, body motion."""

    present: bool = Field(
        default=True, description="[-] false: an empty room (no body echo or image); the World still runs"
    )
    chest_position_m: Vec3 = Field(
        default=(1.0, 0.0, 1.05), description="[m] the chest anchor on the torso surface, base frame"
    )
    yaw_deg: float = Field(
        default=0.0, ge=-180.0, le=180.0, description="[deg] torso rotation about +z, 0 faces the robot"
    )
    pitch_deg: float = Field(
        default=0.0, ge=-45.0, le=45.0, description="[deg] lean back (positive tilts the chest up)"
    )
    breathing: Breathing = Field(default_factory=Breathing)
    heart: Heart = Field(default_factory=Heart)
    movements: list[Movement] = Field(default_factory=list, description="[-] scripted body movements")
    apneas: list[Apnea] = Field(default_factory=list, description="[-] breath holds")
    sighs: list[Sigh] = Field(default_factory=list, description="[-] sighs (deep breaths)")
    random_movements_per_min: float = Field(
        default=0.0, ge=0.0, le=30.0, description="[1/min] rate of extra Poisson-timed body movements [A]"
    )
    sway_mm: float = Field(
        default=1.5, ge=0.0, le=20.0, description="[mm] rms postural sway below 0.05 Hz, per axis"
    )
    sway_yaw_deg: float = Field(
        default=1.0, ge=0.0, le=10.0, description="[deg] rms postural yaw sway of the body below 0.05 Hz"
    )
    arms: bool = Field(
        default=True, description="[-] upper arms as radar scatterers beside the torso (they do not breathe)"
    )
    arm_motion_mm: float = Field(
        default=1.0, ge=0.0, le=20.0, description="[mm] rms independent slow motion of each upper arm [A]"
    )
    shoulder_width_m: float = Field(
        default=0.36, gt=0.2, le=0.6, description="[m] distance between the shoulder keypoints [A]"
    )
    shoulder_to_hip_m: float = Field(
        default=0.5,
        gt=0.25,
        le=0.8,
        description="[m] vertical distance between shoulder and hip keypoints [A]",
    )
    torso_half_width_m: float = Field(
        default=0.16, gt=0.08, le=0.3, description="[m] half width of the torso section"
    )
    torso_half_depth_m: float = Field(
        default=0.10, gt=0.05, le=0.2, description="[m] half depth of the torso section"
    )


class RadarSettings(_Section):
    """Which chirp configuration, how much noise, and the scattering model's knobs."""

    preset: Literal["paper", "band_consistent"] = Field(
        default="paper", description="[enum] radar_preset() name"
    )
    snr_db: float = Field(
        default=20.0,
        ge=-20.0,
        le=80.0,
        description="[dB] chest-bin SNR at 1 m, normal incidence, after the range FFT",
    )
    phase_noise_mrad: float = Field(
        default=2.0, ge=0.0, le=100.0, description="[mrad] rms common phase jitter per chirp"
    )
    leakage_db: float = Field(
        default=10.0,
        ge=-60.0,
        le=60.0,
        description="[dB] Tx-to-Rx leakage amplitude relative to the 1 m chest return",
    )
    beamwidth_deg: float = Field(
        default=80.0, gt=5.0, le=180.0, description="[deg] one-way half-power beamwidth"
    )
    facet_size_m: float = Field(
        default=0.016, ge=0.008, le=0.04, description="[m] edge of the torso's scattering facets"
    )
    skin_power_reflectivity: float = Field(
        default=0.38, gt=0.0, le=1.0, description="[-] |Gamma|^2 of skin at 60 GHz"
    )
    imu_noise_ug_rthz: float | None = Field(
        default=70.0,
        ge=0.0,
        le=10000.0,
        description="[ug/sqrt(Hz)] white noise of the accelerometer on the radar board (sim/imu.py; "
        "70: TDK ICM-42688-P datasheet); None: the board has none and frames carry no IMU increments",
    )


class Clutter(_Section):
    """Static scatterers of the room."""

    chair: bool = Field(default=True, description="[-] a chair back behind the subject")
    chair_distance_m: float = Field(
        default=0.35, gt=0.1, le=2.0, description="[m] chair back behind the chest anchor"
    )
    chair_rcs_m2: float = Field(
        default=0.05, gt=0.0, le=10.0, description="[m^2] radar cross-section of the chair back"
    )
    back_wall_x_m: float | None = Field(
        default=3.5, gt=0.5, description="[m] plane x = this, facing the robot; None: no wall"
    )
    side_wall_y_m: float | None = Field(default=-2.0, description="[m] plane y = this; None: no wall")
    wall_reflectivity: float = Field(
        default=0.5, ge=0.0, le=1.0, description="[-] amplitude reflection coefficient of walls"
    )
    floor_multipath: float = Field(
        default=0.3,
        ge=0.0,
        le=1.0,
        description="[-] amplitude of the radar-chest-floor-radar path relative to the direct chest echo",
    )


class Arm(_Section):
    """Start pose and limits of the radar mount."""

    start_position_m: Vec3 = Field(
        default=(0.0, 0.0, 1.05), description="[m] radar position at start, base frame"
    )
    start_yaw_deg: float = Field(default=0.0, ge=-180.0, le=180.0, description="[deg] boresight yaw at start")
    start_pitch_deg: float = Field(
        default=0.0, ge=-60.0, le=60.0, description="[deg] boresight pitch at start (down positive)"
    )
    # [A] A light service arm (e.g. a 6-7 DoF cobot wrist) that can do 0.5 m/s; the controller keeps it
    # at 0.25 m/s within 0.6 m of the person (ControllerSettings.near_person_m).
    max_speed_m_s: float = Field(default=0.5, gt=0.0, le=2.0, description="[m/s] translational speed limit")
    max_accel_m_s2: float = Field(
        default=1.0, gt=0.0, le=20.0, description="[m/s^2] translational acceleration limit"
    )
    max_angular_speed_deg_s: float = Field(
        default=90.0, gt=0.0, le=720.0, description="[deg/s] yaw and pitch rate limit"
    )
    max_angular_accel_deg_s2: float = Field(
        default=180.0, gt=0.0, le=7200.0, description="[deg/s^2] yaw and pitch acceleration limit"
    )
    workspace_min_m: Vec3 = Field(
        default=(-0.3, -0.7, 0.4), description="[m] lower corner of the reachable box"
    )
    workspace_max_m: Vec3 = Field(
        default=(0.7, 0.7, 1.6), description="[m] upper corner of the reachable box"
    )
    jitter_mm: float = Field(
        default=0.02, ge=0.0, le=5.0, description="[mm] rms tracking jitter per axis, 0.5-5 Hz"
    )


class Camera(_Section):
    """The RGB-D camera riding on the arm."""

    # [A] 640 x 480 at 87 degrees (a RealSense D435's depth field of view): with 69 degrees the hips
    # leave the image once the radar is centred on the chest at D_ref = 0.8 m (the camera rides above
    # the radar), and at 320 x 240 the 5 px dead band alone is 2.4 cm at D_ref.
    width: int = Field(default=640, ge=32, le=1920, description="[px] image width")
    height: int = Field(default=480, ge=32, le=1080, description="[px] image height")
    hfov_deg: float = Field(default=87.0, gt=10.0, lt=170.0, description="[deg] horizontal field of view")
    offset_m: Vec3 = Field(
        default=(0.0, 0.0, 0.06),
        description="[m] camera centre relative to the radar, mount frame (forward, left, up)",
    )
    depth_scale_m: float = Field(default=0.001, gt=0.0, le=0.1, description="[m] metres per depth unit")
    max_depth_m: float = Field(default=6.0, gt=0.2, le=60.0, description="[m] depth beyond this is invalid")
    stereo_baseline_m: float = Field(
        default=0.050,
        gt=0.0,
        le=1.0,
        description="[m] stereo baseline of the depth imagers [S: RealSense D435, 50 mm]",
    )
    disparity_step_px: float = Field(
        default=1.0 / 32.0,
        ge=0.0,
        le=1.0,
        description="[px] disparity quantisation step, 0 = continuous [S: RealSense D4xx, 1/32 px subpixel]",
    )


class Noise(_Section):
    """Camera-side noise."""

    keypoint_px: float = Field(
        default=0.0,
        ge=0.0,
        le=100.0,
        description="[px] extra rms keypoint noise per axis on top of the detector model (whose jitter "
        "scales with the person's size in the image); the `ideal` detector's only position noise",
    )
    keypoint_dropout: float = Field(
        default=0.02,
        ge=0.0,
        le=1.0,
        description="[-] probability that a keypoint drops out in one frame, independently [A]",
    )
    depth_mm: float = Field(
        default=5.0,
        ge=0.0,
        le=500.0,
        description="[mm] rms depth noise at 1 m (grows with depth^2): a disparity error of "
        "depth_mm * fx * baseline / 1 m^2 px rms, 0.084 px at the default camera",
    )
    depth_correlation_px: float = Field(
        default=7.0,
        ge=1.0,
        le=64.0,
        description="[px] width of the block-matching window over which the disparity error is "
        "correlated (1 = independent per pixel) [A]",
    )
    depth_invalid_fraction: float = Field(
        default=0.01,
        ge=0.0,
        le=1.0,
        description="[-] fraction of pixels lost in random holes (patches of about 2 depth_correlation_px)",
    )


class Detector(_Section):
    """The keypoint detector's error model, rate and latency (docs/simulator.md, Vision)."""

    model: Literal["realistic", "ideal"] = Field(
        default="realistic",
        description="[enum] realistic: the error model below; ideal: the torso template projected "
        "exactly, plus noise.keypoint_px (the simulator before issue 12)",
    )
    rate_hz: float = Field(
        default=2.8,
        gt=0.0,
        le=120.0,
        description="[Hz] frames the keypoint model finishes per second [S: ViTPose-B, one CPU core, "
        "benchmarks/vitpose_perf.py; ViTPose-S 7.8]",
    )
    latency_s: float = Field(
        default=0.357,
        ge=0.0,
        le=5.0,
        description="[s] image to keypoints (one frame's processing, 1 / 2.8 Hz for ViTPose-B) [A]",
    )
    jitter_fraction: float = Field(
        default=0.1,
        ge=0.0,
        le=2.0,
        description="[-] frame-to-frame jitter per axis in units of the COCO keypoint sigma times the "
        "person's scale sqrt(box area) [S: COCO OKS sigmas; A: the fraction]",
    )
    shoulder_offset_mm: Vec3 = Field(
        default=(10.0, 25.0, 0.0),
        description="[mm] mean shoulder keypoint offset from the glenohumeral centre (outward, up, "
        "forward) [S: Nakano et al. 2020; A: direction]",
    )
    hip_offset_mm: Vec3 = Field(
        default=(20.0, 35.0, 0.0),
        description="[mm] mean hip keypoint offset from the hip joint centre (outward, up, forward) "
        "[S: Needham et al. 2021, 30-50 mm; A: direction]",
    )
    offset_spread_mm: float = Field(
        default=10.0,
        ge=0.0,
        le=100.0,
        description="[mm] per-subject rms spread of each torso keypoint offset, per axis [A]",
    )
    outlier_probability: float = Field(
        default=0.01,
        ge=0.0,
        le=1.0,
        description="[-] per keypoint and frame: a gross error (a Ronchi-Perona miss, OKS < 0.5) with a "
        "low score [A]",
    )
    swap_probability: float = Field(
        default=0.01,
        ge=0.0,
        le=1.0,
        description="[-] per left/right pair and frame: the two keypoints exchanged (an inversion) [A]",
    )
    occlusions_per_min: float = Field(
        default=0.5,
        ge=0.0,
        le=60.0,
        description="[1/min] Poisson rate of occlusions that hide one torso keypoint for 0.5-2 s [A]",
    )


class Scenario(_Section):
    """One simulated session: the subject, the room, the radar, the arm and the camera."""

    name: str = Field(default="unnamed", min_length=1, max_length=128, description="[-] scenario name")
    seed: int = Field(default=0, ge=0, lt=2**63, description="[-] seed of every random draw")
    duration_s: float = Field(default=75.0, gt=0.0, le=3600.0, description="[s] length of the session")
    subject: Subject = Field(default_factory=Subject)
    radar: RadarSettings = Field(default_factory=RadarSettings)
    clutter: Clutter = Field(default_factory=Clutter)
    arm: Arm = Field(default_factory=Arm)
    camera: Camera = Field(default_factory=Camera)
    noise: Noise = Field(default_factory=Noise)
    detector: Detector = Field(default_factory=Detector)


# --------------------------------------------------------------------------------------------------
# Built-in scenarios

_BUILTINS: dict[str, dict] = {
    # The paper's static setting [P]: the subject faces the radar at about 1 m, aimed at the anchor.
    "aligned": {
        "name": "aligned",
        "seed": 1,
        "subject": {"chest_position_m": [1.0, 0.0, 1.05], "yaw_deg": 0.0},
        "arm": {"start_position_m": [0.0, 0.0, 1.05], "start_yaw_deg": 0.0},
    },
    # Off-axis and rotated: the robot starts beside the subject, who sits turned away [A].
    "unconstrained": {
        "name": "unconstrained",
        "seed": 2,
        "subject": {
            "chest_position_m": [1.0, -0.15, 1.05],
            "yaw_deg": 35.0,
            "movements": [{"start_s": 40.0, "duration_s": 1.5, "amplitude_mm": 8.0}],
        },
        "arm": {"start_position_m": [0.0, 0.25, 0.95], "start_yaw_deg": 0.0},
    },
}


def builtin_scenarios() -> list[str]:
    """Names accepted by :func:`load_scenario` without a file."""
    return sorted(_BUILTINS)


def _format_validation_error(error: ValidationError, source: str) -> str:
    lines = []
    for item in error.errors():
        path = ".".join(str(p) for p in item["loc"]) or "<root>"
        if item["type"] == "extra_forbidden":
            lines.append(f"{source}: unknown key '{path}'")
        else:
            lines.append(f"{source}: {path}: {item['msg']} (got {item.get('input')!r})")
    return "; ".join(lines)


def scenario_from_dict(data: dict, source: str = "<scenario>") -> Scenario:
    """Validate a decoded scenario document.

    Raises
    ------
    ConfigError
        Naming ``source``, each offending key path (e.g. ``subject.heart.rate_bpm``) and what was expected.
    """
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: a scenario must be a JSON object, got {type(data).__name__}")
    try:
        return Scenario.model_validate(data)
    except ValidationError as error:
        raise ConfigError(_format_validation_error(error, source)) from None


def load_scenario(name_or_path: str | pathlib.Path) -> Scenario:
    """A built-in scenario by name, or a scenario JSON file.

    Parameters
    ----------
    name_or_path
        One of :func:`builtin_scenarios` or the path of a JSON file.

    Raises
    ------
    ConfigError
        The file is missing or not JSON, or a key is unknown or out of range (the message names the file
        and the key path).
    """
    if (
        isinstance(name_or_path, str)
        and name_or_path in _BUILTINS
        and not pathlib.Path(name_or_path).exists()
    ):
        return scenario_from_dict(_BUILTINS[name_or_path], f"built-in scenario '{name_or_path}'")
    path = pathlib.Path(name_or_path)
    if not path.is_file():
        raise ConfigError(
            f"{path}: no such scenario file, and not a built-in scenario ({', '.join(builtin_scenarios())})"
        )
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as error:
        raise ConfigError(
            f"{path}: not valid JSON: {error.msg} at line {error.lineno} column {error.colno}"
        ) from None
    except (OSError, UnicodeDecodeError) as error:
        raise ConfigError(f"{path}: cannot read the scenario file: {error}") from None
    return scenario_from_dict(data, str(path))


RANDOM_RANGES = {
    "breathing.depth_mm": (3.0, 6.0),
    "breathing.rate_variability": (0.093, 0.323),
    "breathing.inhale_fraction": (0.35, 0.5),
    "breathing.exhale_time_constant": (0.15, 0.5),
    "breathing.rib_cage_lag_s": (0.1, 0.3),
    "breathing.cranial_fraction": (0.2, 0.4),
    "breathing.lateral_mm": (1.0, 2.0),
    "heart.rate_bpm": (50.0, 110.0),
    "heart.displacement_mm": (0.1, 0.5),
    "heart.hrv_sdnn_ms": (20.0, 50.0),
    "heart.second_harmonic_db": (-12.0, 0.0),
    "heart.rsa_bpm": (2.0, 6.0),
    "sway_mm": (1.0, 3.0),
    "sway_yaw_deg": (0.5, 1.5),
    "random_movements_per_min": (0.5, 2.0),
    "yaw_deg": (-45.0, 45.0),
    "chest_position_m.x": (0.8, 1.2),
    "chest_position_m.y": (-0.3, 0.3),
    "chest_position_m.z": (0.95, 1.15),
}
"""Uniform ranges of :func:`random_scenarios` (keys relative to ``subject``); each range and its source is
listed in docs/simulator.md. ``heart.hrv_sdnn_ms`` is drawn from its range and then scaled by
70 / rate_bpm (the range is at 70 bpm)."""

BREATH_VARIABILITY_RANGES = {
    "breathing.depth_variability": (0.181, 0.479),
    "inhale_fraction_cv": (0.114, 0.244),
}
"""Uniform ranges of the breath-to-breath variability :func:`random_scenarios` draws from a stream of its
own (so that adding them left every other draw of a seed as it was): the per-breath depth's coefficient
of variation, and that of the fraction spent inhaling (``breathing.inhale_fraction_sd`` is it times the
subject's ``inhale_fraction``). With ``breathing.rate_variability`` in :data:`RANDOM_RANGES` they are
Tobin et al. 1988's means +- one standard deviation over 65 healthy subjects at rest (docs/simulator.md):
breath-to-breath CV of the rate 20.8 +- 11.5 %, of the tidal volume 33 +- 14.9 %, of Ti/Ttot
17.9 +- 6.5 %."""

BREATHING_RATE_PRIORS = {
    "paper": ("normal", 13.0, 3.0, 8.0, 20.0),
    "fast": ("uniform", 20.0, 26.0, 20.0, 26.0),
}
"""[breaths/min] breathing-rate draw per population: ``paper`` is the paper-comparable set, normal
13 +- 3 clipped to 8-20 (adults at rest, docs/simulator.md); ``fast`` is the fast-breathing stress set,
uniform 20-26, whose 3rd-5th harmonics fall inside the heart band."""


def random_scenarios(
    n: int, seed: int, duration_s: float = 75.0, population: Literal["paper", "fast"] = "paper"
) -> list[Scenario]:
    """``n`` seeded random subjects drawn from :data:`RANDOM_RANGES` and a breathing-rate prior.

    The radar starts at the default arm pose (``Arm.start_position_m``, boresight +x); each scenario gets
    its own seed derived from ``seed`` so that subjects are independent and reproducible. Random body
    movements are on (0.5-2 per minute).

    Parameters
    ----------
    n
        Number of scenarios, >= 1.
    seed
        Seed of the draw.
    duration_s
        [s] length of each scenario.
    population
        Breathing-rate prior, a key of :data:`BREATHING_RATE_PRIORS`.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not duration_s > 0:
        raise ValueError(f"duration_s must be > 0, got {duration_s}")
    if population not in BREATHING_RATE_PRIORS:
        raise ValueError(f"population must be one of {sorted(BREATHING_RATE_PRIORS)}, got {population!r}")
    rng = np.random.default_rng([seed, 0x5CE7])
    variability_rng = np.random.default_rng([seed, 0xB7EA])
    kind, a, b, low, high = BREATHING_RATE_PRIORS[population]

    def draw(key: str) -> float:
        low, high = RANDOM_RANGES[key]
        return float(rng.uniform(low, high))

    def breathing_rate() -> float:
        value = rng.normal(a, b) if kind == "normal" else rng.uniform(a, b)
        return float(np.clip(value, low, high))

    def variability(key: str) -> float:
        low, high = BREATH_VARIABILITY_RANGES[key]
        return float(variability_rng.uniform(low, high))

    scenarios = []
    for index in range(n):
        subject: dict[str, Any] = {
            "chest_position_m": [
                draw("chest_position_m.x"),
                draw("chest_position_m.y"),
                draw("chest_position_m.z"),
            ],
            "yaw_deg": draw("yaw_deg"),
            "breathing": {
                "rate_bpm": breathing_rate(),
                **{
                    name: draw(f"breathing.{name}")
                    for name in (
                        "depth_mm",
                        "rate_variability",
                        "inhale_fraction",
                        "exhale_time_constant",
                        "rib_cage_lag_s",
                        "cranial_fraction",
                        "lateral_mm",
                    )
                },
            },
            "heart": {
                "rate_bpm": (heart_rate := draw("heart.rate_bpm")),
                "displacement_mm": draw("heart.displacement_mm"),
                # HRV falls as the heart rate rises [S: Sacha 2013, SDNN ~ RR]: the range holds at 70 bpm.
                "hrv_sdnn_ms": draw("heart.hrv_sdnn_ms") * 70.0 / heart_rate,
                "second_harmonic_db": draw("heart.second_harmonic_db"),
                "rsa_bpm": draw("heart.rsa_bpm"),
            },
            "sway_mm": draw("sway_mm"),
            "sway_yaw_deg": draw("sway_yaw_deg"),
            "random_movements_per_min": draw("random_movements_per_min"),
        }
        breathing: dict[str, float] = subject["breathing"]
        breathing["depth_variability"] = variability("breathing.depth_variability")
        breathing["inhale_fraction_sd"] = variability("inhale_fraction_cv") * breathing["inhale_fraction"]
        scenarios.append(
            Scenario(
                name=f"random-{seed}-{index}"
                if population == "paper"
                else f"random-{population}-{seed}-{index}",
                seed=int(rng.integers(0, 2**31)),
                duration_s=duration_s,
                subject=Subject.model_validate(subject),
            )
        )
    return scenarios


# --------------------------------------------------------------------------------------------------
# Radar presets

_PAPER_START_HZ = 57.5e9  # [P]
_PAPER_SLOPE_HZ_PER_S = 91.5e6 / 1e-6  # [P] 91.5 MHz/us
_PAPER_SAMPLE_RATE_HZ = 2e6  # [P]
_PAPER_CHIRP_S = 71.8e-6  # [P]
_PAPER_FRAME_S = 0.05  # [P]
_PRESET_SAMPLES = {"paper": 143, "band_consistent": 128}  # [V] fs*Tc = 143.6; 128 keeps the 6 GHz band


def radar_preset(name: str) -> RadarConfig:
    """The chirp configuration of a named preset.

    ``paper`` is dsp-and-sim.md 1.3's ``paper_exact``: the paper's slope, sample rate and chirp time with
    143 samples (the whole 71.8 us ramp, sweeping 6.54 GHz, to 64.04 GHz). ``band_consistent`` takes 128
    samples so the sampled sweep (5.86 GHz) stays inside the stated 57.5-63.5 GHz band. Both: 1 Tx, 3 Rx
    half a wavelength apart (at the sampled sweep's centre), real int16 ADC samples, 32 chirps per frame
    [A], 20 Hz frames [P], anti-alias cut-off 0.9 fs/2 and IF high-pass at 80 kHz [A].

    Raises
    ------
    ConfigError
        For an unknown preset name.
    """
    if name not in _PRESET_SAMPLES:
        raise ConfigError(f"unknown radar preset '{name}'; expected one of {sorted(_PRESET_SAMPLES)}")
    samples = _PRESET_SAMPLES[name]
    center_hz = _PAPER_START_HZ + 0.5 * _PAPER_SLOPE_HZ_PER_S * samples / _PAPER_SAMPLE_RATE_HZ
    return RadarConfig(
        header=Header(stamp_ns=0, frame_id="radar"),
        radar_id="radar0",
        model=f"sim-{name}",
        start_frequency_hz=_PAPER_START_HZ,
        slope_hz_per_s=_PAPER_SLOPE_HZ_PER_S,
        sample_rate_hz=_PAPER_SAMPLE_RATE_HZ,
        samples_per_chirp=samples,
        chirps_per_frame=32,
        chirp_repetition_s=_PAPER_CHIRP_S,
        frame_period_s=_PAPER_FRAME_S,
        adc_start_s=0.0,
        num_tx=1,
        num_rx=3,
        rx_spacing_m=0.5 * SPEED_OF_LIGHT_M_S / center_hz,
        adc_bits=16,
        complex_iq=False,
        sample_dtype="int16",
        aaf_cutoff_hz=0.9 * _PAPER_SAMPLE_RATE_HZ / 2.0,
        hpf_cutoff_hz=80e3,
    )


def radar_preset_names() -> list[str]:
    """Names accepted by :func:`radar_preset`."""
    return sorted(_PRESET_SAMPLES)
