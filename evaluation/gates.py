"""``activevital bench gates``: each algorithm's HR gate from heart-free control windows (development seeds).

The gate rule of :data:`activevital.services.vitals.quality.HR_QUALITY_THRESHOLDS`: simulate the
subjects with every cardiac motion removed (``heart.present = false``), static and active, run every
algorithm over the measurement span (from the first hold in active), and take the 90th percentile of
each algorithm's HR quality over every window of each paradigm; the higher of the two, rounded up to
0.1 dB, is the gate, so that at most 10 % of heart-free windows pass in either paradigm. (Until the
fourteenth report run the two paradigms were pooled: the static 90th percentile sat above the pooled
one, and the report's static heart-free control passed 12.5 % of its windows under it.) 16 subjects:
with 8, the static 90th percentile of our chain moved by 1.2 dB between development seeds 1000 and
1100. The JSON prints, per algorithm, the pooled, static and active 90th percentiles, the proposed
threshold, the one in force and the pass rate of the one in force, pooled and per paradigm.

Only development seeds are accepted: a gate read off report data would flatter every figure after it.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from activevital.evaluation.seeds import GATE_SEED, require_development, seed_set
from activevital.evaluation.tables import (
    _pool_map,
    add_run_arguments,
    check_run_arguments,
    heart_free,
    measurement_start_s,
    run_chain,
    simulate,
    static_scenario,
    turned_scenario,
)
from activevital.services.vitals import algorithms
from activevital.services.vitals.quality import HR_QUALITY_THRESHOLDS
from activevital.sim.scenario import random_scenarios

DEFAULT_SUBJECTS = 16
DEFAULT_DURATION_S = 75.0
ACTIVE_EXTRA_S = 8.0
PERCENTILE = 90.0


def _task(args: tuple[Any, int, str, float, list[str]]) -> dict[str, Any]:
    scenario, _, paradigm, duration_s, names = args
    base = static_scenario(scenario) if paradigm == "static" else turned_scenario(scenario)
    length = duration_s if paradigm == "static" else duration_s + ACTIVE_EXTRA_S
    rec = simulate(heart_free(base), paradigm, length)
    start = measurement_start_s(rec)
    qualities: dict[str, list[float | None]] = {}
    for name in names:
        measured = [e for e in run_chain(rec, name) if e.window_start_ns / 1e9 >= start - 1e-6]
        qualities[name] = [e.hr_quality_db for e in measured]
    return {"paradigm": paradigm, "qualities": qualities}


def _p90(values: list[float]) -> float | None:
    return float(np.percentile(values, PERCENTILE)) if values else None


def _pass_rate(qualities: list[float | None], threshold: float | None) -> float | None:
    """Share of the windows whose quality reaches ``threshold`` (a window without one fails)."""
    if not qualities:
        return None
    return sum(1 for q in qualities if threshold is not None and q is not None and q >= threshold) / len(
        qualities
    )


def run_gates(
    subjects: int = DEFAULT_SUBJECTS,
    seed: int = GATE_SEED,
    workers: int = 1,
    duration_s: float = DEFAULT_DURATION_S,
    names: list[str] | None = None,
) -> dict[str, Any]:
    """The calibration; returns the JSON object the command prints.

    Raises
    ------
    ConfigError
        For a seed outside the development set or an unknown algorithm.
    """
    require_development(seed, "bench gates (a gate calibration)")
    chosen = names or algorithms.names()
    for name in chosen:
        algorithms.get(name)  # an unknown name is a ConfigError naming the valid ones
    started = time.monotonic()
    scenarios = random_scenarios(subjects, seed, duration_s=duration_s + ACTIVE_EXTRA_S)
    tasks = [
        (s, seed + i, paradigm, duration_s, chosen)
        for i, s in enumerate(scenarios)
        for paradigm in ("static", "active")
    ]
    results = _pool_map(_task, tasks, workers, "gates")
    rows = []
    for name in chosen:
        per = {
            p: [q for r in results if r["paradigm"] == p for q in r["qualities"][name]]
            for p in ("static", "active")
        }
        every = per["static"] + per["active"]
        p90 = {p: _p90([q for q in per[p] if q is not None]) for p in per}
        highest = max((v for v in p90.values() if v is not None), default=None)
        in_force = HR_QUALITY_THRESHOLDS.get(name)
        rows.append(
            {
                "algorithm": name,
                "windows": len(every),
                "p90_pooled_db": _p90([q for q in every if q is not None]),
                "p90_static_db": p90["static"],
                "p90_active_db": p90["active"],
                "proposed_db": math.ceil(highest * 10.0 - 1e-9) / 10.0 if highest is not None else None,
                "in_force_db": in_force,
                "pass_rate_in_force": _pass_rate(every, in_force),
                "pass_rate_in_force_static": _pass_rate(per["static"], in_force),
                "pass_rate_in_force_active": _pass_rate(per["active"], in_force),
            }
        )
    return {
        "benchmark": "gates",
        "simulated": True,
        "seed": seed,
        "seeds": {"subjects": seed, "set": seed_set(seed)},
        "subjects": subjects,
        "duration_s": duration_s,
        "rule": f"the higher of the static and the active {PERCENTILE:g}th percentile of heart-free HR quality, "
        "rounded up to 0.1 dB",
        "rows": rows,
        "seconds": round(time.monotonic() - started, 1),
    }


def add_arguments(parser) -> None:
    """The options of ``activevital bench gates``."""
    add_run_arguments(
        parser,
        subjects=DEFAULT_SUBJECTS,
        seed=GATE_SEED,
        seed_help="seed of the subject draw, a development seed",
        duration_s=DEFAULT_DURATION_S,
    )
    parser.add_argument(
        "--algorithm",
        action="append",
        dest="names",
        metavar="NAME",
        help="calibrate only this algorithm (repeatable; default all)",
    )


def run_benchmark(args) -> dict[str, Any]:
    """``activevital bench gates`` with the parsed options."""
    check_run_arguments(args, "bench gates")
    return run_gates(args.subjects, args.seed, args.workers, args.duration, args.names)
