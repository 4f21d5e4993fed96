"""``activevital bench gates``: each algorithm's HR gates from heart-free control windows (development seeds).

The gate rule of :data:`activevital.services.vitals.quality.HR_QUALITY_THRESHOLDS` (a radar on a fixed
mount) and :data:`~activevital.services.vitals.quality.HR_QUALITY_THRESHOLDS_ON_ARM` (a radar on the
arm): simulate the subjects with every cardiac motion removed (``heart.present = false``), static (the
fixed mount) and active (the arm, from its first hold), run every algorithm over the measurement span,
and take, per rate band (:data:`~activevital.services.vitals.quality.HR_GATE_RATE_EDGES_BPM`), the
90th percentile of each algorithm's HR quality over the windows of each paradigm whose HR fell in the
band (never more than :data:`BAND_FLOOR_BELOW_DB` below the one over every band), rounded up to 0.1 dB:
the static ones are the fixed mount's gates, the active ones the arm's, so that at most 10 % of
heart-free windows pass in any band of either paradigm. The pipeline knows which
gate holds from the arm states it is handed (a fixed mount publishes none) and the window's HR.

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
fresh draw of that size shows around the pooled percentile. Until the twenty-second report run one gate
served every rate: a heart-free window finds its period mostly at 55-80 bpm, so that gate failed fast
hearts to keep out slow noise (the quality module says more).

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
from activevital.services.vitals.quality import (
    HR_GATE_RATE_EDGES_BPM,
    HR_QUALITY_THRESHOLDS,
    HR_QUALITY_THRESHOLDS_ON_ARM,
    hr_rate_band,
)
from activevital.sim.scenario import random_scenarios

DEFAULT_SUBJECTS = 16
DEFAULT_DURATION_S = 75.0
ACTIVE_EXTRA_S = 8.0
PERCENTILE = 90.0


MIN_BAND_WINDOWS = 20
"""[-] a rate band with fewer heart-free windows (with a quality) takes the percentile over every band: a
90th percentile of a handful says nothing."""

BAND_FLOOR_BELOW_DB = 3.0
"""[dB] no band's gate lies further below the gate over every band. A band that heart-free windows
seldom reach (ours from 80 bpm on: 2 % of them) has a low 90th percentile, and what then passes there
is not a heart-free window but a heart read at a multiple of its rate (a 55 bpm heart read at 1.5
times is an 82 bpm window), which no heart-free window resembles. Chosen on development seeds 1000,
1100, 1800, 1900, 1910 and 1920, each seed scored under the gates of the other five (docs/results.md)."""

Window = tuple[float | None, float | None]
"""(HR quality [dB], HR [bpm]) of one heart-free window; either is None when the chain gave none."""


def _task(args: tuple[Any, int, str, float, list[str]]) -> dict[str, Any]:
    scenario, _, paradigm, duration_s, names = args
    base = static_scenario(scenario) if paradigm == "static" else turned_scenario(scenario)
    length = duration_s if paradigm == "static" else duration_s + ACTIVE_EXTRA_S
    rec = simulate(heart_free(base), paradigm, length)
    start = measurement_start_s(rec)
    windows: dict[str, list[Window]] = {}
    for name in names:
        measured = [e for e in run_chain(rec, name) if e.window_start_ns / 1e9 >= start - 1e-6]
        windows[name] = [
            (e.hr_quality_db, e.hr_ungated_bpm if e.hr_ungated_bpm is not None else e.hr_bpm)
            for e in measured
        ]
    return {"paradigm": paradigm, "windows": windows}


def _p90(values: list[float]) -> float | None:
    return float(np.percentile(values, PERCENTILE)) if values else None


def _round_up(value: float) -> float:
    """``value`` rounded up to 0.1 dB (a gate never lies below its percentile)."""
    return math.ceil(value * 10.0 - 1e-9) / 10.0


def _scored(windows: list[Window]) -> list[tuple[float, float]]:
    """The windows with both a quality and a rate (a window without either passes no gate)."""
    return [(q, hr) for q, hr in windows if q is not None and hr is not None]


def _by_band(windows: list[Window]) -> list[list[float]]:
    """The qualities of ``windows`` per rate band of :data:`HR_GATE_RATE_EDGES_BPM`."""
    bands: list[list[float]] = [[] for _ in range(len(HR_GATE_RATE_EDGES_BPM) + 1)]
    for q, hr in _scored(windows):
        bands[hr_rate_band(hr)].append(q)
    return bands


def _pass_rate(windows: list[Window], gates: Sequence[float] | None) -> float | None:
    """Share of the windows whose quality reaches the gate of their rate band (a window without a
    quality or a rate fails)."""
    if not windows:
        return None
    if gates is None:
        return 0.0
    return sum(1 for q, hr in _scored(windows) if q >= gates[hr_rate_band(hr)]) / len(windows)


def collect(
    subjects: int, seeds: list[int], workers: int, duration_s: float, names: list[str]
) -> list[dict[str, Any]]:
    """Every heart-free window's HR quality and HR (:data:`Window`): one entry per (seed, subject,
    paradigm), in that order."""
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


def _windows(
    results: list[dict[str, Any]], name: str, paradigm: str, seeds: Sequence[int] | None = None
) -> list[Window]:
    return [
        w
        for r in results
        if r["paradigm"] == paradigm and (seeds is None or r["seed"] in seeds)
        for w in r["windows"][name]
    ]


def _proposed(windows: list[Window]) -> list[float] | None:
    """One gate per rate band: the band's 90th percentile, or the one over every band where the band
    holds fewer than :data:`MIN_BAND_WINDOWS` windows, and never more than :data:`BAND_FLOOR_BELOW_DB`
    below the one over every band; rounded up to 0.1 dB. None without any quality."""
    every = _p90([q for q, _ in _scored(windows)])
    if every is None:
        return None
    gates = []
    for band in _by_band(windows):
        own = _p90(band) if len(band) >= MIN_BAND_WINDOWS else None
        gate = max(every if own is None else own, every - BAND_FLOOR_BELOW_DB)
        gates.append(_round_up(gate))
    return gates


def _row(results: list[dict[str, Any]], name: str, seeds: list[int]) -> dict[str, Any]:
    """One algorithm's percentiles, proposed gates and pass rates over ``results`` (every seed pooled)."""
    per = {p: _windows(results, name, p) for p in ("static", "active")}
    every = per["static"] + per["active"]
    fixed, arm = HR_QUALITY_THRESHOLDS.get(name), HR_QUALITY_THRESHOLDS_ON_ARM.get(name)
    static_rate, active_rate = _pass_rate(per["static"], fixed), _pass_rate(per["active"], arm)
    passed = [r * len(per[p]) for r, p in ((static_rate, "static"), (active_rate, "active")) if r is not None]
    row: dict[str, Any] = {
        "algorithm": name,
        "windows": len(every),
        "p90_pooled_db": _p90([q for q, _ in _scored(every)]),
        "p90_static_db": _p90([q for q, _ in _scored(per["static"])]),
        "p90_active_db": _p90([q for q, _ in _scored(per["active"])]),
        "windows_by_band_static": [len(b) for b in _by_band(per["static"])],
        "windows_by_band_active": [len(b) for b in _by_band(per["active"])],
        "p90_by_band_static_db": [_p90(b) for b in _by_band(per["static"])],
        "p90_by_band_active_db": [_p90(b) for b in _by_band(per["active"])],
        "proposed_fixed_db": _proposed(per["static"]),
        "proposed_arm_db": _proposed(per["active"]),
        "in_force_fixed_db": None if fixed is None else list(fixed),
        "in_force_arm_db": None if arm is None else list(arm),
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
                "fixed_db": (g_fixed := _proposed(_windows(results, name, "static", rest))),
                "arm_db": (g_arm := _proposed(_windows(results, name, "active", rest))),
                "pass_rate_static": _pass_rate(_windows(results, name, "static", [seed]), g_fixed),
                "pass_rate_active": _pass_rate(_windows(results, name, "active", [seed]), g_arm),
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
        "rule": f"per mount and rate band, the {PERCENTILE:g}th percentile of the HR quality of the heart-free "
        "windows whose HR fell in the band (the one over every band where a band holds "
        f"fewer than {MIN_BAND_WINDOWS}), at most {BAND_FLOOR_BELOW_DB:g} dB below the one over every band, "
        "rounded up to 0.1 dB: static for a fixed mount, active for the arm",
        "rate_edges_bpm": list(HR_GATE_RATE_EDGES_BPM),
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
