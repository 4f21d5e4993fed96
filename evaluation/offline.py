"""Offline evaluation of a recording: the same vitals code as the live service, scored by the paper's protocol.

``evaluate_recording`` re-runs :class:`~activevital.services.vitals.pipeline.VitalsPipeline` over the
recorded ``radar/config``, ``radar/frames``, ``vision/chest`` and ``controller/status``, compares the
estimates with the ``vitals/estimate`` samples recorded live (replay is deterministic because all
time comes from stamps), and scores them against ``sim/truth`` when the recording has it, against a
reference CSV when one is given, or reports the estimates alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from activevital.common.errors import ConfigError, DecodeError, RecordingError
from activevital.common.keys import stream_of
from activevital.common.messages import (
    ArmState,
    ChestAnchor,
    ControllerState,
    ControllerStatus,
    Message,
    RadarConfig,
    RadarFrame,
    SimTruth,
    SlowTimeIQ,
    VitalsEstimate,
)
from activevital.common.recording import read_recording

D_REF_DEFAULT_M = 0.8
# what evaluate's report says when it scores a simulated recording given --reference files
REFERENCES_IGNORED = "the recording holds sim/truth, which scores it"


@dataclass
class Run:
    """The messages of one recording that evaluation needs, in log order per stream."""

    path: Path
    robot_id: str = ""
    configs: list[RadarConfig] = field(default_factory=list)
    frames: list[RadarFrame] = field(default_factory=list)
    slowtime: list[SlowTimeIQ] = field(default_factory=list)
    anchors: list[ChestAnchor] = field(default_factory=list)
    statuses: list[ControllerStatus] = field(default_factory=list)
    arm_states: list[ArmState] = field(default_factory=list)
    truths: list[SimTruth] = field(default_factory=list)
    estimates: list[VitalsEstimate] = field(default_factory=list)
    order: list[tuple[str, Message]] = field(default_factory=list)


_WANTED = {
    "radar/config": "configs",
    "radar/frames": "frames",
    "radar/slowtime": "slowtime",
    "vision/chest": "anchors",
    "controller/status": "statuses",
    "arm/state": "arm_states",
    "sim/truth": "truths",
    "vitals/estimate": "estimates",
}


def load_run(path: str | Path, robot_id: str | None = None) -> Run:
    """Read the streams evaluation needs from a recording (one robot: the first one seen, or ``robot_id``)."""
    run = Run(Path(path))
    for recorded in read_recording(path, ["activevital/*/" + s for s in _WANTED]):
        robot = recorded.key.split("/")[1]
        if robot_id is not None and robot != robot_id:
            continue
        if not run.robot_id:
            run.robot_id = robot
        elif robot != run.robot_id:
            continue
        stream = stream_of(robot, recorded.key)
        attr = _WANTED.get(stream)
        if attr is None:
            continue
        try:
            message = recorded.decode()
        except DecodeError as exc:
            raise RecordingError(
                f"{path}: {recorded.key} at log time {recorded.log_time_ns} ns: {exc}"
            ) from None
        getattr(run, attr).append(message)
        if stream in (
            "radar/config",
            "radar/frames",
            "radar/slowtime",
            "vision/chest",
            "controller/status",
            "arm/state",
        ):
            run.order.append((stream, message))
    if not run.frames and not run.slowtime:
        raise RecordingError(f"{path}: no radar/frames or radar/slowtime in the recording")
    return run


def radar_span_ns(run: Run) -> tuple[int, int]:
    """[ns] stamps of the first and the last radar sample (frame or slow-time sample) of a run."""
    if run.frames:
        return run.frames[0].header.stamp_ns, run.frames[-1].header.stamp_ns
    first, last = run.slowtime[0], run.slowtime[-1]
    end = last.header.stamp_ns + round((last.iq.size - 1) * 1e9 / last.sample_rate_hz)
    return first.header.stamp_ns, end


def chain_settings(algorithm: str | None = None, window_s: float | None = None) -> Any:
    """The :class:`~activevital.services.vitals.pipeline.VitalsSettings` of an offline run.

    Raises :class:`ConfigError` for an unknown algorithm (the vitals service's own check) or a window
    that is not a finite number of seconds at least the hop between windows (``hop_s``, 2 s).
    """
    from pydantic import ValidationError

    from activevital.services.vitals.pipeline import VitalsSettings

    settings: dict[str, Any] = {}
    if algorithm is not None:
        settings["algorithm"] = algorithm
    if window_s is not None:
        hop_s = VitalsSettings.model_fields["hop_s"].default
        if not (math.isfinite(window_s) and window_s > 0):
            raise ConfigError(f"window {window_s!r} s: expected a positive, finite number of seconds")
        if window_s < hop_s:
            raise ConfigError(
                f"window {window_s!r} s: shorter than the {hop_s:g} s between windows; "
                f"give at least {hop_s:g} s"
            )
        settings["window_s"] = window_s
    try:
        return VitalsSettings(**settings)
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(x) for x in first["loc"]) or "settings"
        raise ConfigError(f"{where}: {first['msg'].removeprefix('Value error, ')}") from None


def recompute(run: Run, algorithm: str | None = None, window_s: float | None = None) -> list[VitalsEstimate]:
    """The estimates the vitals service would publish for this recording (ConfigError for an unknown
    ``algorithm`` or a bad ``window_s``, see :func:`chain_settings`)."""
    from activevital.services.vitals.pipeline import VitalsPipeline

    if algorithm is None and run.estimates:
        algorithm = run.estimates[0].algorithm
    pipeline = VitalsPipeline(chain_settings(algorithm, window_s))
    estimates: list[VitalsEstimate] = []
    configured = False
    for stream, message in run.order:
        if stream == "radar/config":
            pipeline.set_config(message)  # type: ignore[arg-type]
            configured = True
        elif stream == "radar/frames":
            if configured:
                estimates.extend(e for e, _ in pipeline.push_frame(message))  # type: ignore[arg-type]
        elif stream == "radar/slowtime":
            estimates.extend(e for e, _ in pipeline.push_slowtime(message))  # type: ignore[arg-type]
        elif stream == "vision/chest":
            pipeline.push_anchor(message)  # type: ignore[arg-type]
        elif stream in ("controller/status", "arm/state"):
            pipeline.push_context(message)  # type: ignore[arg-type]
    if not estimates:
        estimates.extend(e for e, _ in pipeline.flush())
    return estimates


def compare_with_live(recomputed: list[VitalsEstimate], live: list[VitalsEstimate]) -> dict[str, Any]:
    """How the recomputed estimates compare with those recorded live (same windows, same numbers)."""
    fields = (
        "window_start_ns",
        "window_end_ns",
        "hr_bpm",
        "br_bpm",
        "breath_peak_times_ns",
        "range_bin",
        "hr_valid",
        "br_valid",
    )
    live_by_end = {e.window_end_ns: e for e in live}
    same = sum(
        1
        for e in recomputed
        if e.window_end_ns in live_by_end
        and all(getattr(e, f) == getattr(live_by_end[e.window_end_ns], f) for f in fields)
    )
    return {
        "live_windows": len(live),
        "recomputed_windows": len(recomputed),
        "identical_windows": same,
        "identical": same == len(live) == len(recomputed),
    }


def score_run(run: Run, estimates: list[VitalsEstimate] | None = None) -> dict[str, Any]:
    """The paper's metrics of ``estimates`` (default: the recorded live ones) against the recorded truth."""
    from activevital.evaluation.protocol import estimates_only, evaluate, score_paper_protocol

    chosen = run.estimates if estimates is None else estimates
    if not run.truths:
        return estimates_only(chosen)
    metrics = evaluate(chosen, run.truths)
    # Coverage beside the gated figures, and the every-window figure (the paper's way of scoring).
    windows = metrics["windows"]
    metrics["hr_valid"] = f"{metrics['hr_windows']}/{windows}"
    metrics["coverage"] = metrics["hr_windows"] / windows if windows else None
    every = score_paper_protocol(chosen, run.truths, hr_windows=windows, bi_intervals=10**6)
    errors = np.abs(np.asarray(every["hr_errors_bpm"], dtype=np.float64))
    metrics["hr_all_mae_bpm"] = float(errors.mean()) if errors.size else None
    metrics["hr_all_windows"] = int(errors.size)
    return metrics


def _nearest(states: list[ArmState], stamp_ns: int) -> ArmState | None:
    if not states:
        return None
    stamps = np.fromiter((s.header.stamp_ns for s in states), dtype=np.int64, count=len(states))
    i = int(np.clip(np.searchsorted(stamps, stamp_ns), 0, len(states) - 1))
    if i > 0 and abs(stamps[i - 1] - stamp_ns) < abs(stamps[i] - stamp_ns):
        i -= 1
    return states[i]


def geometry_errors(truth: SimTruth, arm: ArmState, d_ref_m: float) -> dict[str, float]:
    """Exact lateral, vertical and depth error of the radar against the true chest point, in the mount frame.

    The true chest point is the simulator's anatomical one (``SimTruth.chest_point_m``, from
    ``World.anatomical_chest_point_m``), not the paper's anchor of the keypoints the controller saw.
    Lateral and vertical are the chest point's offsets across the boresight (left and up positive),
    depth is its distance along the boresight minus ``d_ref_m``; incidence is the simulator's own.
    """
    cy, sy = math.cos(arm.yaw_rad), math.sin(arm.yaw_rad)
    cp, sp = math.cos(arm.pitch_rad), math.sin(arm.pitch_rad)
    forward = np.array([cp * cy, cp * sy, -sp])
    left = np.array([-sy, cy, 0.0])
    up = np.cross(forward, left)
    offset = np.asarray(truth.chest_point_m) - np.asarray(arm.position_m)
    return {
        "lateral_error_m": float(offset @ left),
        "vertical_error_m": float(offset @ up),
        "depth_error_m": float(offset @ forward - d_ref_m),
        "incidence_deg": float(truth.incidence_deg),
    }


def alignment_summary(
    run: Run, d_ref_m: float = D_REF_DEFAULT_M, final_window_s: float = 2.0
) -> dict[str, Any]:
    """The demo's ``alignment`` block: did the controller reach hold, how fast, and the final exact errors
    against the anatomical chest point (:func:`geometry_errors`)."""
    first_anchor = next((a.header.stamp_ns for a in run.anchors if a.valid), None)
    first_hold = next((s.header.stamp_ns for s in run.statuses if s.state == ControllerState.HOLD), None)
    time_to_align = None
    if first_anchor is not None and first_hold is not None and first_hold >= first_anchor:
        time_to_align = (first_hold - first_anchor) / 1e9
    # The state that counts is the one at the end of the scenario, not after it: once the simulated
    # camera has stopped, the controller rightly reports the anchor lost.
    end_ns = run.frames[-1].header.stamp_ns if run.frames else None
    in_run = [s for s in run.statuses if end_ns is None or s.header.stamp_ns <= end_ns]
    last = in_run[-1] if in_run else None
    result: dict[str, Any] = {
        "aligned": bool(last is not None and last.aligned),
        "final_state": last.state.value if last is not None else None,
        "time_to_align_s": time_to_align,
        "lateral_error_m": None,
        "vertical_error_m": None,
        "depth_error_m": None,
        "incidence_deg": None,
        "d_ref_m": d_ref_m,
    }
    if run.truths and run.arm_states:
        end = run.truths[-1].header.stamp_ns
        tail = [t for t in run.truths if t.header.stamp_ns >= end - int(final_window_s * 1e9)]
        rows = []
        for truth in tail:
            arm = _nearest(run.arm_states, truth.header.stamp_ns)
            if arm is not None:
                rows.append(geometry_errors(truth, arm, d_ref_m))
        if rows:
            for name in ("lateral_error_m", "vertical_error_m", "depth_error_m", "incidence_deg"):
                result[name] = float(np.mean([r[name] for r in rows]))
    return result


def evaluate_recording(
    path: str | Path,
    algorithm: str | None = None,
    reference: Path | list[Path] | None = None,
    reference_kind: str | None = None,
    window_s: float | None = None,
    *,
    reference_fs: float | None = None,
    reference_column: str | None = None,
    reference_time_column: str | None = None,
    reference_offset_s: float | None = None,
    reference_invert: bool | None = None,
    windows: bool = False,
    plot: Path | None = None,
) -> dict[str, Any]:
    """Recompute the vitals of a recording and score them (truth, references, or estimates alone).

    ``windows`` adds ``per_window``, one row per window (:func:`~.protocol.window_rows`); ``plot``
    draws those rows into a PNG there (:func:`window_figure`) and adds ``plot`` to the report.

    ``reference`` is one or more reference CSVs (:mod:`activevital.evaluation.references`: ECG, PPG,
    respiration belt or labelled rates); ``reference_kind``, ``reference_fs``, ``reference_column``,
    ``reference_time_column``, ``reference_offset_s`` and ``reference_invert`` override what their
    sidecars say. Each must
    cover the radar record. Recorded ``sim/truth`` takes precedence over references: they are still
    read (a missing or malformed one is an error), and the report says they were not used
    (``references_ignored``).

    Raises
    ------
    ConfigError
        An unknown ``algorithm``, a ``window_s`` that is not a positive number of seconds, a record
        too short for one window, or a bad reference.
    """
    from activevital.evaluation.protocol import estimates_only
    from activevital.evaluation.references import load_reference, score_references

    try:  # a bad option is refused before the recording is read
        settings = chain_settings(algorithm, window_s)
    except ConfigError as exc:
        raise ConfigError(f"evaluate: {exc}") from None
    run = load_run(path)
    first_ns, last_ns = radar_span_ns(run)
    span = (last_ns - first_ns) / 1e9
    if window_s is None and span < settings.window_s:
        window_s = span  # a short real capture: one whole-record window
    if (window_s is None or window_s >= span) and span < settings.min_flush_s:
        # neither a window of the grid nor the whole-record window fits (pipeline.flush's minimum)
        message = (
            f"{path}: the radar record is {span:.2f} s long, too short to score as one window: that "
            f"needs at least {settings.min_flush_s:g} s"
        )
        if span > settings.hop_s:
            message += f" (or give --window S, {settings.hop_s:g} s or more but shorter than the record)"
        raise ConfigError(message)
    references = []
    if reference is not None:
        # read before the chain runs: a bad reference is an error in a second, not after a minute
        for item in [reference] if isinstance(reference, Path | str) else reference:
            references.append(
                load_reference(
                    item,
                    kind=reference_kind,
                    sample_rate_hz=reference_fs,
                    column=reference_column,
                    time_column=reference_time_column,
                    offset_s=reference_offset_s,
                    invert=reference_invert,
                )
            )
    estimates = recompute(run, algorithm, window_s)
    chosen = algorithm or (run.estimates[0].algorithm if run.estimates else "activevital")
    report: dict[str, Any] = {"recording": str(path), "algorithm": chosen, "windows": len(estimates)}
    if run.truths:
        report.update(score_run(run, estimates))
        if references:
            report["references_ignored"] = REFERENCES_IGNORED
    elif references:
        report.update(score_references(estimates, references, first_ns / 1e9, last_ns / 1e9))
    else:
        report.update(estimates_only(estimates))
    if run.estimates:
        report["replay"] = (
            compare_with_live(estimates, run.estimates)
            if algorithm in (None, run.estimates[0].algorithm)
            else None
        )
    if run.statuses:
        report["alignment"] = alignment_summary(run)
    if windows or plot is not None:
        from activevital.evaluation.protocol import window_rows

        rows = window_rows(estimates, first_ns)
        if windows:
            report["per_window"] = rows
        if plot is not None:
            truth = run.truths[0] if run.truths else None
            source = f"SIMULATED, scenario {truth.scenario!r}, seed {truth.seed}" if truth else "recorded"
            report["plot"] = str(window_figure(rows, plot, f"{Path(path).name} ({source}), {chosen}"))
    return report


def window_figure(rows: list[dict[str, Any]], out: Path, title: str) -> Path:
    """A PNG at ``out`` of :func:`~.protocol.window_rows`: the heart rate of every window (hollow) and of
    those the gate trusted (filled) over the window's end, with 2-5 times the trusted breathing rate
    (where a heart read on a breathing harmonic sits), and the breathing rate below it.

    Raises
    ------
    ConfigError
        Without matplotlib, or where ``out`` is a directory or its folder does not exist.
    """
    try:
        import matplotlib
    except ImportError:
        raise ConfigError("evaluate --plot needs matplotlib: pip install matplotlib") from None
    out = Path(out)
    if out.is_dir() or not out.parent.is_dir():
        raise ConfigError(f"evaluate --plot: {out}: name a PNG file in an existing folder")
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([r["end_s"] for r in rows], dtype=np.float64)

    def series(key: str, only: str | None = None) -> np.ndarray:
        return np.array(
            [np.nan if r[key] is None or (only and not r[only]) else r[key] for r in rows], dtype=np.float64
        )

    fig, (hr_ax, br_ax) = plt.subplots(2, 1, figsize=(8.0, 5.0), sharex=True)
    breathing = series("br_per_min", "br_trusted")
    for k in range(2, 6):  # where a heart read on a breathing harmonic would sit
        harmonic = k * breathing
        if np.nanmin(harmonic, initial=np.inf) <= 130.0:
            hr_ax.plot(
                t, harmonic, "_", ms=9, color="tab:orange", alpha=0.7, label="2-5 x BR" if k == 2 else None
            )
    hr_ax.plot(t, series("hr_bpm"), "o", mfc="none", color="0.55", label="every window")
    hr_ax.plot(t, series("hr_bpm", "hr_trusted"), "o", color="tab:blue", label="trusted by the gate")
    hr_ax.set_ylabel("HR [bpm]")
    hr_ax.set_ylim(40.0, 130.0)
    hr_ax.legend(loc="best", fontsize=8)
    br_ax.plot(t, series("br_per_min"), "o", mfc="none", color="0.55", label="every window")
    br_ax.plot(t, series("br_per_min", "br_trusted"), "o", color="tab:green", label="trusted")
    br_ax.set_ylabel("BR [/min]")
    br_ax.set_xlabel("end of the window [s from the first radar sample]")
    br_ax.legend(loc="best", fontsize=8)
    hr_ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def print_report(report: dict[str, Any]) -> None:
    """A readable rendering of :func:`evaluate_recording`'s report."""
    from activevital.evaluation.protocol import format_window_rows

    for k, v in report.items():
        if k == "per_window":
            print("per window:")
            for line in format_window_rows(v):
                print("  " + line)
        elif isinstance(v, float):
            print(f"{k:22s} {v:.3f}")
        elif isinstance(v, dict):
            print(f"{k}:")
            for kk, vv in v.items():
                print(f"  {kk:20s} {vv:.3f}" if isinstance(vv, float) else f"  {kk:20s} {vv}")
        else:
            print(f"{k:22s} {v}")
