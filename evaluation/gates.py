"""``activevital bench gates``: each algorithm's HR gates from heart-free control windows (development seeds).

The gate rule of :data:`activevital.services.vitals.quality.HR_QUALITY_THRESHOLDS` (a radar on a fixed
mount) and :data:`~activevital.services.vitals.quality.HR_QUALITY_THRESHOLDS_ON_ARM` (a radar on the
arm): simulate the subjects with every cardiac motion removed (``heart.present = false``), static (the
fixed mount) and active (the arm, from its first hold), run every algorithm over the measurement span,
and take the 90th percentile of each algorithm's HR quality over every window of each paradigm,
rounded up to 0.1 dB: the static one is the fixed mount's gate, the active one the arm's, so that at
most 10 % of heart-free windows pass in either paradigm. The pipeline knows which gate holds from the
arm states it is handed (a fixed mount publishes none).

Until the fourteenth report run both paradigms were pooled (the static 90th percentile sat above the
pooled one, and the report's static heart-free control passed 12.5 % of its windows under it); from
then until the eighteenth the higher of the two served both mounts, and on the arm, where heart-free
windows look less periodic (the arm's residual jitter), it passed 1-2 % of them and failed true heart
windows with them (docs/results.md). 16 subjects per seed: with 8, the static 90th percentile of our
chain moved by 1.2 dB between development seeds 1000 and 1100. From the nineteenth report run the
default pools six seeds (:data:`~activevital.evaluation.seeds.GATE_SEEDS`, 96 subjects): a gate from
one seed's 16 passed up to 21 % of another seed's heart-free windows. The JSON prints, per algorithm,
the pooled, static and active 90th percentiles, the proposed gates, the ones in force and the pass
rates of the ones in force, per paradigm (each under its mount's gate) and pooled; with several seeds
also each seed's pass rates under the gates proposed from the others (``held_out``), the spread a
fresh draw of that size shows around the pooled percentile.

Only development seeds are accepted: a gate read off report data would flatter every figure after it.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from typing import Any

import numpy as np

from activevital.common.errors import ConfigError
from activevital.evaluation.seeds import GATE_SEEDS, require_development, seed_set
from activevital.evaluation.tables import (
    _pool_map,
    add_run_arguments,
    check_run_arguments,
    environment,
    heart_free,
    measurement_start_s,
    run_chain,
    simulate,
    static_scenario,
    turned_scenario,
)
from activevital.services.vitals import algorithms
from activevital.services.vitals.quality import HR_QUALITY_THRESHOLDS, HR_QUALITY_THRESHOLDS_ON_ARM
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


def _rounded_up(value: float | None) -> float | None:
    return math.ceil(value * 10.0 - 1e-9) / 10.0 if value is not None else None


def _pass_rate(qualities: list[float | None], threshold: float | None) -> float | None:
    """Share of the windows whose quality reaches ``threshold`` (a window without one fails)."""
    if not qualities:
        return None
    return sum(1 for q in qualities if threshold is not None and q is not None and q >= threshold) / len(
        qualities
    )


def collect(
    subjects: int, seeds: list[int], workers: int, duration_s: float, names: list[str]
) -> list[dict[str, Any]]:
    """Every heart-free window's HR quality: one entry per (seed, subject, paradigm), in that order."""
    tasks = []
    for seed in seeds:
        scenarios = random_scenarios(subjects, seed, duration_s=duration_s + ACTIVE_EXTRA_S)
        tasks += [
            (s, seed + i, paradigm, duration_s, names)
            for i, s in enumerate(scenarios)
            for paradigm in ("static", "active")
        ]
    results = _pool_map(_task, tasks, workers, "gates")
    per_seed = len(tasks) // len(seeds)
    return [dict(r, seed=seeds[k // per_seed]) for k, r in enumerate(results)]


def _qualities(
    results: list[dict[str, Any]], name: str, paradigm: str, seeds: Sequence[int] | None = None
) -> list[float | None]:
    return [
        q
        for r in results
        if r["paradigm"] == paradigm and (seeds is None or r["seed"] in seeds)
        for q in r["qualities"][name]
    ]


def _proposed(qualities: list[float | None]) -> float | None:
    return _rounded_up(_p90([q for q in qualities if q is not None]))


def _row(results: list[dict[str, Any]], name: str, seeds: list[int]) -> dict[str, Any]:
    """One algorithm's percentiles, proposed gates and pass rates over ``results`` (every seed pooled)."""
    per = {p: _qualities(results, name, p) for p in ("static", "active")}
    every = per["static"] + per["active"]
    p90 = {p: _p90([q for q in per[p] if q is not None]) for p in per}
    fixed, arm = HR_QUALITY_THRESHOLDS.get(name), HR_QUALITY_THRESHOLDS_ON_ARM.get(name)
    static_rate, active_rate = _pass_rate(per["static"], fixed), _pass_rate(per["active"], arm)
    passed = [r * len(per[p]) for r, p in ((static_rate, "static"), (active_rate, "active")) if r is not None]
    row: dict[str, Any] = {
        "algorithm": name,
        "windows": len(every),
        "p90_pooled_db": _p90([q for q in every if q is not None]),
        "p90_static_db": p90["static"],
        "p90_active_db": p90["active"],
        "proposed_fixed_db": _proposed(per["static"]),
        "proposed_arm_db": _proposed(per["active"]),
        "in_force_fixed_db": fixed,
        "in_force_arm_db": arm,
        "pass_rate_in_force": sum(passed) / len(every) if every and len(passed) == 2 else None,
        "pass_rate_in_force_static": static_rate,
        "pass_rate_in_force_active": active_rate,
    }
    if len(seeds) > 1:
        # How far a gate carries to a draw it was not set on: each seed's heart-free windows under the
        # gates proposed from the other seeds alone.
        held_out = {}
        for seed in seeds:
            rest = [s for s in seeds if s != seed]
            held_out[str(seed)] = {
                "fixed_db": (g_fixed := _proposed(_qualities(results, name, "static", rest))),
                "arm_db": (g_arm := _proposed(_qualities(results, name, "active", rest))),
                "pass_rate_static": _pass_rate(_qualities(results, name, "static", [seed]), g_fixed),
                "pass_rate_active": _pass_rate(_qualities(results, name, "active", [seed]), g_arm),
            }
        row["held_out"] = held_out
        row["held_out_worst_pass_rate"] = max(
            max(h["pass_rate_static"] or 0.0, h["pass_rate_active"] or 0.0) for h in held_out.values()
        )
    return row


def run_gates(
    subjects: int = DEFAULT_SUBJECTS,
    seed: int | Sequence[int] = GATE_SEEDS,
    workers: int = 1,
    duration_s: float = DEFAULT_DURATION_S,
    names: list[str] | None = None,
) -> dict[str, Any]:
    """The calibration over one development seed's subjects, or several seeds' pooled (by default
    :data:`~activevital.evaluation.seeds.GATE_SEEDS`, as the command); the JSON it prints.

    With several seeds each row also says, per seed, what share of that seed's heart-free windows the
    gates proposed from the other seeds pass (``held_out``), and the worst of those shares.

    Raises
    ------
    ConfigError
        For a seed outside the development set, a repeated seed or an unknown algorithm.
    """
    seeds = [seed] if isinstance(seed, int) else list(seed)
    if len(set(seeds)) != len(seeds) or not seeds:
        raise ConfigError(f"bench gates: each --seed once, got {seeds}")
    for s in seeds:
        require_development(s, "bench gates (a gate calibration)")
    chosen = names or algorithms.names()
    for name in chosen:
        algorithms.get(name)  # an unknown name is a ConfigError naming the valid ones
    started = time.monotonic()
    results = collect(subjects, seeds, workers, duration_s, chosen)
    return {
        "benchmark": "gates",
        "simulated": True,
        "seed": seeds[0] if len(seeds) == 1 else seeds,
        "seeds": {"subjects": seeds[0] if len(seeds) == 1 else seeds, "set": seed_set(seeds[0])},
        "subjects": subjects,
        "subjects_pooled": subjects * len(seeds),
        "duration_s": duration_s,
        "rule": f"per mount, the {PERCENTILE:g}th percentile of heart-free HR quality rounded up to 0.1 dB: "
        "static for a fixed mount, active for the arm",
        "rows": [_row(results, name, seeds) for name in chosen],
        "seconds": round(time.monotonic() - started, 1),
        "environment": environment(),
    }


def add_arguments(parser) -> None:
    """The options of ``activevital bench gates``."""
    add_run_arguments(
        parser,
        subjects=DEFAULT_SUBJECTS,
        seed=GATE_SEEDS,
        seed_help="seed of the subject draw, a development seed",
        duration_s=DEFAULT_DURATION_S,
        repeatable_seed=True,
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
    return run_gates(args.subjects, args.seed or list(GATE_SEEDS), args.workers, args.duration, args.names)
