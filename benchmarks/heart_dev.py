"""Development check of variants of our heart branch, on development seeds, by the paper's protocol.

Each subject of ``random_scenarios(subjects, seed)`` is simulated in each paradigm exactly as
``activevital bench tables`` simulates it (``evaluation.tables``: the same draw, geometry, closed loop
and measurement start), and our chain runs through the pipeline once per variant: ``as is`` and every
``--variant``, a comma-separated list of ``ActiveVital`` fields ``NAME=JSON`` (for example
``gain_window_s=0``, the heart branch before the moving-RMS gain). Every one of the 16 windows from the
sensing pose is scored (``score_paper_protocol``, no gate; a window without HR scores 30 bpm as there).
Only every-window figures are printed: the HR gate in force was calibrated for ``as is``.

Report seeds (>= 5000) are refused. Prints one JSON object (SIMULATED, with the seed and the subjects);
progress goes to stderr.

Usage::

    python -m activevital.benchmarks.heart_dev --seed 1900 --subjects 12 --workers 2 --variant gain_window_s=0
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing
import sys
import time
from typing import Any

import numpy as np

from activevital.evaluation import tables
from activevital.evaluation.protocol import score_paper_protocol
from activevital.evaluation.seeds import DEVELOPMENT_SEEDS
from activevital.services.vitals.algorithms import ActiveVital
from activevital.sim.scenario import random_scenarios

AS_IS = "as is"


def _top_level_items(text: str) -> list[str]:
    """``text`` split at the commas outside JSON brackets (``a=[0.8, 4.0],b=1`` gives two items)."""
    items, depth, start = [], 0, 0
    for i, char in enumerate(text):
        depth += {"[": 1, "{": 1, "]": -1, "}": -1}.get(char, 0)
        if char == "," and depth == 0:
            items.append(text[start:i])
            start = i + 1
    return [*items, text[start:]]


def parse_variant(text: str) -> dict[str, Any]:
    """``NAME=JSON[,NAME=JSON...]`` as field overrides of :class:`ActiveVital`; a clear error otherwise."""
    fields = {f.name for f in dataclasses.fields(ActiveVital)} - {"params", "name"}
    out: dict[str, Any] = {}
    for item in _top_level_items(text):
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or name not in fields:
            raise ValueError(f"variant {text!r}: {name!r} is not NAME=JSON with NAME one of {sorted(fields)}")
        try:
            out[name] = json.loads(value)
        except json.JSONDecodeError:
            raise ValueError(f"variant {text!r}: {value!r} is not JSON") from None
    return out


def _subject(args: tuple[int, int, int, str, dict[str, dict[str, Any]]]) -> dict[str, Any]:
    seed, subjects, index, paradigm, variants = args
    scenario = random_scenarios(subjects, seed, duration_s=75.0 + tables.ALIGN_BUDGET_S)[index]
    subject = tables.static_scenario(scenario) if paradigm == "static" else tables.turned_scenario(scenario)
    rec = tables.simulate(subject, paradigm, 75.0 if paradigm == "static" else 75.0 + tables.ALIGN_BUDGET_S)
    start = tables.measurement_start_s(rec)
    errors = {}
    for label, overrides in variants.items():
        chain = ActiveVital(**overrides)
        estimates = tables.run_chain(rec, "activevital", variant=chain)
        errors[label] = score_paper_protocol(estimates, rec.truths, start_s=start)["hr_errors_bpm"]
    return {"paradigm": paradigm, "subject": index, "errors": errors}


def run(
    seed: int,
    subjects: int,
    paradigms: list[str],
    variants: dict[str, dict[str, Any]],
    workers: int = 1,
    only: list[int] | None = None,
) -> dict[str, Any]:
    """Every-window HR MAE of each variant per paradigm, with each subject's MAE beside it.

    ``only`` restricts the run to those subject indices of the draw (the draw itself stays that of
    ``subjects``)."""
    if seed not in DEVELOPMENT_SEEDS:
        raise ValueError(
            f"seed {seed} is not a development seed ({DEVELOPMENT_SEEDS.start}-{DEVELOPMENT_SEEDS.stop - 1})"
        )
    variants = {AS_IS: {}, **variants}
    indices = list(range(subjects)) if only is None else only
    if any(not 0 <= i < subjects for i in indices):
        raise ValueError(f"--only {indices}: subjects are 0-{subjects - 1}")
    jobs = [(seed, subjects, i, p, variants) for p in paradigms for i in indices]
    began = time.monotonic()
    results = []
    with multiprocessing.get_context("fork").Pool(max(1, workers)) as pool:
        for k, result in enumerate(pool.imap(_subject, jobs), 1):
            results.append(result)
            print(
                f"heart_dev: {k}/{len(jobs)} recordings ({time.monotonic() - began:.0f} s)", file=sys.stderr
            )
    rows = []
    for paradigm in paradigms:
        mine = [r for r in results if r["paradigm"] == paradigm]
        for label in variants:
            per = [float(np.mean(np.abs(r["errors"][label]))) for r in mine]
            pooled = [abs(e) for r in mine for e in r["errors"][label]]
            rows.append(
                {
                    "paradigm": paradigm,
                    "variant": label,
                    "overrides": variants[label],
                    "hr_mae_all_bpm": round(float(np.mean(pooled)), 2),
                    "windows": len(pooled),
                    "subjects_over_5_bpm": sum(p > 5.0 for p in per),
                    "per_subject_mae_bpm": [round(p, 1) for p in per],
                }
            )
    return {
        "benchmark": "heart_dev",
        "simulated": True,
        "seeds": {"subjects": seed, "set": "development"},
        "subjects": subjects,
        "only": only,
        "duration_s": 75.0,
        "scoring": "all",
        "rows": rows,
        "seconds": round(time.monotonic() - began, 1),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="heart_dev", description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=1000, help="a development seed (1000-1999)")
    parser.add_argument("--subjects", type=int, default=12)
    parser.add_argument("--paradigms", nargs="+", default=["static", "active"], choices=tables.PARADIGMS)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument(
        "--variant", action="append", default=[], help="ActiveVital fields NAME=JSON[,NAME=JSON] (repeatable)"
    )
    parser.add_argument("--only", type=int, nargs="+", help="only these subject indices of the draw")
    a = parser.parse_args(argv)
    try:
        variants = {v: parse_variant(v) for v in a.variant}
        print(json.dumps(run(a.seed, a.subjects, a.paradigms, variants, a.workers, a.only)))
    except ValueError as error:
        print(f"heart_dev: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
