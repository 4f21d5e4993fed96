"""The paper's Tables 2-4 on seeded simulated subjects: ``activevital bench tables``.

For each seeded random subject (:func:`activevital.sim.scenario.random_scenarios`, the paper-comparable
population, random body movements on):

- **static**: the same subject turned to face the robot (yaw within +-4 degrees [A], dsp-and-sim.md 3.5)
  with the radar 1.0 m in front of the chest, aimed at it, never moving (the paper's user alignment);
- **proximity** and **active**: the subject as generated (off-axis), turned away by 30-45 degrees (the
  sign of its drawn yaw kept; dsp-and-sim.md 3.5 defines proximity by that yaw [A]), the closed loop of
  camera, vision chest anchor, controller and arm running; the controller's mode is the only difference.

Each recording is synthesised once and every algorithm runs on the same frames (with the same anchors
and controller status), through the same :class:`~activevital.services.vitals.pipeline.VitalsPipeline`
the live service runs. Scoring is :func:`activevital.evaluation.protocol.score_paper_protocol`: the
measurement starts when the sensing pose is reached, the first 16 windows of 20 s and the first 12
breath intervals of the 75 s that follow are scored. The main rows (``scoring = "all"``) score every
window of every method with its ungated estimate (the paper-comparable figure); the second set
(``scoring = "gated"``) scores only the windows each method's own quality gate trusts, with that share
(``coverage``) beside the MAE.

Also measured: the share of heart-free control windows (the same subjects with the heart removed,
``heart.present = false``; static over every window, active from the first hold, as the gates are
calibrated) that pass each method's gate; the statistics table (the paper's
Table 4: 30 recordings of 25 s in the active paradigm, our method, each the first window that starts
at the sensing pose as the main tables' measurement does, every recording with three true breaths or
more in its window scored against the true rates over that window's span, :func:`window_reference`);
and the
fast-breathing stress set (20-26 /min), reported without a target. Everything here is simulated and
labelled with its seeds; report seeds (:mod:`activevital.evaluation.seeds`) are the default.
"""

from __future__ import annotations

import math
import multiprocessing
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from activevital.common.messages import (
    ArmState,
    ChestAnchor,
    ControllerStatus,
    Header,
    RadarConfig,
    RadarFrame,
    SimTruth,
    VitalsEstimate,
    VitalsWaveform,
    vec3,
)
from activevital.evaluation.protocol import score_paper_protocol
from activevital.evaluation.seeds import REPORT_SEED, seed_set
from activevital.services.vitals import algorithms
from activevital.sim import imu as sim_imu
from activevital.sim.geometry import Pose
from activevital.sim.radar import RadarSimulator
from activevital.sim.scenario import Scenario, random_scenarios
from activevital.sim.truth import TruthStream
from activevital.sim.world import World

if TYPE_CHECKING:
    from activevital.evaluation.alignment import LoopStep

PARADIGMS = ("static", "proximity", "active")
DEFAULT_SUBJECTS = 12
DEFAULT_DURATION_S = 75.0
"""[s] of measurement per recording (the paper's BI recordings); the closed loop adds its alignment."""
ALIGN_BUDGET_S = 8.0
"""[s] simulated before the measurement span in proximity and active, for the arm to reach its pose."""
FAST_SUBJECTS = 6
STATIC_RANGE_M = 1.0
STATIC_YAW_DEG = 4.0
TURNED_YAW_DEG = (30.0, 45.0)
"""[deg] |yaw| of the subject in the proximity and active paradigms (dsp-and-sim.md 3.5) [A]."""
STATS_RECORDINGS = 30
STATS_RECORD_S = 25.0
STATS_HOP_S = 2.0
"""[s] the pipeline's default window hop (``VitalsSettings.hop_s``): a statistics recording's window is
the first to start at or after the sensing pose, so it may start up to one hop after it."""
STATS_DURATION_S = ALIGN_BUDGET_S + STATS_RECORD_S + STATS_HOP_S
"""[s] simulated per statistics recording: the alignment budget, the 25 s window and one hop."""
CAMERA = {"width": 640, "height": 480, "hfov_deg": 87.0}
"""[A] The camera the controller needs at D_ref (see evaluation/alignment.py)."""


@dataclass
class Recording:
    """One simulated recording: what the vitals service would receive, plus the exact truth."""

    subject: str
    paradigm: str
    config: RadarConfig
    frames: list[RadarFrame] = field(default_factory=list)
    anchors: list[ChestAnchor] = field(default_factory=list)
    statuses: list[ControllerStatus] = field(default_factory=list)
    arm_states: list[ArmState] = field(default_factory=list)
    truths: list[SimTruth] = field(default_factory=list)
    incidence_deg: list[float] = field(default_factory=list)


def _with(scenario: Scenario, **sections: dict) -> Scenario:
    data = scenario.model_dump()
    for name, values in sections.items():
        data[name] = {**data.get(name, {}), **values} if isinstance(data.get(name), dict) else values
    return Scenario.model_validate(data)


def static_scenario(scenario: Scenario) -> Scenario:
    """The subject of ``scenario`` facing the radar, 1 m in front of the chest (the static paradigm),
    its yaw within +-:data:`STATIC_YAW_DEG` drawn from the subject's own seed."""
    rng = np.random.default_rng([scenario.seed, 0x57A7])
    chest = scenario.subject.chest_position_m
    subject = {
        "yaw_deg": float(rng.uniform(-STATIC_YAW_DEG, STATIC_YAW_DEG)),
        "chest_position_m": (1.0, 0.0, chest[2]),
    }
    arm = {"start_position_m": (1.0 - STATIC_RANGE_M, 0.0, chest[2]), "start_yaw_deg": 0.0, "jitter_mm": 0.0}
    return _with(scenario, subject=subject, arm=arm, camera=CAMERA)


def turned_scenario(scenario: Scenario) -> Scenario:
    """The subject of ``scenario`` turned away by |yaw| in :data:`TURNED_YAW_DEG`, keeping its side,
    drawn from the subject's own seed (the bench's seed gave every subject of a run the same yaw).

    Uniform yaw over +-45 degrees leaves a third of the subjects within 15 degrees of facing the robot,
    where proximity is the static setting at a shorter range; the paradigm as the paper and
    dsp-and-sim.md 3.5 describe it is the robot arriving beside a subject who sits turned away.
    """
    rng = np.random.default_rng([scenario.seed, 0x7A2D])
    side = 1.0 if scenario.subject.yaw_deg >= 0 else -1.0
    return _with(scenario, subject={"yaw_deg": side * float(rng.uniform(*TURNED_YAW_DEG))})


def simulate(scenario: Scenario, paradigm: str, duration_s: float) -> Recording:
    """Synthesise one recording of ``scenario`` in ``paradigm`` (the closed loop for proximity/active)."""
    from activevital.evaluation.alignment import closed_loop, controller_settings_for

    scenario = _with(scenario, camera=CAMERA)
    world = World(scenario)
    radar = RadarSimulator(scenario, world)
    config = radar.config
    rec = Recording(scenario.name, paradigm, config)
    truths = TruthStream(scenario, world)
    period_ns = round(config.frame_period_s * 1e9)
    config_id = config.config_id()
    frame_index = 0
    imu = sim_imu.for_scenario(scenario)

    def emit_frame(now_ns: int, pose: Pose) -> None:
        nonlocal frame_index
        t = now_ns / 1e9
        rec.frames.append(
            RadarFrame(
                header=Header(stamp_ns=now_ns, frame_id="radar", seq=frame_index),
                config_id=config_id,
                frame_index=frame_index,
                adc=radar.frame(frame_index, t, pose),
                imu=None if imu is None else imu.sample(frame_index, t, pose),
            )
        )
        rec.truths.extend(truths.due(t, pose))
        rec.incidence_deg.append(world.truth(t, pose).incidence_deg)
        frame_index += 1

    if paradigm == "static":
        arm = scenario.arm
        pose = Pose(vec3(arm.start_position_m), yaw_rad=math.radians(arm.start_yaw_deg))
        for k in range(round(duration_s / config.frame_period_s)):
            emit_frame(k * period_ns, pose)
        return rec
    settings = controller_settings_for(scenario, "normal", paradigm)
    previous: LoopStep | None = None
    for step in closed_loop(scenario, settings, duration_s, world):
        if step.state is not None:
            rec.arm_states.append(step.state)
        if step.status is not None:
            rec.statuses.append(step.status)
            if step.anchor is not None:
                rec.anchors.append(step.anchor)
        while frame_index * period_ns <= step.now_ns and frame_index * period_ns < duration_s * 1e9:
            emit_frame(frame_index * period_ns, pose_between(previous, step, frame_index * period_ns))
        previous = step
    return rec


def pose_between(before: LoopStep | None, after: LoopStep, stamp_ns: int) -> Pose:
    """The radar's pose at ``stamp_ns`` between two arm steps, linear in position, yaw and pitch.

    The arm steps at 50 Hz and the radar frames at 20 Hz: a frame between two steps is rendered where
    the mount was at the frame's own time (taking the next step's pose put a frame up to 10 ms ahead
    of the ``arm/state`` stamped at it, 2.5 mm at the arm's 0.25 m/s near a person)."""
    if before is None or after.now_ns <= before.now_ns or stamp_ns >= after.now_ns:
        return after.pose
    w = max(0.0, (stamp_ns - before.now_ns) / (after.now_ns - before.now_ns))
    a, b = before.pose, after.pose
    position = (1.0 - w) * np.asarray(a.position_m, float) + w * np.asarray(b.position_m, float)
    return Pose(
        vec3(position),
        yaw_rad=a.yaw_rad + w * math.remainder(b.yaw_rad - a.yaw_rad, 2.0 * math.pi),
        pitch_rad=a.pitch_rad + w * (b.pitch_rad - a.pitch_rad),
    )


def context_messages(rec: Recording) -> list[ChestAnchor | ControllerStatus | ArmState]:
    """The recording's anchors, controller statuses and arm states in stamp order (on a tie: anchor,
    status, arm state), as a chain is fed them between its frames."""
    tagged = sorted(
        [(a.header.stamp_ns, 0, i) for i, a in enumerate(rec.anchors)]
        + [(s.header.stamp_ns, 1, i) for i, s in enumerate(rec.statuses)]
        + [(s.header.stamp_ns, 2, i) for i, s in enumerate(rec.arm_states)]
    )
    sources: tuple[list, ...] = (rec.anchors, rec.statuses, rec.arm_states)
    return [sources[kind][i] for _, kind, i in tagged]


def run_chain(
    rec: Recording,
    algorithm: str,
    window_s: float | None = None,
    variant: algorithms.Algorithm | None = None,
) -> list[VitalsEstimate]:
    """The vitals pipeline over a recording, context messages interleaved by stamp as on the bus.

    ``variant`` runs that algorithm object in place of the one ``algorithm`` names (with the named one's
    gates), e.g. another reading of the paper's chain.
    """
    return [e for _, results in pipeline_outputs(rec, algorithm, window_s, variant) for e, _ in results]


def pipeline_outputs(
    rec: Recording,
    algorithm: str,
    window_s: float | None = None,
    variant: algorithms.Algorithm | None = None,
) -> Iterator[tuple[RadarFrame, list[tuple[VitalsEstimate, VitalsWaveform]]]]:
    """Each frame of ``rec`` with what the vitals pipeline made of it (the windows it completed, each an
    estimate and its waveform), context messages interleaved by stamp as on the bus; see
    :func:`run_chain` for ``variant``."""
    from activevital.services.vitals.pipeline import VitalsPipeline, VitalsSettings

    settings = (
        VitalsSettings(algorithm=algorithm)
        if window_s is None
        else VitalsSettings(algorithm=algorithm, window_s=window_s)
    )
    pipeline = VitalsPipeline(settings, variant)
    pipeline.set_config(rec.config)
    context = context_messages(rec)
    i = 0
    for frame in rec.frames:
        while i < len(context) and context[i].header.stamp_ns <= frame.header.stamp_ns:
            pipeline.push_context(context[i])
            i += 1
        yield frame, pipeline.push_frame(frame)


def measurement_start_s(rec: Recording) -> float:
    """[s] when the sensing pose is reached: 0 for static, else the controller's first ``hold``.

    The measurement starts after :data:`ALIGN_BUDGET_S` at the latest (the robot measures from there on,
    aligned or not), so every recording has its full 75 s of measurement.
    """
    if rec.paradigm == "static":
        return 0.0
    for status in rec.statuses:
        if status.state == "hold":
            return min(status.header.stamp_ns / 1e9, ALIGN_BUDGET_S)
    return ALIGN_BUDGET_S


def heart_free(scenario: Scenario) -> Scenario:
    """``scenario`` with every cardiac motion removed (the heart-free control)."""
    return _with(scenario, subject={"heart": {**scenario.subject.heart.model_dump(), "present": False}})


def _record(rec: Recording, names: list[str], duration_s: float) -> list[dict[str, Any]]:
    start = measurement_start_s(rec)
    out = []
    for name in names:
        estimates = run_chain(rec, name)
        out.append(
            {
                "subject": rec.subject,
                "paradigm": rec.paradigm,
                "algorithm": name,
                "start_s": start,
                "estimates": estimates,
                "truths": rec.truths,
                "median_incidence_deg": float(np.median(rec.incidence_deg[len(rec.incidence_deg) // 2 :])),
                "figure5": None,
            }
        )
    return out


def _subject_task(args: tuple[Scenario, int, float, list[str], tuple[str, ...]]) -> list[dict[str, Any]]:
    """Every paradigm of one subject, every algorithm on each recording."""
    scenario, _, duration_s, names, paradigms = args  # (the subject seed: in the scenario)
    out = []
    for paradigm in paradigms:
        subject = static_scenario(scenario) if paradigm == "static" else turned_scenario(scenario)
        length = duration_s if paradigm == "static" else duration_s + ALIGN_BUDGET_S
        rec = simulate(subject, paradigm, length)
        results = _record(rec, names, duration_s)
        for r in results:
            if paradigm == "active" and r["algorithm"] == "activevital":
                valid = [e for e in r["estimates"] if e.hr_valid and e.br_valid]
                r["figure5"] = figure5_data(rec, valid[-1]) if valid else None
        out += results
    return out


def _heart_free_task(args: tuple[Any, ...]) -> list[dict[str, Any]]:
    """One subject with no heart, static (every window) or active (the windows from the first hold, as
    the gates are calibrated): each algorithm's HR qualities and gate passes.

    ``args``: ``(scenario, index, duration_s, names)`` or ``(..., paradigm)``; static when left out."""
    scenario, _, duration_s, names = args[:4]
    paradigm = args[4] if len(args) > 4 else "static"
    if paradigm == "static":
        rec = simulate(heart_free(static_scenario(scenario)), "static", duration_s)
    else:
        rec = simulate(heart_free(turned_scenario(scenario)), paradigm, duration_s + ALIGN_BUDGET_S)
    start = measurement_start_s(rec)
    out = []
    for name in names:
        estimates = [e for e in run_chain(rec, name) if e.window_start_ns / 1e9 >= start - 1e-6]
        out.append(
            {
                "algorithm": name,
                "paradigm": paradigm,
                "qualities_db": [e.hr_quality_db for e in estimates if e.hr_quality_db is not None],
                "windows": len(estimates),
                "passed": sum(1 for e in estimates if e.hr_valid),
            }
        )
    return out


def window_reference(truths: list[Any], start_ns: int, end_ns: int) -> tuple[float | None, float | None]:
    """True (HR [bpm], BR [/min]) of the span ``[start_ns, end_ns]``: 60 over the mean beat interval,
    and ``60 (K-1) / (t_K - t_1)`` over the K true breath peaks in it, as the chain counts its own; None
    with fewer than three beats or breaths. The reference of an estimate is the span of its own window:
    a breath after the window's end is one the chain could not see."""
    beats = np.array([b for t in truths for b in t.beat_times_ns if start_ns <= b <= end_ns]) / 1e9
    peaks = np.array([p for t in truths for p in t.breath_peak_times_ns if start_ns <= p <= end_ns]) / 1e9
    true_hr = 60.0 / float(np.mean(np.diff(beats))) if beats.size > 2 else None
    true_br = 60.0 * (peaks.size - 1) / float(peaks[-1] - peaks[0]) if peaks.size > 2 else None
    return true_hr, true_br


def _stats_task(scenario: Scenario) -> dict[str, Any]:
    """One statistics recording: the first 25 s window that starts at the sensing pose (the controller's
    first ``hold``, :func:`measurement_start_s`, as the main tables' measurement starts), scored against
    the true rates over that window's span (:func:`window_reference`)."""
    rec = simulate(scenario, "active", STATS_DURATION_S)
    estimates = run_chain(rec, "activevital", window_s=STATS_RECORD_S)
    start_s = measurement_start_s(rec)
    after = [e for e in estimates if e.window_start_ns / 1e9 >= start_s - 1e-6]
    chosen = min(after, key=lambda e: e.window_start_ns) if after else (estimates[-1] if estimates else None)
    if chosen is not None:  # the reference over the window the estimate saw
        true_hr, true_br = window_reference(rec.truths, chosen.window_start_ns, chosen.window_end_ns)
    else:
        end = rec.frames[-1].header.stamp_ns
        true_hr, true_br = window_reference(rec.truths, end - round(STATS_RECORD_S * 1e9), end)
    return {
        "subject": scenario.name,
        "hr_bpm": chosen.hr_ungated_bpm if chosen else None,
        "br_bpm": chosen.br_ungated_bpm if chosen else None,
        "true_hr_bpm": true_hr,
        "true_br_bpm": true_br,
        "valid": bool(chosen and chosen.hr_valid and chosen.br_valid),
        "sensing_pose_s": start_s,
        "window_start_s": chosen.window_start_ns / 1e9 if chosen else None,
    }


def _errors(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mae": None, "rmse": None, "p95": None}
    a = np.abs(np.asarray(values))
    return {"mae": float(a.mean()), "rmse": float(np.sqrt((a**2).mean())), "p95": float(np.percentile(a, 95))}


BOOTSTRAP_RESAMPLES = 2000


def subject_bootstrap_ci(
    per_subject: list[list[float]], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> list[float] | None:
    """95 % interval [lo, hi] of the pooled MAE of ``per_subject`` errors, by a percentile bootstrap
    over subjects: the subjects are drawn again with replacement, each with all its errors, because the
    16 overlapping windows of one subject are not independent draws. None with fewer than 2 subjects
    that have errors. Seeded, so a run gives the same interval every time."""
    arrays = [np.abs(np.asarray(e, dtype=np.float64)) for e in per_subject if len(e)]
    if len(arrays) < 2:
        return None
    sums = np.array([a.sum() for a in arrays])
    counts = np.array([a.size for a in arrays])
    draws = np.random.default_rng(seed).integers(0, len(arrays), size=(resamples, len(arrays)))
    maes = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)
    lo, hi = np.percentile(maes, [2.5, 97.5])
    return [float(lo), float(hi)]


def paired_bootstrap_difference(
    ours: list[list[float]], other: list[list[float]], resamples: int = BOOTSTRAP_RESAMPLES, seed: int = 0
) -> dict[str, Any] | None:
    """The other method's pooled MAE minus ours over the same subjects, with a 95 % interval from a
    paired percentile bootstrap: each draw takes the same subjects for both methods, each subject with
    all its errors under each. Pairing removes what the subjects share (a hard subject is hard for
    every chain), so the interval of the difference is much narrower than the two MAEs' own intervals
    side by side; an interval above zero shows ours lower on this population of subjects, not just on
    this draw. ``ours[i]`` and ``other[i]`` are subject ``i``'s errors (a subject with none under either
    is left out). None with fewer than 2 subjects. Seeded, like :func:`subject_bootstrap_ci`."""
    pairs = [
        (np.abs(np.asarray(a, dtype=np.float64)), np.abs(np.asarray(b, dtype=np.float64)))
        for a, b in zip(ours, other, strict=True)
        if len(a) and len(b)
    ]
    if len(pairs) < 2:
        return None
    sums = np.array([[a.sum(), b.sum()] for a, b in pairs])
    counts = np.array([[a.size, b.size] for a, b in pairs])
    draws = np.random.default_rng(seed).integers(0, len(pairs), size=(resamples, len(pairs)))
    maes = sums[draws].sum(axis=1) / counts[draws].sum(axis=1)  # (resamples, 2): ours, other
    differences = maes[:, 1] - maes[:, 0]
    lo, hi = np.percentile(differences, [2.5, 97.5])
    pooled = sums.sum(axis=0) / counts.sum(axis=0)
    return {
        "difference": float(pooled[1] - pooled[0]),
        "ci95": [float(lo), float(hi)],
        "subjects": len(pairs),
        "ours_lower_subjects": int(sum(a.mean() < b.mean() for a, b in pairs)),
    }


def paired_rows(
    results: list[dict[str, Any]], names: list[str], reference: str = "activevital"
) -> list[dict[str, Any]]:
    """Per paradigm, ``reference`` against every other algorithm: the every-window HR MAE difference
    over the same subjects (:func:`paired_bootstrap_difference`), the other's MAE minus ours."""
    rows = []
    for paradigm in PARADIGMS:
        errors: dict[str, dict[str, list[float]]] = {}
        for r in results:
            if r["paradigm"] != paradigm or r["algorithm"] not in names:
                continue
            m = score_paper_protocol(r["estimates"], r["truths"], start_s=r["start_s"], scoring="all")
            errors.setdefault(r["algorithm"], {})[r["subject"]] = m["hr_errors_bpm"]
        mine = errors.get(reference)
        if not mine:
            continue
        for name in names:
            theirs = errors.get(name)
            if name == reference or not theirs:
                continue
            subjects = sorted(set(mine) & set(theirs))
            d = paired_bootstrap_difference([mine[s] for s in subjects], [theirs[s] for s in subjects])
            if d is None:
                continue
            rows.append(
                {
                    "paradigm": paradigm,
                    "reference": reference,
                    "algorithm": name,
                    "scoring": "all",
                    "hr_mae_difference_bpm": d["difference"],
                    "hr_mae_difference_ci95_bpm": d["ci95"],
                    "subjects": d["subjects"],
                    "reference_lower_subjects": d["ours_lower_subjects"],
                    "reference_lower_shown": d["ci95"][0] > 0.0,
                }
            )
    return rows


def _pool_map(fn, tasks: list, workers: int, desc: str) -> list:
    from tqdm import tqdm

    if workers <= 1:
        return [fn(t) for t in tqdm(tasks, desc=desc, unit="task", disable=None)]
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        return list(tqdm(pool.imap(fn, tasks), total=len(tasks), desc=desc, unit="task", disable=None))


def score_rows(
    results: list[dict[str, Any]], names: list[str], scoring: Literal["all", "gated"], seeds: dict[str, Any]
) -> list[dict[str, Any]]:
    """One row per paradigm and algorithm: the subjects' per-window and per-interval errors pooled."""
    rows = []
    for paradigm in PARADIGMS:
        for name in names:
            chosen = [r for r in results if r["paradigm"] == paradigm and r["algorithm"] == name]
            if not chosen:
                continue
            hr_err: list[float] = []
            bi_err: list[float] = []
            hr_by_subject: list[list[float]] = []
            bi_by_subject: list[list[float]] = []
            considered = scored = missing = intervals = missed = extra = 0
            hr_invalid = br_invalid = windows = 0
            for r in chosen:
                m = score_paper_protocol(r["estimates"], r["truths"], start_s=r["start_s"], scoring=scoring)
                hr_err += m["hr_errors_bpm"]
                bi_err += m["bi_errors_s"]
                hr_by_subject.append(m["hr_errors_bpm"])
                bi_by_subject.append(m["bi_errors_s"])
                considered += m["hr_windows"]
                scored += m["hr_scored"]
                missing += m["hr_missing"]
                intervals += m["bi_intervals"]
                missed += m["bi_missed"]
                extra += m["bi_extra"]
                inside = [e for e in r["estimates"] if e.window_start_ns / 1e9 >= r["start_s"] - 1e-6][:16]
                windows += len(inside)
                hr_invalid += sum(1 for e in inside if not e.hr_valid)
                br_invalid += sum(1 for e in inside if not e.br_valid)
            hr, bi = _errors(hr_err), _errors(bi_err)
            rows.append(
                {
                    "paradigm": paradigm,
                    "algorithm": name,
                    "scoring": scoring,
                    "bi_mae_s": bi["mae"],
                    "bi_rmse_s": bi["rmse"],
                    "bi_mae_ci95_s": subject_bootstrap_ci(bi_by_subject),
                    "hr_mae_bpm": hr["mae"],
                    "hr_mae_ci95_bpm": subject_bootstrap_ci(hr_by_subject),
                    "hr_rmse_bpm": hr["rmse"],
                    "hr_p95_bpm": hr["p95"],
                    "n": len(hr_err),
                    "coverage": scored / considered if considered else None,
                    "hr_missing": missing,
                    "bi_intervals": intervals,
                    "bi_missed": missed,
                    "bi_extra": extra,
                    "hr_invalid_windows": hr_invalid,
                    "windows": windows,
                    "valid_fraction": 1.0 - hr_invalid / windows if windows else None,
                    "br_valid_fraction": 1.0 - br_invalid / windows if windows else None,
                    "median_incidence_deg": float(np.median([r["median_incidence_deg"] for r in chosen])),
                    "subjects": len(chosen),
                    "seeds": seeds,
                }
            )
    return rows


def heart_free_rows(
    batches: list[list[dict[str, Any]]], names: list[str], paradigm: str = "static"
) -> list[dict[str, Any]]:
    """Per algorithm, in one paradigm: heart-free windows, how many passed its gate, and the 90th
    percentile quality."""
    rows = []
    for name in names:
        chosen = [
            r for batch in batches for r in batch if r["algorithm"] == name and r["paradigm"] == paradigm
        ]
        qualities = [q for r in chosen for q in r["qualities_db"]]
        windows = sum(r["windows"] for r in chosen)
        passed = sum(r["passed"] for r in chosen)
        rows.append(
            {
                "algorithm": name,
                "paradigm": paradigm,
                "windows": windows,
                "passed": passed,
                "pass_rate": passed / windows if windows else None,
                "quality_p90_db": float(np.percentile(qualities, 90)) if qualities else None,
            }
        )
    return rows


def environment() -> dict[str, str]:
    """The Python and numerical libraries a run used: figures reproduce to the digit only on the same ones
    (``scripts/constraints.txt`` pins them for set-ups made by ``scripts/setup.sh``)."""
    import platform

    import scipy

    return {"python": platform.python_version(), "numpy": np.__version__, "scipy": scipy.__version__}


def run_tables(
    subjects: int | None = None,
    seed: int = REPORT_SEED,
    workers: int = 1,
    out_dir: Path = Path("runs/bench"),
    duration_s: float = DEFAULT_DURATION_S,
    stats_recordings: int = STATS_RECORDINGS,
    fast_subjects: int = FAST_SUBJECTS,
    heart_free_control: bool = True,
    names: list[str] | None = None,
) -> dict[str, Any]:
    """Run the tables; returns the JSON object ``activevital bench tables --json`` prints.

    ``stats_recordings = 0`` skips the statistics table, ``fast_subjects = 0`` the stress set.
    """
    started = time.monotonic()
    n = subjects or DEFAULT_SUBJECTS
    names = names or algorithms.names()
    scenarios = random_scenarios(n, seed, duration_s=duration_s + ALIGN_BUDGET_S)
    seeds = {"subjects": seed, "set": seed_set(seed), "statistics": seed + 1, "fast": seed + 2}
    per_subject = _pool_map(
        _subject_task,
        [(s, seed + i, duration_s, names, PARADIGMS) for i, s in enumerate(scenarios)],
        workers,
        "paradigms",
    )
    results = [r for batch in per_subject for r in batch]
    rows = score_rows(results, names, "all", seeds) + score_rows(results, names, "gated", seeds)
    paired = paired_rows(results, names)

    control = []
    if heart_free_control:
        batches = _pool_map(
            _heart_free_task,
            [
                (s, seed + i, duration_s, names, p)
                for p in ("static", "active")
                for i, s in enumerate(scenarios)
            ],
            workers,
            "heart-free",
        )
        control = heart_free_rows(batches, names, "static") + heart_free_rows(batches, names, "active")

    fast_rows: list[dict[str, Any]] = []
    if fast_subjects > 0:
        fast = random_scenarios(
            fast_subjects, seed + 2, duration_s=duration_s + ALIGN_BUDGET_S, population="fast"
        )
        fast_results = [
            r
            for batch in _pool_map(
                _subject_task,
                [(s, seed + 2 + i, duration_s, names, ("static", "active")) for i, s in enumerate(fast)],
                workers,
                "fast breathing",
            )
            for r in batch
        ]
        fast_rows = score_rows(fast_results, names, "all", seeds)

    stats = []
    if stats_recordings > 0:
        stats_subjects = random_scenarios(stats_recordings, seed + 1, duration_s=STATS_DURATION_S)
        stats = _pool_map(_stats_task, stats_subjects, workers, "statistics")
    scored = [s for s in stats if s["true_hr_bpm"] and s["true_br_bpm"]]
    statistics = {
        "recordings": len(stats),
        "scored": len(scored),
        "valid": sum(1 for s in scored if s["valid"]),
        "br": _errors([s["br_bpm"] - s["true_br_bpm"] if s["br_bpm"] is not None else 30.0 for s in scored]),
        "hr": _errors([s["hr_bpm"] - s["true_hr_bpm"] if s["hr_bpm"] is not None else 30.0 for s in scored]),
        "per_recording": stats,  # each recording's estimates, references and gate, as scored above
    }
    from activevital.evaluation.validate_sim import validation_rows

    validation = validation_rows(rows)
    result: dict[str, Any] = {
        "benchmark": "tables",
        "simulated": True,
        "seed": seed,
        "seeds": seeds,
        "subjects": n,
        "duration_s": duration_s,
        "rows": rows,
        "paired": paired,
        "heart_free": control,
        "fast_breathing_rows": fast_rows,
        "validation": validation,
        "statistics": statistics,
        "targets": check_targets(rows, control, statistics, paired),
        "markdown": markdown(rows, statistics, control, fast_rows, paired),
        "seconds": round(time.monotonic() - started, 1),
        "environment": environment(),
    }
    try:
        result["figures"] = [str(p) for p in _figures(results, stats, out_dir, paired, seeds)]
    except ImportError:
        result["figures"] = []
    return result


def check_targets(
    rows: list[dict[str, Any]],
    control: list[dict[str, Any]],
    statistics: dict[str, Any],
    paired: list[dict[str, Any]] | None = None,
) -> dict[str, Any]:
    """Issue 13's targets for our method (``activevital``), each a boolean, plus what they compare.

    ``ours_best_hr_every_paradigm`` compares the MAEs of this draw of subjects; with ``paired`` (from
    :func:`paired_rows`) ``ours_best_hr_shown`` also asks every paired interval against ours to lie
    above zero, and ``ours_best_hr_not_shown_against`` names, per paradigm, the chains for which it
    does not.
    """

    def row(paradigm: str, name: str, scoring: str) -> dict[str, Any]:
        return next(
            (r for r in rows if (r["paradigm"], r["algorithm"], r["scoring"]) == (paradigm, name, scoring)),
            {},
        )

    def value(r: dict[str, Any], key: str) -> float:
        v = r.get(key)
        return math.inf if v is None else float(v)

    best = {}
    for paradigm in PARADIGMS:
        scored = [r for r in rows if r["paradigm"] == paradigm and r["scoring"] == "all" and r["hr_mae_bpm"]]
        best[paradigm] = min(scored, key=lambda r: r["hr_mae_bpm"])["algorithm"] if scored else None
    active, proximity = row("active", "activevital", "all"), row("proximity", "activevital", "all")
    gated = {p: row(p, "activevital", "gated") for p in ("static", "active")}
    ours_control = [c for c in control if c["algorithm"] == "activevital"]
    return {
        "active_all_hr_mae_le_2_0_bpm": value(active, "hr_mae_bpm") <= 2.0,
        "active_all_bi_mae_le_0_12_s": value(active, "bi_mae_s") <= 0.12,
        "gated_coverage_ge_85pct_static_active": all(
            value(g, "coverage") != math.inf and g["coverage"] >= 0.85 for g in gated.values()
        ),
        "gated_hr_mae_le_1_2_bpm_static_active": all(value(g, "hr_mae_bpm") <= 1.2 for g in gated.values()),
        "ours_best_hr_every_paradigm": all(b == "activevital" for b in best.values()),
        "proximity_hr_mae_ge_2x_active": value(proximity, "hr_mae_bpm") >= 2.0 * value(active, "hr_mae_bpm"),
        "heart_free_pass_le_10pct": bool(ours_control)
        and all(c["pass_rate"] is not None and c["pass_rate"] <= 0.10 for c in ours_control),
        "statistics_br_mae_le_0_26": (statistics["br"]["mae"] or math.inf) <= 0.26,
        "statistics_hr_p95_le_4_65": (statistics["hr"]["p95"] or math.inf) <= 4.65,
        "best_hr_algorithm": best,
        **(_shown(paired) if paired is not None else {}),
    }


def _shown(paired: list[dict[str, Any]]) -> dict[str, Any]:
    not_shown = {
        p: [r["algorithm"] for r in paired if r["paradigm"] == p and not r["reference_lower_shown"]]
        for p in PARADIGMS
    }
    return {
        "ours_best_hr_shown": bool(paired) and not any(not_shown.values()),
        "ours_best_hr_not_shown_against": not_shown,
    }


def _f(v: float | None, digits: int = 2) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _ci(interval: list[float] | None) -> str:
    return "" if interval is None else f"[{_f(interval[0])}, {_f(interval[1])}] "


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{100 * v:.0f} %"


def markdown(
    rows: list[dict[str, Any]],
    statistics: dict[str, Any],
    control: list[dict[str, Any]] | None = None,
    fast_rows: list[dict[str, Any]] | None = None,
    paired: list[dict[str, Any]] | None = None,
) -> str:
    """Every-window table, ours against each chain paired, gated table with coverage, heart-free
    control, stress set, statistics."""
    lines = [
        "Every window scored (ungated); [lo, hi] = 95 % interval of the MAE over the subjects (bootstrap):",
        "",
        "| paradigm | algorithm | BI MAE [s] | BI RMSE [s] | HR MAE [bpm] | HR RMSE [bpm] | HR windows | BI intervals (missed/extra) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scoring"] == "all":
            lines.append(
                f"| {r['paradigm']} | {r['algorithm']} | {_f(r['bi_mae_s'])} {_ci(r.get('bi_mae_ci95_s'))}| "
                f"{_f(r['bi_rmse_s'])} | {_f(r['hr_mae_bpm'])} {_ci(r.get('hr_mae_ci95_bpm'))}| "
                f"{_f(r['hr_rmse_bpm'])} | {r['n']} | {r['bi_intervals']} ({r['bi_missed']}/{r['bi_extra']}) |"
            )
    if paired:
        lines += [
            "",
            "Ours against each other chain, every window, over the same subjects: the other's HR MAE "
            "minus ours, [lo, hi] = its 95 % interval (paired bootstrap over subjects; above zero: ours "
            "shown lower), and the subjects whose own MAE is lower with ours:",
            "",
            "| paradigm | against | HR MAE difference [bpm] | ours lower on | shown |",
            "|---|---|---|---|---|",
        ]
        for r in paired:
            lo, hi = r["hr_mae_difference_ci95_bpm"]
            lines.append(
                f"| {r['paradigm']} | ours vs {r['algorithm']} | {r['hr_mae_difference_bpm']:+.2f} [{lo:+.2f}, {hi:+.2f}] | "
                f"{r['reference_lower_subjects']}/{r['subjects']} | {'yes' if r['reference_lower_shown'] else 'no'} |"
            )
    lines += [
        "",
        "Gated (each method's own quality gate; coverage = share of windows scored):",
        "",
        "| paradigm | algorithm | HR MAE [bpm] | HR coverage | BI MAE [s] | BI intervals |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        if r["scoring"] == "gated":
            lines.append(
                f"| {r['paradigm']} | {r['algorithm']} | {_f(r['hr_mae_bpm'])} | "
                f"{r['n']}/{r['windows']} ({_pct(r['coverage'])}) | {_f(r['bi_mae_s'])} | {r['bi_intervals']} |"
            )
    if control:
        lines += [
            "",
            "Heart-free control (the same subjects, heart removed; static every window, active from the "
            "first hold): windows passing each gate",
            "",
            "| paradigm | algorithm | passed | pass rate | quality P90 [dB] |",
            "|---|---|---|---|---|",
        ]
        for c in control:
            lines.append(
                f"| {c['paradigm']} | {c['algorithm']} | {c['passed']}/{c['windows']} | "
                f"{_pct(c['pass_rate'])} | {_f(c['quality_p90_db'], 1)} |"
            )
    if fast_rows:
        lines += [
            "",
            "Fast-breathing stress set (20-26 /min), every window scored, no target:",
            "",
            "| paradigm | algorithm | BI MAE [s] | HR MAE [bpm] | HR windows |",
            "|---|---|---|---|---|",
        ]
        for r in fast_rows:
            lines.append(
                f"| {r['paradigm']} | {r['algorithm']} | {_f(r['bi_mae_s'])} | {_f(r['hr_mae_bpm'])} | {r['n']} |"
            )
    lines += [
        "",
        f"| {statistics['recordings']} recordings x {STATS_RECORD_S:g} s ({statistics['scored']} with three "
        f"true breaths or more, each of them scored; {statistics['valid']} pass the gate) | MAE | RMSE | P95 |",
        "|---|---|---|---|",
    ]
    for name, unit in (("br", "/min"), ("hr", "bpm")):
        e = statistics[name]
        lines.append(f"| {name.upper()} [{unit}] | {_f(e['mae'])} | {_f(e['rmse'])} | {_f(e['p95'])} |")
    return "\n".join(lines)


def _figures(
    results: list[dict[str, Any]],
    stats: list[dict[str, Any]],
    out_dir: Path,
    paired: list[dict[str, Any]] | None = None,
    seeds: dict[str, Any] | None = None,
) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []

    # Figure 7 in spirit: estimates against truth per window, one panel per paradigm (our method).
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.6), sharey=True)
    for ax, paradigm in zip(axes, PARADIGMS, strict=True):
        r = next(x for x in results if x["paradigm"] == paradigm and x["algorithm"] == "activevital")
        truths = r["truths"]
        ts = np.array([t.header.stamp_ns for t in truths]) / 1e9
        ax.plot(ts, [t.hr_bpm for t in truths], color="0.6", lw=1, label="true instantaneous HR")
        est = r["estimates"]
        ax.plot(
            [e.header.stamp_ns / 1e9 for e in est if e.hr_ungated_bpm],
            [e.hr_ungated_bpm for e in est if e.hr_ungated_bpm],
            "o",
            ms=3,
            mfc="none",
            label="every window (ungated)",
        )
        ax.plot(
            [e.header.stamp_ns / 1e9 for e in est if e.hr_bpm],
            [e.hr_bpm for e in est if e.hr_bpm],
            "o",
            ms=3,
            label="windows the gate trusts",
        )
        ax.set_title(f"{paradigm} (subject {r['subject']})")
        ax.set_xlabel("time [s]")
    axes[0].set_ylabel("HR [bpm]")
    axes[0].legend(fontsize=7)
    seed_text = f", seed {seeds['subjects']}" if seeds and "subjects" in seeds else ""
    fig.suptitle(f"SIMULATED{seed_text}: HR estimates against truth per window")
    fig.tight_layout()
    paths.append(out_dir / "fig7_hr_windows.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    # Figure 9 in spirit: the statistics table's error histogram and CDF.
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for name, color in (("hr", "C3"), ("br", "C0")):
        errors = np.sort(
            [
                abs(s[f"{name}_bpm"] - s[f"true_{name}_bpm"])
                for s in stats
                if s[f"{name}_bpm"] is not None and s[f"true_{name}_bpm"]
            ]
        )
        if errors.size:
            axes[0].hist(errors, bins=12, alpha=0.6, color=color, label=name.upper())
            axes[1].plot(errors, np.arange(1, errors.size + 1) / errors.size, color=color, label=name.upper())
    for ax in axes:
        ax.set_xlabel("absolute error [HR: bpm, BR: /min]")
    axes[0].set_ylabel("recordings")
    axes[1].set_ylabel("CDF")
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:  # no valid recording, nothing to label
            ax.legend()
    with_reference = sum(1 for s in stats if s["true_br_bpm"] is not None)
    seed_text = f", seed {seeds['statistics']}" if seeds and "statistics" in seeds else ""
    fig.suptitle(
        f"SIMULATED{seed_text}: {len(stats)} recordings x {STATS_RECORD_S:g} s, active paradigm, our method\n"
        f"each recording's first window from the sensing pose ({with_reference} with a breathing reference)"
    )
    fig.tight_layout()
    paths.append(out_dir / "fig9_error_distribution.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)

    if paired:
        paths.append(_figure_paired(paired, out_dir, seeds or {}))
    paths.append(_figure5(results, out_dir))
    return paths


def _figure_paired(paired: list[dict[str, Any]], out_dir: Path, seeds: dict[str, Any]) -> Path:
    """Each other chain's every-window HR MAE minus ours with its paired 95 % interval, per paradigm: a
    bar right of zero that does not touch it is a chain ours is shown to beat."""
    import matplotlib.pyplot as plt

    paradigms = [p for p in PARADIGMS if any(r["paradigm"] == p for r in paired)]
    fig, axes = plt.subplots(
        1, len(paradigms), figsize=(4.2 * len(paradigms), 3.2), sharey=True, squeeze=False
    )
    for ax, paradigm in zip(axes[0], paradigms, strict=True):
        chosen = [r for r in paired if r["paradigm"] == paradigm]
        y = np.arange(len(chosen))
        diff = np.array([r["hr_mae_difference_bpm"] for r in chosen])
        lo = np.array([r["hr_mae_difference_ci95_bpm"][0] for r in chosen])
        hi = np.array([r["hr_mae_difference_ci95_bpm"][1] for r in chosen])
        colors = ["C2" if r["reference_lower_shown"] else "0.5" for r in chosen]
        ax.hlines(y, lo, hi, colors=colors, lw=2)
        ax.scatter(diff, y, c=colors, zorder=3)
        ax.axvline(0.0, color="k", lw=0.8)
        ax.set_yticks(y, [r["algorithm"] for r in chosen])
        ax.invert_yaxis()
        ax.set_title(paradigm)
        ax.set_xlabel("HR MAE, theirs minus ours [bpm]")
    fig.suptitle(
        f"SIMULATED, seed {seeds.get('subjects', '?')}: every window, paired over the same subjects "
        "(95 % bootstrap; green: ours shown lower)",
        fontsize=9,
    )
    fig.tight_layout()
    path = out_dir / "fig_paired_differences.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def figure5_data(rec: Recording, estimate: VitalsEstimate) -> dict[str, Any]:
    """The refined slow-time phase of one window (the chain's own steps: range FFT at the chest bin,
    unwrap, first difference, Hampel) and its magnitude spectrum, for the figure."""
    from activevital.services.vitals.dsp.hampel import hampel
    from activevital.services.vitals.dsp.phase import phase_difference, unwrapped_phase
    from activevital.services.vitals.dsp.range import range_profile
    from activevital.services.vitals.dsp.spectrum import magnitude_spectrum

    frames = [
        f for f in rec.frames if estimate.window_start_ns <= f.header.stamp_ns <= estimate.window_end_ns
    ]
    profiles = np.stack([range_profile(f.adc[0]) for f in frames])
    phase = unwrapped_phase(profiles[:, estimate.range_bin])
    refined, _ = hampel(phase_difference(phase), 6, 3.0)
    fs = rec.config.frame_rate_hz
    freqs, mag = magnitude_spectrum(refined, fs, 4096)
    keep = freqs <= 2.5
    return {
        "t_s": (np.arange(refined.size) / fs).tolist(),
        "refined_phase_rad": refined.tolist(),
        "freqs_hz": freqs[keep].tolist(),
        "spectrum": mag[keep].tolist(),
        "br_bpm": estimate.br_bpm,
        "hr_bpm": estimate.hr_bpm,
        "end_s": estimate.header.stamp_ns / 1e9,
    }


def _figure5(results: list[dict[str, Any]], out_dir: Path) -> Path:
    """Figure 5 in spirit: the refined phase of one active window and its spectrum, peaks marked."""
    import matplotlib.pyplot as plt

    path = out_dir / "fig5_phase_spectrum.png"
    data = next((r["figure5"] for r in results if r.get("figure5")), None)
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.4))
    if data is not None:
        axes[0].plot(data["t_s"], data["refined_phase_rad"], lw=0.8)
        axes[0].set_xlabel("time in window [s]")
        axes[0].set_ylabel("refined phase difference [rad]")
        axes[0].set_title(f"active, window ending {data['end_s']:.0f} s")
        axes[1].plot(data["freqs_hz"], data["spectrum"], lw=0.9)
        marks = [
            ("respiration", data["br_bpm"], "C0"),
            ("2nd harmonic", 2 * data["br_bpm"] if data["br_bpm"] else None, "C2"),
            ("heart", data["hr_bpm"], "C3"),
        ]
        for label, bpm, color in marks:
            if bpm:
                axes[1].axvline(bpm / 60.0, color=color, ls="--", lw=1, label=f"{label} {bpm / 60:.2f} Hz")
        axes[1].set_xlabel("frequency [Hz]")
        axes[1].set_ylabel("|FFT|")
        axes[1].legend(fontsize=7)
    fig.suptitle("SIMULATED: refined phase and its spectrum (our method)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------------------------------
# `activevital bench tables` (see activevital.benchmarks.bench)


def add_run_arguments(
    parser,
    *,
    subjects: int,
    seed: int | tuple[int, ...],
    seed_help: str,
    duration_s: float | None = None,
    repeatable_seed: bool = False,
) -> None:
    """``--subjects``, ``--seed``, ``--workers`` and (with ``duration_s``) ``--duration`` of a seeded run.

    The shared options of the evaluation benchmarks (``validate-sim``, ``gates``, ``sim-ablation``,
    ``breath-harmonics``); :func:`check_run_arguments` refuses values outside their ranges. With
    ``repeatable_seed`` ``--seed`` may be given several times and parses to a list (``None`` when absent:
    the caller's default is ``seed``).
    """
    parser.add_argument("--subjects", type=int, default=subjects, help=f"subjects (default {subjects})")
    if repeatable_seed:
        shown = " ".join(map(str, seed)) if isinstance(seed, tuple) else str(seed)
        parser.add_argument(
            "--seed", type=int, action="append", help=f"{seed_help}; repeat to pool seeds (default {shown})"
        )
    else:
        parser.add_argument("--seed", type=int, default=seed, help=f"{seed_help} (default {seed})")
    parser.add_argument("--workers", type=int, default=1, help="processes in parallel (default 1)")
    if duration_s is not None:
        parser.add_argument(
            "--duration", type=float, default=duration_s, help=f"[s] measured per recording ({duration_s:g})"
        )


def check_run_arguments(args, what: str) -> None:
    """Refuse ``--subjects``/``--workers`` below 1 and a non-positive ``--duration``, naming ``what``."""
    from activevital.common.errors import ConfigError

    if args.subjects < 1 or args.workers < 1 or getattr(args, "duration", 1.0) <= 0:
        duration = ", --duration positive" if hasattr(args, "duration") else ""
        raise ConfigError(f"{what}: --subjects and --workers must be >= 1{duration}")


def add_arguments(parser) -> None:
    """The options of ``activevital bench tables``."""
    parser.add_argument("--subjects", type=int, help=f"seeded random subjects (default {DEFAULT_SUBJECTS})")
    parser.add_argument(
        "--seed",
        type=int,
        default=REPORT_SEED,
        help=f"seed of the subject draw (default {REPORT_SEED}, a report seed; tune on 1000-1999)",
    )
    parser.add_argument("--workers", type=int, default=1, help="processes in parallel (default 1)")
    parser.add_argument(
        "--duration",
        type=float,
        default=DEFAULT_DURATION_S,
        help=f"[s] per recording (default {DEFAULT_DURATION_S:g})",
    )
    parser.add_argument(
        "--stats-recordings",
        type=int,
        default=STATS_RECORDINGS,
        help=f"recordings of the statistics table, 0 skips it (default {STATS_RECORDINGS})",
    )
    parser.add_argument(
        "--fast-subjects",
        type=int,
        default=FAST_SUBJECTS,
        help=f"subjects of the fast-breathing stress set, 0 skips it (default {FAST_SUBJECTS})",
    )
    parser.add_argument("--no-heart-free", action="store_true", help="skip the heart-free control")
    parser.add_argument(
        "--out", type=Path, default=Path("runs/bench"), help="folder of the figures and markdown"
    )


def run_benchmark(args) -> dict[str, Any]:
    """``activevital bench tables``: :func:`run_tables` with the parsed options."""
    from activevital.common.errors import ConfigError

    if (args.subjects is not None and args.subjects < 1) or args.workers < 1 or args.duration <= 0:
        raise ConfigError("bench tables: --subjects and --workers must be >= 1, --duration positive")
    if args.stats_recordings < 0 or args.fast_subjects < 0:
        raise ConfigError("bench tables: --stats-recordings and --fast-subjects must be >= 0")
    return run_tables(
        subjects=args.subjects,
        seed=args.seed,
        workers=args.workers,
        out_dir=args.out,
        duration_s=args.duration,
        stats_recordings=args.stats_recordings,
        fast_subjects=args.fast_subjects,
        heart_free_control=not args.no_heart_free,
    )
