"""The vitals signal chain as one deterministic state machine: radar frames in, window estimates out.

The output is a pure function of the messages' contents and stamps (``header.stamp_ns``). Context
messages (chest anchors, controller status) are looked up by stamp, and a window ending at ``T`` uses
only context stamped at or before ``T - context_guard_s``, so it does not matter whether an anchor
arrives just before or just after the frames it belongs with (as long as it arrives within the guard).
Window ends lie on a grid of ``hop_s`` in stamp time, so a live run and an offline replay of the same
recording emit the same windows, bit for bit. This module imports no transport.
"""

from __future__ import annotations

import bisect
import itertools
import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from activevital.common.messages import (
    SPEED_OF_LIGHT_M_S,
    ArmState,
    ChestAnchor,
    ControllerStatus,
    Header,
    RadarConfig,
    RadarFrame,
    RadarFrameFlags,
    SlowTimeIQ,
    VitalsEstimate,
    VitalsWaveform,
)

from . import algorithms
from .dsp.bins import ChestBinTracker, range_gate
from .dsp.egomotion import imu_toward_m, imu_wiener, los_displacement_m, slow_ego_motion_m
from .dsp.phase import mrc_weights
from .dsp.range import range_profile
from .dsp.spectrum import CentroidMode
from .quality import (
    FLAG_NAMES,
    HR_GATE_JUDGES_BODY_MOTION,
    HR_MAX_JUMP_BPM,
    FrameDefect,
    adc_rails,
    body_motion_samples,
    frame_defects,
    hr_quality_threshold,
)

__all__ = ["VitalsPipeline", "VitalsSettings"]

_NS = 1_000_000_000


class VitalsSettings(BaseModel):
    """Settings of the vitals chain; defaults from dsp-and-sim.md [A unless marked]."""

    model_config = ConfigDict(extra="forbid")

    algorithm: str = Field(default="activevital", description="[enum] one of algorithms.names()")
    window_s: float = Field(default=20.0, gt=0, description="[s] analysis window [P]")
    hop_s: float = Field(
        default=2.0, gt=0, description="[s] window update interval; window ends lie on this grid [P]"
    )
    context_guard_s: float = Field(
        default=0.5,
        ge=0,
        description="[s] context (anchors, status) counts for a window ending at T if stamped <= T - guard",
    )
    rx_combine: Literal["rx1", "mrc"] = Field(
        default="mrc", description="[enum] first receiver, or MRC of all"
    )
    chirps: Literal["mean", "first"] = Field(
        default="mean", description="[enum] average a frame's chirps or take the first"
    )
    centroid_mode: CentroidMode = Field(default="local", description="[enum] HR centroid mode (ours)")
    circle_fit: bool = Field(
        default=True, description="[-] remove static in-bin clutter by a circle fit before arg (ours)"
    )
    harmonic_aware: bool = Field(
        default=True, description="[-] a heart line on the 2nd/3rd respiration harmonic is invalid (ours)"
    )
    resp_band_hz: tuple[float, float] = Field(default=(0.1, 0.6), description="[Hz] respiration band")
    heart_band_hz: tuple[float, float] = Field(default=(0.8, 2.0), description="[Hz] cardiac band")
    hampel_half_window: int = Field(default=6, ge=1, description="[samples] Hampel r")
    hampel_threshold: float = Field(default=3.0, gt=0, description="[-] Hampel tau")
    nfft: int = Field(default=4096, ge=64, le=65536, description="[samples] slow-time FFT length")
    gaussian_sigma_hz: float = Field(default=0.02, ge=0, description="[Hz] spectral Gaussian smoothing")
    gate_near_m: float = Field(default=0.15, ge=0, description="[m] chest gate in front of the camera depth")
    gate_far_m: float = Field(default=0.25, ge=0, description="[m] chest gate behind the camera depth")
    min_range_m: float = Field(
        default=0.15, ge=0, description="[m] gate start without a camera depth (skips leakage)"
    )
    max_range_m: float | None = Field(
        default=None, gt=0, description="[m] gate end without a camera depth (None: last bin)"
    )
    anchor_max_age_s: float = Field(
        default=5.0, gt=0, description="[s] an anchor older than this is not used"
    )
    bin_check_s: float = Field(default=1.0, gt=0, description="[s] chest-bin re-scoring interval")
    bin_score_s: float = Field(default=2.0, gt=0, description="[s] frames scored at each check")
    bin_switch_ratio: float = Field(
        default=2.0, ge=1, description="[-] score ratio a far bin needs to take over"
    )
    bin_switch_checks: int = Field(
        default=3, ge=1, description="[-] consecutive checks a far bin needs to take over"
    )
    neighbour_bins: int = Field(
        default=2, ge=0, le=8, description="[bins] K of the j* +- K bins given to multi-bin methods"
    )
    hr_min_quality_db: float | None = Field(
        default=None,
        description="[dB] HR quality needed for hr_valid; None: the algorithm's own threshold for "
        "its mount and the window's rate band (quality.HR_QUALITY_THRESHOLDS fixed, "
        "HR_QUALITY_THRESHOLDS_ON_ARM with arm states); a number: that gate at every rate",
    )
    br_min_quality_db: float = Field(
        default=6.0, description="[dB] respiration peak-to-floor needed for br_valid"
    )
    hr_max_jump_bpm: float | None = Field(
        default=None,
        ge=0,
        description="[bpm] a valid HR further than this from the stream's last valid HR (within "
        "hr_jump_memory_s) is held invalid, flag hr_jump; 0 disables; None: the algorithm's own "
        "(quality.HR_MAX_JUMP_BPM, ours only) [A, V]",
    )
    hr_jump_memory_s: float = Field(
        default=10.0,
        ge=0,
        description="[s] how long the last valid HR constrains the next windows' HR [A, V]",
    )
    motion_burst_ratio: float = Field(
        default=4.0,
        gt=1,
        description="[-] block RMS of the phase derivative over its median that means body motion",
    )
    invalidate_on_motion: bool = Field(
        default=True,
        description="[-] body or arm motion makes the window invalid (for the HR of body motion, see "
        "body_motion_refuses_hr)",
    )
    body_motion_refuses_hr: bool | None = Field(
        default=None,
        description="[-] with invalidate_on_motion, body motion refuses the window's HR too (it always "
        "refuses the BR; arm motion both); False leaves the HR to its quality gate; None: the "
        "algorithm's own (quality.HR_GATE_JUDGES_BODY_MOTION: ours leaves it to the gate) [A, V]",
    )
    ego_motion: bool = Field(
        default=True,
        description="[-] hand the arm's own slow motion along the line of sight (arm/state) to the chains "
        "that take it out of their breathing (dsp/egomotion.py; ours; no baseline's source does)",
    )
    ego_motion_cutoff_hz: float = Field(
        default=0.6,
        gt=0,
        lt=5.0,
        description="[Hz] only the arm's motion below this is removed (the heart band is left as seen); "
        "windows of a radar framing slower than twice this are left uncorrected and counted (ego_skipped) [A]",
    )
    ego_motion_max_gap_s: float = Field(
        default=0.5, gt=0, description="[s] arm poses further apart leave the window uncompensated [A]"
    )
    mount_imu: bool = Field(
        default=True,
        description="[-] hand the mount's path rebuilt from the frames' IMU increments to the chains that take "
        "it out of their heart branch (dsp/egomotion.py imu_toward_m; ours); a window with a frame lacking "
        "them is left uncorrected and counted (imu_skipped)",
    )
    mount_imu_oversubtraction: float = Field(
        default=2.0,
        ge=1.0,
        le=10.0,
        description="[-] the IMU's weights are 1 - this x noise / measured power per frequency "
        "(dsp/egomotion.py imu_wiener; 2 chosen on development seeds 1000 and 1100) [A, V]",
    )
    mount_imu_cutoff_hz: float = Field(
        default=0.4,
        gt=0,
        lt=5.0,
        description="[Hz] the IMU's path is high-passed above this (its double integral drifts below) [A]",
    )
    max_period_error: float = Field(
        default=0.25,
        gt=0,
        lt=0.5,
        description="[frame periods] a frame stamped further than this off the period grid marks its window frame_rate [A]",
    )
    max_filled_fraction: float = Field(
        default=0.05,
        ge=0,
        le=1,
        description="[-] share of interpolated (lost) frames above which a window is invalid (frame_rate) [A]",
    )
    max_gap_periods: float = Field(
        default=3.0, ge=1.5, description="[frame periods] larger stamp gaps are time jumps"
    )
    min_flush_s: float = Field(
        default=10.0, gt=0, description="[s] frames flush() needs for a whole-record window"
    )

    @field_validator("algorithm")
    @classmethod
    def _known_algorithm(cls, value: str) -> str:
        if value not in algorithms.names():
            raise ValueError(f"unknown algorithm {value!r}; choose one of {', '.join(algorithms.names())}")
        return value

    @model_validator(mode="after")
    def _consistent(self) -> VitalsSettings:
        for name in ("resp_band_hz", "heart_band_hz"):
            low, high = getattr(self, name)
            if not 0 < low < high:
                raise ValueError(f"{name} must satisfy 0 < low < high, got {(low, high)}")
        if self.hop_s > self.window_s:
            raise ValueError(f"hop_s ({self.hop_s}) must not exceed window_s ({self.window_s})")
        return self

    def chain_params(self) -> algorithms.ChainParams:
        """The algorithm parameters these settings imply."""
        return algorithms.ChainParams(
            resp_band_hz=self.resp_band_hz,
            heart_band_hz=self.heart_band_hz,
            hampel_half_window=self.hampel_half_window,
            hampel_threshold=self.hampel_threshold,
            nfft=self.nfft,
            gaussian_sigma_hz=self.gaussian_sigma_hz,
            centroid_mode=self.centroid_mode,
            circle_fit=self.circle_fit,
            harmonic_aware=self.harmonic_aware,
        )


class _FrameRing:
    """Contiguous buffer of the last frames' range profiles, stamps and defects (amortised O(1) append)."""

    def __init__(self, capacity: int, num_rx: int, num_bins: int) -> None:
        self.capacity = capacity
        self.profiles = np.zeros((2 * capacity, num_rx, num_bins), dtype=np.complex128)
        self.stamps = np.zeros(2 * capacity, dtype=np.int64)
        self.defects = np.zeros(2 * capacity, dtype=np.int64)
        self.filled = np.zeros(2 * capacity, dtype=bool)
        # the frame's IMU along the boresight: delta_v [m/s], delta_p [m], interval [s], noise [ug/rtHz]; NaN: none
        self.imu = np.full((2 * capacity, 4), np.nan)
        self.start = 0
        self.stop = 0

    def __len__(self) -> int:
        return self.stop - self.start

    def clear(self) -> None:
        self.start = self.stop = 0

    def append(
        self,
        profile: np.ndarray,
        stamp_ns: int,
        defects: int,
        filled: bool,
        imu: tuple[float, float, float, float] | None = None,
    ) -> None:
        if self.stop == self.profiles.shape[0]:
            keep = min(len(self), self.capacity - 1)
            lo = self.stop - keep
            for array in (self.profiles, self.stamps, self.defects, self.filled, self.imu):
                array[:keep] = array[lo : self.stop]
            self.start, self.stop = 0, keep
        self.profiles[self.stop] = profile
        self.stamps[self.stop] = stamp_ns
        self.defects[self.stop] = defects
        self.filled[self.stop] = filled
        self.imu[self.stop] = np.nan if imu is None else imu
        self.stop += 1
        if len(self) > self.capacity:
            self.start = self.stop - self.capacity

    def span(self, begin_ns: int, end_ns: int) -> slice:
        """Slice of the frames stamped in ``[begin_ns, end_ns)``."""
        stamps = self.stamps[self.start : self.stop]
        lo = int(np.searchsorted(stamps, begin_ns, side="left"))
        hi = int(np.searchsorted(stamps, end_ns, side="left"))
        return slice(self.start + lo, self.start + hi)

    @property
    def last_profile(self) -> np.ndarray:
        return self.profiles[self.stop - 1]


class VitalsPipeline:
    """Radar frames in, one :class:`VitalsEstimate` and :class:`VitalsWaveform` per completed window out.

    Slow-time I/Q (:meth:`push_slowtime`, from radars that deliver the chest signal itself) enters the
    same chain after the range FFT and the chest bin: each sample is a frame of one receiver and one
    bin, so windows, gaps, time jumps, quality gates and every algorithm are the frames' own.

    Windows hold the frames stamped in ``[T - window_s, T)`` for window ends ``T`` on the grid
    ``k * hop_s``; the first is emitted once a full window has accumulated, then one every ``hop_s``.
    A time jump (a stamp that goes backwards, repeats, or skips more than ``max_gap_periods`` frame
    periods) resets the window and flags the next estimate ``time_jump``; a shorter gap is filled by
    interpolating the complex range profiles and flags the window ``gap``. A valid HR that jumps more
    than ``hr_max_jump_bpm`` from the last valid HR of the last ``hr_jump_memory_s`` is held invalid
    and flagged ``hr_jump`` (:meth:`_hr_jumps`).

    Attributes
    ----------
    counters : dict of str to int
        frames, windows, gaps (filled), gap_frames, time_jumps, off_rate_frames (stamped off the period grid), config_mismatch, no_config, bad_shape,
        defective_frames, anchors, statuses, late_context, bin_switches.
    """

    def __init__(
        self, settings: VitalsSettings | None = None, algorithm: algorithms.Algorithm | None = None
    ) -> None:
        self.settings = settings if settings is not None else VitalsSettings()
        # ``algorithm`` replaces the one ``settings.algorithm`` names (a variant of a chain for a
        # diagnosis); its gates stay those of ``settings.algorithm``.
        self.algorithm = (
            algorithm
            if algorithm is not None
            else algorithms.get(self.settings.algorithm, self.settings.chain_params())
        )
        self.counters: dict[str, int] = dict.fromkeys(
            (
                "frames",
                "windows",
                "gaps",
                "gap_frames",
                "time_jumps",
                "off_rate_frames",
                "config_mismatch",
                "no_config",
                "bad_shape",
                "defective_frames",
                "anchors",
                "statuses",
                "late_context",
                "bin_switches",
                "slowtime_blocks",
                "arm_states",
                "ego_windows",
                "ego_skipped",
                "imu_windows",
                "imu_skipped",
                "imu_below_noise",
            ),
            0,
        )
        self.config: RadarConfig | None = None
        self._config_id: str | None = None
        self._radar_id = "radar0"
        # (radar_id, sample rate, carrier) of the slow-time source in force; None for FMCW frames
        self._slowtime: tuple[str, float, float] | None = None
        self._slowtime_bin = 0
        self._slowtime_range_m = 0.0
        self._anchors: list[tuple[int, float]] = []
        self._statuses: list[tuple[int, bool]] = []
        # (stamp, x, y, z, yaw, pitch) of the arm's reported poses, for the ego-motion correction
        self._arm_poses: list[tuple[int, float, float, float, float, float]] = []
        # stamps of every arm state, whatever the chain: a radar on an arm takes the arm's HR gate
        self._arm_stamps: list[tuple[int]] = []
        self._ego = self.settings.ego_motion and bool(getattr(self.algorithm, "uses_ego_motion", False))
        self._imu = self.settings.mount_imu and bool(getattr(self.algorithm, "uses_mount_imu", False))
        self._tracker = ChestBinTracker(
            switch_ratio=self.settings.bin_switch_ratio, switch_checks=self.settings.bin_switch_checks
        )
        self._ring: _FrameRing | None = None
        self._last_stamp: int | None = None
        self._first_stamp: int | None = None
        self._gap_run = 0
        self._seq = 0
        self._reset_state(time_jump=False)

    # ---------------------------------------------------------------------------------------- inputs

    def set_config(self, config: RadarConfig) -> None:
        """Use ``config`` for the frames that follow; a different ``config_id`` resets the window."""
        config_id = config.config_id()
        if config_id == self._config_id:
            return
        self.config = config
        self._config_id = config_id
        self._slowtime = None
        self._radar_id = config.radar_id
        self._range_bin_m = config.range_bin_m
        samples = config.samples_per_chirp
        self._num_bins = samples if config.complex_iq else samples // 2 + 1
        self._adc_shape = (
            config.num_rx * config.num_tx,
            config.chirps_per_frame,
            samples * (2 if config.complex_iq else 1),
        )
        self._rails = adc_rails(config.sample_dtype, config.adc_bits)
        self._configure(config.frame_period_s, config.wavelength_m, self._adc_shape[0], self._num_bins)

    def _configure(self, period_s: float, wavelength_m: float, num_rx: int, num_bins: int) -> None:
        """Timing, wavelength and a fresh ring of ``num_rx`` x ``num_bins`` profiles; resets the window."""
        s = self.settings
        self._period_ns = round(period_s * _NS)
        self._fs = 1.0 / period_s
        self._wavelength = wavelength_m
        self._window_ns = round(s.window_s * _NS)
        self._hop_ns = round(s.hop_s * _NS)
        self._check_ns = round(s.bin_check_s * _NS)
        self._score_ns = round(s.bin_score_s * _NS)
        self._guard_ns = round(s.context_guard_s * _NS)
        capacity = math.ceil(s.window_s / period_s) + 4
        self._ring = _FrameRing(capacity, num_rx, num_bins)
        self._reset_state(time_jump=False)

    def push_anchor(self, anchor: ChestAnchor) -> None:
        """Record a chest anchor; its ``depth_m`` gates the chest bin of later windows."""
        self.counters["anchors"] += 1
        if not anchor.valid or anchor.depth_m is None:
            return
        stamp = anchor.header.stamp_ns
        self._note_late(stamp)
        bisect.insort(self._anchors, (stamp, float(anchor.depth_m)))
        self._prune(self._anchors)

    def push_controller_status(self, status: ControllerStatus) -> None:
        """Record a controller status; ``arm_moving`` marks the windows it falls in (``arm_motion``)."""
        self.counters["statuses"] += 1
        stamp = status.header.stamp_ns
        self._note_late(stamp)
        bisect.insort(self._statuses, (stamp, bool(status.arm_moving)))
        self._prune(self._statuses)

    def push_arm_state(self, state: ArmState) -> None:
        """Record the arm's reported radar pose: with ``ego_motion`` on, a chain that uses it (ours) gets
        each window's slow arm motion along the line of sight (:mod:`.dsp.egomotion`)."""
        self.counters["arm_states"] += 1
        stamp = state.header.stamp_ns
        self._note_late(stamp)
        bisect.insort(self._arm_stamps, (stamp,))
        self._prune(self._arm_stamps)
        if not self._ego:
            return
        x, y, z = state.position_m
        bisect.insort(self._arm_poses, (stamp, x, y, z, state.yaw_rad, state.pitch_rad))
        self._prune(self._arm_poses)

    def push_context(self, message: ChestAnchor | ControllerStatus | ArmState) -> None:
        """Hand a context message to :meth:`push_anchor`, :meth:`push_controller_status` or
        :meth:`push_arm_state`, by its type."""
        if isinstance(message, ChestAnchor):
            self.push_anchor(message)
        elif isinstance(message, ControllerStatus):
            self.push_controller_status(message)
        elif isinstance(message, ArmState):
            self.push_arm_state(message)
        else:
            raise TypeError(f"not a context message: {type(message).__name__}")

    def push_frame(self, frame: RadarFrame) -> list[tuple[VitalsEstimate, VitalsWaveform]]:
        """Add one frame; returns the windows it completes (normally 0 or 1).

        A frame whose ``config_id`` is not the current configuration's, or whose shape does not match
        it, is counted and ignored.
        """
        if self.config is None or self._ring is None:
            self.counters["no_config"] += 1
            return []
        if frame.config_id != self._config_id:
            self.counters["config_mismatch"] += 1
            return []
        adc = frame.adc
        if adc.shape != self._adc_shape:
            self.counters["bad_shape"] += 1
            return []
        self.counters["frames"] += 1
        stamp = frame.header.stamp_ns
        profile = range_profile(adc, complex_iq=self.config.complex_iq, chirps=self.settings.chirps)
        defects = int(
            frame_defects(
                adc,
                self._rails,
                incomplete=bool(frame.flags & RadarFrameFlags.INCOMPLETE) or frame.missing_bytes > 0,
                saturated=bool(frame.flags & RadarFrameFlags.SATURATED),
            )
        )
        if defects:
            self.counters["defective_frames"] += 1
        imu = None
        if self._imu and frame.imu is not None and frame.imu.interval_ns > 0:
            i = frame.imu
            imu = (i.delta_v_m_s[0], i.delta_p_m[0], i.interval_ns / _NS, i.accel_noise_ug_rthz)
        return self._push_profile(profile, stamp, defects, imu)

    def push_slowtime(self, block: SlowTimeIQ) -> list[tuple[VitalsEstimate, VitalsWaveform]]:
        """Add a block of slow-time I/Q samples; returns the windows they complete.

        The first block (and any block whose radar, sample rate or carrier differs from the last one's)
        configures the chain for slow time and resets the window; FMCW frames that follow are counted
        ``no_config`` until :meth:`set_config` is called again. The chest bin is the block's own
        signal; ``range_bin`` and ``range_m`` of the estimates are the block's, 0 when it has none.
        """
        source = (block.radar_id, float(block.sample_rate_hz), float(block.carrier_frequency_hz))
        if source != self._slowtime:
            self.config = None
            self._config_id = None
            self._slowtime = source
            self._radar_id = block.radar_id
            self._range_bin_m = 1.0  # one bin: its index is never turned into a range
            self._num_bins = 1
            wavelength = SPEED_OF_LIGHT_M_S / block.carrier_frequency_hz
            self._configure(1.0 / block.sample_rate_hz, wavelength, 1, 1)
        self._slowtime_bin = block.range_bin or 0
        self._slowtime_range_m = block.range_m or 0.0
        self.counters["slowtime_blocks"] += 1
        period_ns = _NS / block.sample_rate_hz
        stamp0 = block.header.stamp_ns
        samples = block.iq.astype(np.complex128)
        results: list[tuple[VitalsEstimate, VitalsWaveform]] = []
        for k in range(samples.size):
            self.counters["frames"] += 1
            results += self._push_profile(samples[k : k + 1].reshape(1, 1), stamp0 + round(k * period_ns), 0)
        return results

    def _push_profile(
        self,
        profile: np.ndarray,
        stamp: int,
        defects: int,
        imu: tuple[float, float, float, float] | None = None,
    ) -> list[tuple[VitalsEstimate, VitalsWaveform]]:
        """Add one frame's range profile (rx, bins) at ``stamp``: gaps, time jumps, windows."""
        results: list[tuple[VitalsEstimate, VitalsWaveform]] = []
        ring = self._ring
        assert ring is not None, "configured before the first frame"
        if self._last_stamp is not None:
            step = stamp - self._last_stamp
            if step <= 0 or step > self.settings.max_gap_periods * self._period_ns:
                self._reset_state(time_jump=True)
                self.counters["time_jumps"] += 1
            elif step > 1.5 * self._period_ns:
                missing = round(step / self._period_ns) - 1
                self.counters["gaps"] += 1
                self.counters["gap_frames"] += missing
                previous = ring.last_profile.copy()
                for k in range(1, missing + 1):
                    fraction = k / (missing + 1)
                    fill_stamp = self._last_stamp + round(fraction * step)
                    results += self._advance(fill_stamp)
                    ring.append(previous + fraction * (profile - previous), fill_stamp, 0, True)
            if self._last_stamp is not None:  # not reset: the step must be a whole number of periods
                periods = step / self._period_ns
                # lost frames come alone or in bursts; a gap after every frame is a slower source
                self._gap_run = self._gap_run + 1 if round(periods) >= 2 else 0
                if (
                    round(periods) < 1
                    or abs(periods - round(periods)) > self.settings.max_period_error
                    or self._gap_run >= 3
                ):
                    # a changed frame rate: the algorithms would read the slow time at the wrong rate
                    defects |= int(FrameDefect.FRAME_RATE)
                    self.counters["off_rate_frames"] += 1
        if self._first_stamp is None:
            self._first_stamp = stamp
            self._next_check = _grid_at_or_after(stamp + 1, self._check_ns)
            tolerance = self._period_ns // 2
            self._next_end = _grid_at_or_after(stamp + self._window_ns - tolerance, self._hop_ns)
        results += self._advance(stamp)
        if imu is not None and (
            self._last_stamp is None or abs(imu[2] * _NS - (stamp - self._last_stamp)) > 0.1 * self._period_ns
        ):
            imu = None  # increments over another interval than the one since the last frame (a lost frame)
        ring.append(profile, stamp, defects, False, imu)
        self._last_stamp = stamp
        return results

    def flush(self) -> list[tuple[VitalsEstimate, VitalsWaveform]]:
        """One window over the buffered frames when the record was shorter than ``window_s``.

        Returns it (ending one frame period after the last frame) only when no window has been emitted
        since the last reset and at least ``min_flush_s`` of frames are buffered; otherwise nothing, so
        a long recording gives exactly the grid windows whether or not ``flush`` is called.
        """
        ring = self._ring
        if ring is None or self._last_stamp is None or self._windows_since_reset or self._first_stamp is None:
            return []
        end = self._last_stamp + self._period_ns
        if end - self._first_stamp < round(self.settings.min_flush_s * _NS):
            return []
        self._run_checks_until(end)
        result = self._window(max(self._first_stamp, end - self._window_ns), end)
        return [] if result is None else [result]

    # ------------------------------------------------------------------------------------- internals

    def _reset_state(self, *, time_jump: bool) -> None:
        if self._ring is not None:
            self._ring.clear()
        self._tracker.reset()
        reset = getattr(self.algorithm, "reset", None)
        if reset is not None:
            reset()  # an algorithm's memory of earlier windows (TI's filters, our heart track)
        self._last_stamp = None
        self._first_stamp = None
        self._next_check = 0
        self._next_end = 0
        self._last_end: int | None = None
        self._gap_run = 0
        self._windows_since_reset = 0
        self._pending_flags: list[str] = ["time_jump"] if time_jump else []
        self._last_hr: tuple[int, int, float] | None = None

    def _hr_jumps(self, end_ns: int, chest_bin: int, hr_bpm: float) -> bool:
        """Whether ``hr_bpm`` jumps more than ``hr_max_jump_bpm`` from the last valid HR [A, V].

        Consecutive windows overlap by ``window_s - hop_s`` (18 of 20 s), so the window-averaged heart
        rate of one person cannot move by tens of bpm in a few hops; such a jump is a wrong line
        (typically the half or double of the heart rate), and the window is held invalid rather than
        trusted on its peak-to-floor alone. The prior is the last *valid* HR of the same chest bin
        within ``hr_jump_memory_s`` before ``end_ns``; held windows never become the prior, so a wrong
        prior constrains at most ``hr_jump_memory_s`` of windows, and a reset (time jump, new config)
        or a chest-bin switch forgets it. It depends only on earlier windows of this pipeline, so
        replaying the same frames gives the same windows. On the bench's seed 0 (8 subjects x 60 s)
        it holds exactly the one valid wrong line of each of two paradigms: active 53.7 bpm (half of
        the reference 107.3, 4 s after a valid 105.1 bpm), static 51.6 bpm (reference 82.9, after
        83.8); on seeds 7 and 11 (6 subjects x 3 paradigms x 60 s) and the heart-free seed 13 it
        holds none, for any ``hr_max_jump_bpm`` from 8 to 25 [V].
        """
        s = self.settings
        last = self._last_hr
        limit = s.hr_max_jump_bpm
        if limit is None:
            limit = HR_MAX_JUMP_BPM.get(s.algorithm, 0.0)
        if limit <= 0 or last is None:
            return False
        last_end, last_bin, last_bpm = last
        recent = end_ns - last_end <= round(s.hr_jump_memory_s * _NS)
        return recent and last_bin == chest_bin and abs(hr_bpm - last_bpm) > limit

    def _note_late(self, stamp: int) -> None:
        # context at or before an already emitted window's cut-off arrived too late to be used there
        if self._last_end is not None and stamp <= self._last_end - self._guard_ns:
            self.counters["late_context"] += 1

    def _prune(self, history: list) -> None:
        # keep what a window still open could need: the window, the anchor age and the guard
        if self._last_stamp is None or len(history) < 64:
            return
        horizon = (
            self._last_stamp - self._window_ns - round(self.settings.anchor_max_age_s * _NS) - self._guard_ns
        )
        cut = bisect.bisect_left(history, (horizon, False))
        if cut > 1:
            del history[: cut - 1]

    def _advance(self, stamp: int) -> list[tuple[VitalsEstimate, VitalsWaveform]]:
        """Run the bin checks and complete the windows that end at or before ``stamp``."""
        results = []
        while self._next_end <= stamp:
            self._run_checks_until(self._next_end)
            result = self._window(self._next_end - self._window_ns, self._next_end)
            if result is not None:
                results.append(result)
            self._next_end += self._hop_ns
        self._run_checks_until(stamp)
        return results

    def _run_checks_until(self, stamp: int) -> None:
        ring = self._ring
        assert ring is not None, "set_config() comes before frames"
        while self._next_check <= stamp:
            check = self._next_check
            span = ring.span(check - self._score_ns, check)
            if span.stop > span.start:
                profiles = ring.profiles[span]
                receivers = profiles[:, :1] if self.settings.rx_combine == "rx1" else profiles
                scores = np.abs(receivers).mean(axis=0).sum(axis=0)
                gate = (
                    (0, 0)  # slow time is the chest bin already
                    if self._slowtime is not None
                    else range_gate(
                        self._range_bin_m,
                        self._num_bins,
                        depth_m=self._anchor_depth(check),
                        near_m=self.settings.gate_near_m,
                        far_m=self.settings.gate_far_m,
                        min_range_m=self.settings.min_range_m,
                        max_range_m=self.settings.max_range_m,
                    )
                )
                before = self._tracker.switches
                self._tracker.update(scores, gate)
                self.counters["bin_switches"] += self._tracker.switches - before
            self._next_check += self._check_ns

    def _anchor_depth(self, at_ns: int) -> float | None:
        cutoff = at_ns - self._guard_ns
        index = bisect.bisect_right(self._anchors, (cutoff, math.inf)) - 1
        if index < 0:
            return None
        stamp, depth = self._anchors[index]
        if cutoff - stamp > round(self.settings.anchor_max_age_s * _NS):
            return None
        return depth

    def _last_arm_move(self, begin_ns: int, end_ns: int) -> int | None:
        """Index in ``_statuses`` of the window's last ``arm_moving`` status; None: the arm kept still."""
        lo = bisect.bisect_left(self._statuses, (begin_ns, False))
        hi = bisect.bisect_right(self._statuses, (end_ns - self._guard_ns, True))
        return next((i for i in reversed(range(lo, hi)) if self._statuses[i][1]), None)

    def _motion_end(self, stamps: np.ndarray, moving: np.ndarray, last_move: int | None) -> int | None:
        """[ns] when the window's last body or arm motion ended: the stamp after the last phase step
        of a body-motion burst (``moving``, one per step between frames), and the first status after the
        arm's last ``arm_moving`` one (``last_move``; the window's last frame while it still moves);
        None: no motion."""
        ends: list[int] = []
        if moving.any():
            ends.append(int(stamps[int(np.flatnonzero(moving)[-1]) + 1]))
        if last_move is not None:
            after = self._statuses[last_move + 1][0] if last_move + 1 < len(self._statuses) else stamps[-1]
            ends.append(min(int(after), int(stamps[-1])))
        return max(ends) if ends else None

    def _on_arm(self, begin_ns: int, end_ns: int) -> bool:
        """True when the radar is on an arm: an arm state came within the window or the one before it
        (up to the context guard, as every context). A fixed mount publishes none."""
        hi = bisect.bisect_right(self._arm_stamps, (end_ns - self._guard_ns,))
        lo = bisect.bisect_left(self._arm_stamps, (begin_ns - self._window_ns,))
        return hi > lo

    def _ego_motion(self, stamps: np.ndarray, end_ns: int) -> np.ndarray | None:
        """[m] The arm's slow motion toward the chest over ``stamps`` (None: off, or no poses to tell).

        Poses count up to ``end_ns - context_guard_s`` like every other context, so a replay gives the
        same window; the last pose is held after that."""
        if not self._ego or not self._arm_poses:
            return None
        s = self.settings
        if s.ego_motion_cutoff_hz >= self._fs / 2.0:
            self.counters["ego_skipped"] += 1
            return None
        hi = bisect.bisect_right(self._arm_poses, (end_ns - self._guard_ns, math.inf))
        lo = bisect.bisect_left(self._arm_poses, (int(stamps[0]) - round(s.ego_motion_max_gap_s * _NS),))
        if hi - lo < 2:
            return None
        poses = np.asarray(self._arm_poses[lo:hi], dtype=np.float64)
        arm_stamps = np.asarray([p[0] for p in self._arm_poses[lo:hi]], dtype=np.int64)
        displacement = los_displacement_m(
            stamps,
            arm_stamps,
            poses[:, 1:4],
            poses[:, 4],
            poses[:, 5],
            max_gap_s=s.ego_motion_max_gap_s,
            max_hold_s=s.ego_motion_max_gap_s + s.context_guard_s,  # the guard's tail is held
        )
        if displacement is None:
            return None
        return slow_ego_motion_m(displacement, self._fs, s.ego_motion_cutoff_hz)

    def _mount_motion(self, imu: np.ndarray) -> np.ndarray | None:
        """[m] The mount's path toward the chest over the window's frames, from their IMU increments
        (the first frame's increment is from before the window and not needed), each frequency weighted
        by how far the motion stands above the accelerometer's noise (:func:`imu_wiener`; a mean weight
        under 0.05 over 0.5-5 Hz counts as ``imu_below_noise``); None without them."""
        if not self._imu or np.isnan(imu[:, 0]).all():
            return None
        if np.isnan(imu[1:]).any():
            self.counters["imu_skipped"] += 1
            return None
        self.counters["imu_windows"] += 1
        s = self.settings
        path = imu_toward_m(imu[:, 0], imu[:, 1], imu[:, 2], self._fs, s.mount_imu_cutoff_hz)
        noise = float(np.max(imu[1:, 3]))
        kept, gain = imu_wiener(
            path, imu[:, 0], imu[:, 2], self._fs, noise, oversubtraction=s.mount_imu_oversubtraction
        )
        if gain < 0.05:
            self.counters["imu_below_noise"] += 1
        return kept

    def _window(self, begin_ns: int, end_ns: int) -> tuple[VitalsEstimate, VitalsWaveform] | None:
        ring = self._ring
        assert ring is not None, "set_config() comes before frames"
        span = ring.span(begin_ns, end_ns)
        count = span.stop - span.start
        chest_bin = self._tracker.bin
        if count < 16 or chest_bin is None:
            return None
        s = self.settings
        profiles = ring.profiles[span]
        stamps = ring.stamps[span]
        flags = list(self._pending_flags)
        self._pending_flags = []
        defects = FrameDefect(int(np.bitwise_or.reduce(ring.defects[span])))
        flags += [name for bit, name in FLAG_NAMES.items() if defects & bit]
        if ring.filled[span].any():
            flags.append("gap")
            if ring.filled[span].mean() > self.settings.max_filled_fraction and "frame_rate" not in flags:
                flags.append("frame_rate")  # e.g. a source at half the configured rate: half is invented

        receivers = profiles[:, :1, :] if s.rx_combine == "rx1" else profiles
        chest_rx = receivers[:, :, chest_bin].T
        weights = mrc_weights(chest_rx) if receivers.shape[1] > 1 else np.ones(1, dtype=np.complex128)
        chest = weights.conj() @ chest_rx
        lo = max(chest_bin - s.neighbour_bins, 0)
        hi = min(chest_bin + s.neighbour_bins, self._num_bins - 1)
        neighbours = np.einsum("r,mrb->bm", weights.conj(), receivers[:, :, lo : hi + 1])

        fs = self._fs
        ego = self._ego_motion(stamps, end_ns)
        extra = {} if ego is None else {"ego_toward_m": ego}
        if ego is not None:
            self.counters["ego_windows"] += 1
        mount = self._mount_motion(ring.imu[span])
        if mount is not None:
            extra["mount_toward_m"] = mount
        phase = np.unwrap(np.angle(chest))
        moving = (
            body_motion_samples(np.diff(phase), fs, burst_ratio=s.motion_burst_ratio)
            if np.abs(chest).max() > 0
            else np.zeros(max(count - 1, 0), dtype=bool)
        )
        body = bool(moving.any())
        last_move = self._last_arm_move(begin_ns, end_ns)
        arm = last_move is not None
        motion_end = self._motion_end(stamps, moving, last_move)
        if body:
            flags.append("motion")
        if arm:
            flags.append("arm_motion")

        result = None
        if np.abs(chest).max() > 0:
            result = self.algorithm.estimate(
                phase,
                fs,
                self._wavelength,
                bin_signal=chest,
                neighbour_signals=neighbours,
                stamps_ns=stamps,
                **extra,
            )
            flags += [flag for flag in result.flags if flag not in flags]
        # Body motion (the chest's own bursts, `body_motion_samples`) refuses the BR: a 5 mm step of the
        # body reads as half a breath. The HR of the algorithms in HR_GATE_JUDGES_BODY_MOTION it leaves
        # to their HR quality gate (see there). Arm motion refuses both.
        usable = not defects and "frame_rate" not in flags
        arm_refuses = arm and s.invalidate_on_motion
        body_refuses = (body or "motion" in flags) and s.invalidate_on_motion
        refuses_hr = s.body_motion_refuses_hr
        if refuses_hr is None:
            refuses_hr = s.algorithm not in HR_GATE_JUDGES_BODY_MOTION
        trusted_hr = usable and not arm_refuses and not (body_refuses and refuses_hr)
        trusted = usable and not arm_refuses and not body_refuses
        hr = br = hr_quality = br_quality = None
        peak_ns: list[int] = []
        breath_mm = heart_mm = np.zeros(count, dtype=np.float32)
        if result is not None:
            hr, br = result.hr_bpm, result.br_bpm
            hr_quality, br_quality = result.hr_quality_db, result.br_quality_db
            relative = stamps - stamps[0]
            samples = np.arange(count, dtype=np.float64)
            peak_ns = [
                int(stamps[0] + round(v))
                for v in np.interp(result.breath_peak_times_s * fs, samples, relative)
            ]
            breath_mm = result.breath_mm.astype(np.float32)
            heart_mm = result.heart_mm.astype(np.float32)
        hr_gate = s.hr_min_quality_db
        if hr_gate is None and hr is not None:
            hr_gate = hr_quality_threshold(
                s.algorithm, "arm" if self._on_arm(begin_ns, end_ns) else "fixed", hr_bpm=hr
            )
        hr_ok = hr is not None and hr_quality is not None and hr_gate is not None and hr_quality >= hr_gate
        br_ok = br is not None and br_quality is not None and br_quality >= s.br_min_quality_db
        if result is not None and (not hr_ok or not br_ok):
            flags.append("low_quality")
        hr_valid = trusted_hr and hr_ok and hr is not None
        if hr_valid and hr is not None and self._hr_jumps(end_ns, chest_bin, hr):
            hr_valid = False
            flags.append("hr_jump")
        if hr_valid and hr is not None:
            self._last_hr = (end_ns, int(chest_bin), float(hr))
        br_valid = trusted and br_ok
        intervals = [float(b - a) / _NS for a, b in itertools.pairwise(peak_ns)]
        range_bin, range_m = int(chest_bin), float(chest_bin * self._range_bin_m)
        if self._slowtime is not None:  # the source's own chest bin and range
            range_bin, range_m = self._slowtime_bin, self._slowtime_range_m

        self._seq += 1
        self._windows_since_reset += 1
        self._last_end = end_ns
        self.counters["windows"] += 1
        header = Header(stamp_ns=end_ns, frame_id="radar", seq=self._seq)
        estimate = VitalsEstimate(
            header=header,
            algorithm=self.algorithm.name,
            radar_id=self._radar_id,
            window_start_ns=int(stamps[0]),
            window_end_ns=int(stamps[-1]),
            hr_bpm=hr if hr_valid else None,
            br_bpm=br if br_valid else None,
            hr_ungated_bpm=_finite_or_none(hr),
            br_ungated_bpm=_finite_or_none(br),
            breath_peak_times_ns=peak_ns,
            breath_intervals_s=intervals,
            range_bin=range_bin,
            range_m=range_m,
            hr_quality_db=_finite_or_none(hr_quality),
            br_quality_db=_finite_or_none(br_quality),
            hr_valid=hr_valid,
            br_valid=br_valid,
            motion=body or arm or "motion" in flags,
            motion_end_ns=(motion_end if body or arm else (int(stamps[-1]) if "motion" in flags else None)),
            flags=flags,
            frames=count,
        )
        waveform = VitalsWaveform(
            header=header,
            algorithm=self.algorithm.name,
            window_start_ns=int(stamps[0]),
            sample_rate_hz=fs,
            breath_mm=breath_mm,
            heart_mm=heart_mm,
        )
        return estimate, waveform


def _grid_at_or_after(stamp_ns: int, step_ns: int) -> int:
    """Smallest multiple of ``step_ns`` that is >= ``stamp_ns``."""
    return -(-stamp_ns // step_ns) * step_ns


def _finite_or_none(value: float | None) -> float | None:
    return value if value is not None and math.isfinite(value) else None
