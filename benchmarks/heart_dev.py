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

With ``--cache DIR`` each recording's scored windows are kept as what our chain was handed (the
arguments of :meth:`ActiveVital.estimate`, one ``.npz`` per subject and paradigm, with each window's
reference HR), and a later run replays its variants from them without simulating: seconds instead of
minutes per seed. An entry is simulated again when any source of the package outside
``services/vitals/algorithms/`` changed since it was written (the simulator, the pipeline and the
bench decide what the chain is handed; the chain's own code is what a variant changes). Replayed and
simulated runs score alike: every window, 30 bpm for a window without HR (``score_paper_protocol``).

Usage::

    python -m activevital.benchmarks.heart_dev --seed 1900 --subjects 12 --workers 2 --variant gain_window_s=0
    python -m activevital.benchmarks.heart_dev --seed 1900 --cache /tmp/heart-dev --variant peak_fraction=0.6
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import multiprocessing
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from activevital.evaluation import tables
from activevital.evaluation.protocol import MISSING_HR_ERROR_BPM, hr_scored_windows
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


_OPTIONAL_INPUTS = ("bin_signal", "neighbour_signals", "stamps_ns", "ego_toward_m", "mount_toward_m")


class _Recorder(ActiveVital):
    """Our chain as is, keeping the arguments of every :meth:`estimate` call, in call order."""

    def __init__(self) -> None:
        super().__init__()
        self.calls: list[dict[str, Any]] = []

    def estimate(self, phase: np.ndarray, fs_hz: float, wavelength_m: float, **inputs: Any):  # type: ignore[override]
        result = super().estimate(phase, fs_hz, wavelength_m, **inputs)
        kept = {k: np.array(v, copy=True) for k, v in inputs.items() if v is not None}
        self.calls.append({"phase": phase.copy(), "fs_hz": fs_hz, "wavelength_m": wavelength_m, **kept})
        return result


def sources_digest() -> str:
    """SHA-256 of the package's sources outside ``services/vitals/algorithms/`` (what a cache entry needs)."""
    root = Path(tables.__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        rel = path.relative_to(root).as_posix()
        if rel.startswith("services/vitals/algorithms/"):
            continue
        digest.update(rel.encode() + b"\0" + path.read_bytes() + b"\0")
    return digest.hexdigest()


def _capture(seed: int, subjects: int, index: int, paradigm: str) -> list[dict[str, Any]]:
    """Simulate one subject as ``bench tables`` does; the scored windows' chain inputs and references."""
    scenario = random_scenarios(subjects, seed, duration_s=75.0 + tables.ALIGN_BUDGET_S)[index]
    subject = tables.static_scenario(scenario) if paradigm == "static" else tables.turned_scenario(scenario)
    rec = tables.simulate(subject, paradigm, 75.0 if paradigm == "static" else 75.0 + tables.ALIGN_BUDGET_S)
    recorder = _Recorder()
    estimates = tables.run_chain(rec, "activevital", variant=recorder)
    if len(estimates) != len(recorder.calls):
        raise RuntimeError(f"{len(estimates)} estimates from {len(recorder.calls)} chain calls: not one each")
    call_of = {id(e): c for e, c in zip(estimates, recorder.calls, strict=True)}
    scored = hr_scored_windows(estimates, rec.truths, start_s=tables.measurement_start_s(rec))
    return [{**call_of[id(e)], "ref_bpm": ref} for e, ref in scored]


def _save(path: Path, windows: list[dict[str, Any]], digest: str) -> None:
    arrays: dict[str, np.ndarray] = {"digest": np.array(digest), "count": np.array(len(windows))}
    for i, window in enumerate(windows):
        for key, value in window.items():
            arrays[f"{i}/{key}"] = np.asarray(value)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial.npz")
    np.savez(partial, allow_pickle=False, **arrays)
    partial.replace(path)  # a run stopped halfway leaves no half-written entry


def _load(path: Path, digest: str) -> list[dict[str, Any]] | None:
    """The cached windows, or None when the entry is missing, unreadable or from other sources."""
    try:
        with np.load(path, allow_pickle=False) as data:
            if str(data["digest"]) != digest:
                return None
            windows: list[dict[str, Any]] = [{} for _ in range(int(data["count"]))]
            for key in data.files:
                if "/" in key:
                    i, name = key.split("/", 1)
                    value = data[key]
                    windows[int(i)][name] = value.item() if value.ndim == 0 else value
    except (OSError, KeyError, ValueError):
        return None
    return windows


def _hr_error(chain: ActiveVital, window: dict[str, Any]) -> float:
    inputs = {k: window[k] for k in _OPTIONAL_INPUTS if k in window}
    hr = chain.estimate(window["phase"], window["fs_hz"], window["wavelength_m"], **inputs).hr_bpm
    return MISSING_HR_ERROR_BPM if hr is None else hr - window["ref_bpm"]


def _subject(args: tuple[int, int, int, str, dict[str, dict[str, Any]], str | None, str]) -> dict[str, Any]:
    seed, subjects, index, paradigm, variants, cache, digest = args
    windows = None
    if cache is not None:
        path = Path(cache) / f"heart-dev-{seed}-{subjects}-{paradigm}-{index}.npz"
        windows = _load(path, digest)
    replayed = windows is not None
    if windows is None:
        windows = _capture(seed, subjects, index, paradigm)
        if cache is not None:
            _save(path, windows, digest)
    errors = {}
    for label, overrides in variants.items():
        chain = ActiveVital(**overrides)
        errors[label] = [_hr_error(chain, w) for w in windows]
    return {"paradigm": paradigm, "subject": index, "errors": errors, "replayed": replayed}


def run(
    seed: int,
    subjects: int,
    paradigms: list[str],
    variants: dict[str, dict[str, Any]],
    workers: int = 1,
    only: list[int] | None = None,
    cache: str | Path | None = None,
) -> dict[str, Any]:
    """Every-window HR MAE of each variant per paradigm, with each subject's MAE beside it.

    ``only`` restricts the run to those subject indices of the draw (the draw itself stays that of
    ``subjects``); ``cache`` is the folder of captured windows (module docstring)."""
    if seed not in DEVELOPMENT_SEEDS:
        raise ValueError(
            f"seed {seed} is not a development seed ({DEVELOPMENT_SEEDS.start}-{DEVELOPMENT_SEEDS.stop - 1})"
        )
    variants = {AS_IS: {}, **variants}
    indices = list(range(subjects)) if only is None else only
    if any(not 0 <= i < subjects for i in indices):
        raise ValueError(f"--only {indices}: subjects are 0-{subjects - 1}")
    folder = None if cache is None else str(cache)
    digest = sources_digest() if folder is not None else ""  # once per run, not per recording
    jobs = [(seed, subjects, i, p, variants, folder, digest) for p in paradigms for i in indices]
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
        "cache": folder,
        "replayed": sum(r["replayed"] for r in results),
        "recordings": len(results),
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
    parser.add_argument(
        "--cache", metavar="DIR", help="keep each recording's chain inputs here and replay them on later runs"
    )
    a = parser.parse_args(argv)
    try:
        variants = {v: parse_variant(v) for v in a.variant}
        print(json.dumps(run(a.seed, a.subjects, a.paradigms, variants, a.workers, a.only, a.cache)))
    except ValueError as error:
        print(f"heart_dev: error: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
