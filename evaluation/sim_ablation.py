"""``activevital bench sim-ablation``: what in the simulated chest moves the paper's heart-rate figure?

The simulator validation (:mod:`activevital.evaluation.validate_sim`) finds the paper-literal chains far
from the paper's real-subject errors. This diagnosis says why, on development seeds only: the same
subjects are simulated once as drawn and once per *variant* that removes or changes one model
(breathing, its shape, the cardiac 2nd harmonic, body motion, arms, the SNR, or all of them at once),
and each recording is scored by the paper's protocol (every window, no gate:
:func:`activevital.evaluation.protocol.score_paper_protocol`) for

- every paper-literal chain and ours, and
- four *readings* of the paper's heart-rate step (:class:`~activevital.services.vitals.algorithms.
  activevital_paper.ActiveVitalPaper`): the spectrum without or with a Hann taper (the paper writes
  none), weighted by magnitude (the formula) or by energy (the sentence before it).

A variant is a set of scenario overrides at dotted paths below ``subject`` or ``radar``; some values are
outside the documented literature ranges on purpose (they are probes, not parameters). The JSON has one
row per (variant, chain) with ``hr_mae_bpm``, ``n`` and ``coverage``; docs/results.md quotes its table.
"""

from __future__ import annotations

import math
import time
from typing import Any, Literal

import numpy as np

from activevital.common.errors import ConfigError
from activevital.evaluation.protocol import score_paper_protocol
from activevital.evaluation.seeds import require_development, seed_set
from activevital.evaluation.tables import (
    ALIGN_BUDGET_S,
    _pool_map,
    add_run_arguments,
    check_run_arguments,
    measurement_start_s,
    run_chain,
    simulate,
    static_scenario,
    turned_scenario,
)
from activevital.evaluation.validate_sim import PAPER_LITERAL
from activevital.services.vitals.algorithms.activevital_paper import ActiveVitalPaper
from activevital.sim.scenario import Scenario, random_scenarios

DEFAULT_SEED = 1000
DEFAULT_SUBJECTS = 6
DEFAULT_DURATION_S = 75.0

_QUIET_BODY = {
    "subject.random_movements_per_min": 0.0,
    "subject.movements": [],
    "subject.sway_mm": 0.0,
    "subject.sway_yaw_deg": 0.0,
}
VARIANTS: dict[str, tuple[str, dict[str, Any]]] = {
    "as drawn": ("the subjects as random_scenarios draws them", {}),
    "no breathing": ("breathing depth 0", {"subject.breathing.depth_mm": 0.0}),
    "sinusoidal breathing": (
        "every breath a raised cosine, as fast breathing already is",
        {"subject.breathing.sinusoidal_above_bpm": 2.1},
    ),
    "2nd cardiac harmonic -25 dB": (
        "below the documented -12..0 dB range",
        {"subject.heart.second_harmonic_db": -25.0},
    ),
    "quiet body": ("no random movements, no postural sway", _QUIET_BODY),
    "breath variability of Tobin 1988": (
        "breath intervals CV 0.21, breath depths CV 0.33: the means Tobin et al. measured at rest (65 "
        "subjects), where the simulator draws 0.05-0.12 and 0.1 (docs/simulator.md)",
        {"subject.breathing.rate_variability": 0.21, "subject.breathing.depth_variability": 0.33},
    ),
    "no arms": ("the upper arms removed as scatterers", {"subject.arms": False}),
    "SNR 30 dB": ("chest-bin SNR at 1 m raised from 20 to 30 dB", {"radar.snr_db": 30.0}),
    "heart only": (
        "no breathing, quiet body, no arms, 2nd harmonic -40 dB, no RSA or HRV",
        {
            **_QUIET_BODY,
            "subject.breathing.depth_mm": 0.0,
            "subject.arms": False,
            "subject.heart.second_harmonic_db": -40.0,
            "subject.heart.rsa_bpm": 0.0,
            "subject.heart.hrv_sdnn_ms": 0.0,
        },
    ),
    "heart only, arm still": (
        "heart only, and the arm without its tracking jitter (static has none: a fixed mount)",
        {
            **_QUIET_BODY,
            "subject.breathing.depth_mm": 0.0,
            "subject.arms": False,
            "subject.heart.second_harmonic_db": -40.0,
            "subject.heart.rsa_bpm": 0.0,
            "subject.heart.hrv_sdnn_ms": 0.0,
            "arm.jitter_mm": 0.0,
        },
    ),
    "no IMU": (
        "the radar board without its accelerometer (our heart branch keeps the arm's jitter)",
        {"radar.imu_noise_ug_rthz": None},
    ),
    "heart only, no IMU": (
        "heart only, the radar board without its accelerometer",
        {
            **_QUIET_BODY,
            "subject.breathing.depth_mm": 0.0,
            "subject.arms": False,
            "subject.heart.second_harmonic_db": -40.0,
            "subject.heart.rsa_bpm": 0.0,
            "subject.heart.hrv_sdnn_ms": 0.0,
            "radar.imu_noise_ug_rthz": None,
        },
    ),
    "heart only + breathing": (
        "heart only with the subject's own breathing back",
        {
            **_QUIET_BODY,
            "subject.arms": False,
            "subject.heart.second_harmonic_db": -40.0,
            "subject.heart.rsa_bpm": 0.0,
            "subject.heart.hrv_sdnn_ms": 0.0,
        },
    ),
}
"""name -> (what it changes, overrides at dotted scenario paths)."""

READINGS: dict[str, ActiveVitalPaper] = {
    "paper as written (boxcar, magnitude)": ActiveVitalPaper(),
    "paper, Hann, magnitude": ActiveVitalPaper(window="hann"),
    "paper, boxcar, energy": ActiveVitalPaper(weighting="energy"),
    "paper, Hann, energy": ActiveVitalPaper(window="hann", weighting="energy"),
}
"""Readings of the paper's heart-rate step, run in place of ``activevital-paper``."""


def apply_overrides(scenario: Scenario, overrides: dict[str, Any]) -> Scenario:
    """``scenario`` with each dotted path (``subject.heart.rsa_bpm``) set, validated again.

    Raises
    ------
    ConfigError
        For a path that does not exist in the scenario or a value the scenario model refuses.
    """
    data = scenario.model_dump()
    for path, value in overrides.items():
        node = data
        *parents, leaf = path.split(".")
        for key in parents:
            if not isinstance(node.get(key), dict):
                raise ConfigError(f"sim-ablation: no scenario section {path!r}")
            node = node[key]
        if leaf not in node:
            raise ConfigError(f"sim-ablation: no scenario field {path!r}")
        node[leaf] = value
    try:
        return Scenario.model_validate(data)
    except ValueError as error:
        raise ConfigError(f"sim-ablation: {error}") from None


def _task(args: tuple[Scenario, int, str, str, float]) -> list[dict[str, Any]]:
    scenario, _, variant, paradigm, duration_s = args
    base = static_scenario(scenario) if paradigm == "static" else turned_scenario(scenario)
    subject = apply_overrides(base, VARIANTS[variant][1])
    length = duration_s if paradigm == "static" else duration_s + ALIGN_BUDGET_S
    rec = simulate(subject, paradigm, length)
    start_s = measurement_start_s(rec)
    chains: list[tuple[str, str, ActiveVitalPaper | None]] = [
        (name, name, None) for name in (*PAPER_LITERAL, "activevital")
    ]
    chains += [(label, "activevital-paper", reading) for label, reading in READINGS.items()]
    out = []
    for label, name, reading in chains:
        scored = score_paper_protocol(run_chain(rec, name, variant=reading), rec.truths, start_s=start_s)
        out.append(
            {
                "variant": variant,
                "chain": label,
                "errors": [abs(e) for e in scored["hr_errors_bpm"]],
                "windows": scored["hr_windows"],
            }
        )
    return out


def run_ablation(
    subjects: int = DEFAULT_SUBJECTS,
    seed: int = DEFAULT_SEED,
    workers: int = 1,
    variants: list[str] | None = None,
    paradigm: Literal["static", "active"] = "static",
    duration_s: float = DEFAULT_DURATION_S,
) -> dict[str, Any]:
    """Run the diagnosis; returns the JSON object the command prints.

    Raises
    ------
    ConfigError
        For a seed outside the development set, an unknown variant or paradigm.
    """
    require_development(seed, "bench sim-ablation (a diagnosis)")
    chosen = variants if variants else list(VARIANTS)
    unknown = [v for v in chosen if v not in VARIANTS]
    if unknown:
        raise ConfigError(f"bench sim-ablation: unknown variant(s) {unknown}; choose from {list(VARIANTS)}")
    if paradigm not in ("static", "active"):
        raise ConfigError(f"bench sim-ablation: --paradigm must be static or active, got {paradigm!r}")
    started = time.monotonic()
    scenarios = random_scenarios(subjects, seed, duration_s=duration_s + ALIGN_BUDGET_S)
    tasks = [(s, seed + i, v, paradigm, duration_s) for v in chosen for i, s in enumerate(scenarios)]
    pieces = [r for batch in _pool_map(_task, tasks, workers, "sim-ablation") for r in batch]
    rows = []
    for variant in chosen:
        for chain in dict.fromkeys(p["chain"] for p in pieces):
            mine = [p for p in pieces if p["variant"] == variant and p["chain"] == chain]
            errors = [e for p in mine for e in p["errors"]]
            windows = sum(p["windows"] for p in mine)
            rows.append(
                {
                    "variant": variant,
                    "chain": chain,
                    "hr_mae_bpm": float(np.mean(errors)) if errors else None,
                    "n": len(errors),
                    "coverage": len(errors) / windows if windows else math.nan,
                }
            )
    return {
        "benchmark": "sim-ablation",
        "simulated": True,
        "paradigm": paradigm,
        "seed": seed,
        "seeds": {"subjects": seed, "set": seed_set(seed)},
        "subjects": subjects,
        "duration_s": duration_s,
        "protocol": "paper: every window scored, no gate; HR 16 x 20 s windows",
        "variants": {name: VARIANTS[name][0] for name in chosen},
        "rows": rows,
        "markdown": markdown(rows, chosen),
        "seconds": round(time.monotonic() - started, 1),
    }


def markdown(rows: list[dict[str, Any]], variants: list[str]) -> str:
    """HR MAE over every window, one row per variant, one column per chain."""
    chains = list(dict.fromkeys(r["chain"] for r in rows))
    cell = {(r["variant"], r["chain"]): r["hr_mae_bpm"] for r in rows}
    lines = ["| variant | " + " | ".join(chains) + " |", "|---|" + "---|" * len(chains)]
    for v in variants:
        values = [cell.get((v, c)) for c in chains]
        lines.append(f"| {v} | " + " | ".join("-" if x is None else f"{x:.2f}" for x in values) + " |")
    return "\n".join(lines)


def add_arguments(parser) -> None:
    """The options of ``activevital bench sim-ablation``."""
    add_run_arguments(
        parser,
        subjects=DEFAULT_SUBJECTS,
        seed=DEFAULT_SEED,
        seed_help="seed of the subject draw, a development seed",
        duration_s=DEFAULT_DURATION_S,
    )
    parser.add_argument(
        "--variant",
        action="append",
        dest="variants",
        metavar="NAME",
        help="run only this variant (repeatable; default all): " + ", ".join(VARIANTS),
    )
    parser.add_argument("--paradigm", default="static", choices=("static", "active"), help="default static")


def run_benchmark(args) -> dict[str, Any]:
    """``activevital bench sim-ablation`` with the parsed options."""
    check_run_arguments(args, "bench sim-ablation")
    return run_ablation(args.subjects, args.seed, args.workers, args.variants, args.paradigm, args.duration)
