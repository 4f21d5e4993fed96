"""``activevital bench apnea``: does the apnea alarm come for a held breath, and only then? (SIMULATED)

For each subject of a seed's draw (:func:`~activevital.sim.scenario.random_scenarios`) and each paradigm
(static: the fixed radar 1 m in front of the subject; active: the subject turned away and the arm
aligned, as ``bench tables`` simulates them), two recordings: one in which the subject holds its breath
for :data:`HOLD_S` from :data:`HOLD_AT_S` into the measurement (``subject.apneas``), and the same
recording without the hold (the control). Each runs through the vitals pipeline (``--algorithm``, ours
by default) and the alarm core (:class:`~activevital.services.vitals.alarms.AlarmMonitor`, default
settings: apnea after 20 s without a breath) frame by frame, as the vitals service drives them.

Scored per recording with a hold, against the simulator's breath peaks:

- the threshold: the last true breath peak before the hold plus ``apnea_s``, when the alarm is due;
- detected: an apnea alarm raised from the hold's start to :data:`LATE_S` after its end; its latency is
  the raise minus the threshold (negative: before it, the last breath missed);
- false alarms: an apnea raised before the hold starts, or at all in the control recording;
- holds with motion: a window ending in the hold flagged with body motion (the bench's subjects move
  0.5-2 times a minute), which pauses the apnea clock, so that a hold may end before the alarm is due;
- breaths counted in the hold: the breaths the alarm core accepted (a reported peak with a breath's
  excursion) from 1 s after the last true breath to the hold's end, what keeps the alarm from coming.

Nothing is tuned here: the command measures the alarm as it is, on the seed it is given (a report
seed by default, the draw ``bench tables`` reports on).

``--out DIR`` (default ``runs/bench``) also gets ``fig_apnea_holds.png`` (where matplotlib is installed): one line per hold recording,
around the hold, with the true breaths, the breaths the alarm core counted, the windows flagged with
body motion, when the alarm was due and when it came, so that a missed or late hold shows why.
"""

from __future__ import annotations

import importlib.util
import time
from pathlib import Path
from typing import Any

import numpy as np

from activevital.common.errors import ConfigError
from activevital.common.messages import AlarmKind
from activevital.evaluation.protocol import _truth_series
from activevital.evaluation.seeds import REPORT_SEED, seed_set
from activevital.evaluation.tables import (
    ALIGN_BUDGET_S,
    _pool_map,
    _with,
    add_run_arguments,
    check_run_arguments,
    environment,
    pipeline_outputs,
    simulate,
    static_scenario,
    turned_scenario,
)
from activevital.services.vitals import algorithms
from activevital.services.vitals.alarms import AlarmMonitor, AlarmSettings
from activevital.sim.scenario import Scenario, random_scenarios

HOLD_AT_S = 40.0
"""[s] into the measurement (after the arm's alignment budget in active) the breath hold starts."""
HOLD_S = 30.0
"""[s] length of the breath hold (longer than the 20 s apnea threshold)."""
AFTER_S = 10.0
"""[s] recorded after the hold ends."""
LATE_S = 20.0
"""[s] after the hold's end an alarm still counts as this hold's."""
DEFAULT_SUBJECTS = 12
PARADIGMS = ("static", "active")
_NS = 1_000_000_000
_APNEA_S = AlarmSettings().apnea_s
"""[s] the alarm core's default apnea threshold, which the bench runs with."""


def hold_start_s(paradigm: str) -> float:
    """[s] simulated time the hold starts at: :data:`HOLD_AT_S` into the measurement, which starts after
    :data:`~activevital.evaluation.tables.ALIGN_BUDGET_S` at the latest in active."""
    return HOLD_AT_S + (ALIGN_BUDGET_S if paradigm == "active" else 0.0)


def recording_s(paradigm: str) -> float:
    """[s] simulated length of each recording."""
    return hold_start_s(paradigm) + HOLD_S + AFTER_S


def placed(scenario: Scenario, paradigm: str, hold: bool) -> Scenario:
    """``scenario`` as the paradigm sees it, with (``hold``) or without the breath hold."""
    subject = static_scenario(scenario) if paradigm == "static" else turned_scenario(scenario)
    apneas = [{"start_s": hold_start_s(paradigm), "duration_s": HOLD_S}] if hold else []
    return _with(subject, subject={"apneas": apneas})


def run_alarm(rec, algorithm: str) -> tuple[list[float], list[float], list[float]]:
    """The vitals pipeline and the alarm core over ``rec``, frame by frame: the sensor times [s] of every
    apnea raised, of every breath the alarm core counted (a peak the pipeline reported, once, with a
    breath's excursion: ``AlarmSettings.breath_min_fraction``) and the end of every window flagged with
    body motion (which pauses the apnea clock: such a window neither shows nor rules out a breath)."""
    monitor = AlarmMonitor(AlarmSettings())
    raised: list[float] = []
    moving: list[float] = []
    for frame, results in pipeline_outputs(rec, algorithm):
        events = []
        for estimate, waveform in results:
            events += monitor.on_window(estimate, waveform)
            if estimate.motion:
                moving.append(estimate.header.stamp_ns / _NS)
        stamp = frame.header.stamp_ns
        events += monitor.on_frame(stamp, frame.frame_index, wall_ns=stamp)
        raised += [
            e.header.stamp_ns / _NS for e in events if e.kind == AlarmKind.APNEA and e.event == "raised"
        ]
    return raised, [p / _NS for p in monitor.new_breaths(None)], moving


def _task(args: tuple[Scenario, str, str]) -> dict[str, Any]:
    scenario, paradigm, algorithm = args
    out: dict[str, Any] = {"paradigm": paradigm, "subject": scenario.name}
    start, end = hold_start_s(paradigm), hold_start_s(paradigm) + HOLD_S
    for hold in (True, False):
        rec = simulate(placed(scenario, paradigm, hold), paradigm, recording_s(paradigm))
        raised, counted, moving = run_alarm(rec, algorithm)
        if not hold:
            out.update(control_alarms=len(raised), control_alarms_s=raised, control_s=recording_s(paradigm))
            continue
        breaths = _truth_series(rec.truths)[4]
        before = breaths[breaths < start]
        last = float(before[-1]) if before.size else start
        threshold = last + _APNEA_S
        mine = [t for t in raised if start <= t <= end + LATE_S]
        held = [p for p in counted if last + 1.0 < p <= end]
        near = (start - 25.0, end + AFTER_S)
        out.update(
            true_breaths_s=[float(b) for b in breaths if near[0] <= b <= near[1]],
            counted_breaths_s=[float(p) for p in counted if near[0] <= p <= near[1]],
            motion_windows_s=[float(t) for t in moving if near[0] <= t <= near[1]],
        )
        out.update(
            threshold_s=threshold,
            detected=bool(mine),
            latency_s=(mine[0] - threshold) if mine else None,
            early_alarms=sum(1 for t in raised if t < start),
            alarms_s=raised,
            hold_s=[start, end],
            breaths_in_hold=len(held),
            breaths_in_hold_s=held,
            motion_windows_in_hold=sum(1 for t in moving if start < t <= end),
        )
    return out


def run_apnea(
    subjects: int = DEFAULT_SUBJECTS,
    seed: int = REPORT_SEED,
    workers: int = 1,
    algorithm: str = "activevital",
    out_dir: Path | None = None,
) -> dict[str, Any]:
    """Run the benchmark; the JSON object ``activevital bench apnea`` prints.

    Raises
    ------
    ConfigError
        For an unknown algorithm.
    """
    if algorithm not in algorithms.names():
        raise ConfigError(f"bench apnea: unknown algorithm {algorithm!r}; choose from {algorithms.names()}")
    started = time.monotonic()
    longest = max(recording_s(p) for p in PARADIGMS)
    scenarios = random_scenarios(subjects, seed, duration_s=longest)
    tasks = [(s, p, algorithm) for p in PARADIGMS for s in scenarios]
    results = _pool_map(_task, tasks, workers, "apnea")
    rows = []
    for paradigm in PARADIGMS:
        mine = [r for r in results if r["paradigm"] == paradigm]
        latencies = [r["latency_s"] for r in mine if r["detected"]]
        control_h = sum(r["control_s"] for r in mine) / 3600.0
        rows.append(
            {
                "paradigm": paradigm,
                "holds": len(mine),
                "detected": sum(r["detected"] for r in mine),
                "detection_rate": sum(r["detected"] for r in mine) / len(mine),
                "latency_median_s": float(np.median(latencies)) if latencies else None,
                "latency_max_s": float(np.max(latencies)) if latencies else None,
                "breaths_counted_in_holds": sum(r["breaths_in_hold"] for r in mine),
                "holds_with_motion": sum(r["motion_windows_in_hold"] > 0 for r in mine),
                "missed_holds_with_motion": sum(
                    r["motion_windows_in_hold"] > 0 for r in mine if not r["detected"]
                ),
                "false_alarms_before_hold": sum(r["early_alarms"] for r in mine),
                "false_alarms_in_controls": sum(r["control_alarms"] for r in mine),
                "control_hours": round(control_h, 3),
            }
        )
    result = {
        "benchmark": "apnea",
        "simulated": True,
        "algorithm": algorithm,
        "seed": seed,
        "seeds": {"subjects": seed, "set": seed_set(seed)},
        "subjects": subjects,
        "hold": {"at_s_into_measurement": HOLD_AT_S, "duration_s": HOLD_S, "apnea_s": _APNEA_S},
        "rows": rows,
        "recordings": results,
        "markdown": markdown(rows),
        "seconds": round(time.monotonic() - started, 1),
        "environment": environment(),
    }
    result["figures"] = []
    # matplotlib is in the dev extra only, as for ``bench tables``
    if out_dir is not None and importlib.util.find_spec("matplotlib") is not None:
        result["figures"] = [str(figure(results, seed, out_dir))]
    return result


_MARKS = (
    ("true_breaths_s", 0.18, "|", 60, "0.55"),
    ("counted_breaths_s", -0.05, "o", 14, "C0"),
    ("motion_windows_s", -0.28, "s", 6, "C1"),
)
"""(field, offset from the line, marker, size, colour) of each kind of time ``figure`` draws."""


def figure(recordings: list[dict[str, Any]], seed: int, out_dir: Path) -> Path:
    """``fig_apnea_holds.png`` under ``out_dir``: each hold recording on its own line, time from its
    hold's start; true breaths (grey), breaths the alarm core counted (blue), ends of windows flagged
    with body motion (orange), the hold (shaded), when the alarm was due (black) and came (red)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    paradigms = [p for p in PARADIGMS if any(r["paradigm"] == p for r in recordings)]
    fig, axes = plt.subplots(
        1,
        len(paradigms),
        figsize=(
            6.0 * len(paradigms),
            0.45 * max(sum(r["paradigm"] == p for r in recordings) for p in paradigms) + 1.6,
        ),
        sharex=True,
        squeeze=False,
    )
    for ax, paradigm in zip(axes[0], paradigms, strict=True):
        mine = [r for r in recordings if r["paradigm"] == paradigm]
        for row, r in enumerate(mine):
            start, end = r["hold_s"]
            ax.axvspan(0.0, end - start, color="0.93", zorder=0)
            for key, offset, marker, size, color in _MARKS:
                times = _since(start, r[key])
                ax.scatter(times, [row + offset] * len(times), marker=marker, s=size, c=color)
            ax.plot([r["threshold_s"] - start] * 2, [row - 0.4, row + 0.4], c="k", lw=1)
            raised = [t - start for t in r["alarms_s"]]
            ax.scatter(raised, [row] * len(raised), marker="v", s=50, c="C3", zorder=4)
            if not r["detected"]:
                ax.text(end - start + AFTER_S, row, " missed", va="center", fontsize=7, color="C3")
        ax.set_yticks(range(len(mine)), [r["subject"].rsplit("-", 1)[-1] for r in mine])
        ax.set_ylim(len(mine) - 0.5, -0.5)
        ax.set_xlabel("time from the hold's start [s]")
        ax.set_ylabel("subject")
        ax.set_title(paradigm)
    handles = [
        plt.Line2D([], [], ls="", marker="|", c="0.55", ms=9, label="true breath"),
        plt.Line2D([], [], ls="", marker="o", c="C0", ms=4, label="breath counted"),
        plt.Line2D([], [], ls="", marker="s", c="C1", ms=3, label="window flagged motion (its end)"),
        plt.Line2D([], [], c="k", lw=1, label="alarm due (last true breath + apnea_s)"),
        plt.Line2D([], [], ls="", marker="v", c="C3", ms=7, label="apnea raised"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.suptitle(
        f"SIMULATED, seed {seed}: each subject holds its breath for {HOLD_S:g} s (shaded)", fontsize=9
    )
    fig.tight_layout(rect=(0, 0.06, 1, 0.97))
    path = out_dir / "fig_apnea_holds.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _since(origin: float, times: list[float]) -> list[float]:
    return [t - origin for t in times]


def markdown(rows: list[dict[str, Any]]) -> str:
    """One line per paradigm: holds detected, latency, breaths counted in the holds, false alarms."""
    lines = [
        "| paradigm | holds detected | latency median / max [s] | missed holds with body motion |"
        " breaths counted in the holds | false alarms (before the hold / control recordings) |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        latency = (
            "-"
            if r["latency_median_s"] is None
            else f"{r['latency_median_s']:.1f} / {r['latency_max_s']:.1f}"
        )
        lines.append(
            f"| {r['paradigm']} | {r['detected']} of {r['holds']} | {latency} |"
            f" {r['missed_holds_with_motion']} of {r['holds'] - r['detected']} | {r['breaths_counted_in_holds']} |"
            f" {r['false_alarms_before_hold']} / {r['false_alarms_in_controls']}"
            f" ({r['control_hours'] * 60:.0f} min) |"
        )
    return "\n".join(lines)


def add_arguments(parser) -> None:
    """The options of ``activevital bench apnea``."""
    add_run_arguments(
        parser,
        subjects=DEFAULT_SUBJECTS,
        seed=REPORT_SEED,
        seed_help="seed of the subject draw (a report seed by default; nothing is tuned here)",
    )
    parser.add_argument(
        "--algorithm", default="activevital", metavar="NAME", help="vitals algorithm (default activevital)"
    )
    parser.add_argument(
        "--out", type=Path, default=Path("runs/bench"), help="folder of the figure (fig_apnea_holds.png)"
    )


def run_benchmark(args) -> dict[str, Any]:
    """``activevital bench apnea`` with the parsed options."""
    check_run_arguments(args, "bench apnea")
    return run_apnea(args.subjects, args.seed, args.workers, args.algorithm, args.out)
