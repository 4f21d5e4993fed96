"""``activevital bench``: the benchmarks, each printing one JSON object (figures beside baselines).

- ``tables``: the paper's Tables 2-4 on seeded simulated subjects (three paradigms x five algorithms,
  and the 30-recording statistics table), with a markdown table and figures;
- ``align``: the closed-loop alignment figures over seeded random starts;
- ``perf``: speed of the codec, the simulator and the vitals chain, each beside its baseline;
- ``codec``: the codec against base64 JSON and the raw-bytes floor;
- ``soak`` / ``scaling``: the reliability runs (options after the name go to them).

All results come from the simulator and say so, with the seed that produces them.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from activevital.common.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


def _emit(result: dict[str, Any], json_output: bool) -> None:
    if json_output:
        print(json.dumps(result))
    else:
        print(json.dumps(result, indent=2))


def _script(name: str, args: list[str]) -> dict[str, Any]:
    path = REPO / "bench" / name
    if not path.is_file():
        raise ConfigError(
            f"{path} not found: `activevital bench perf` runs the bench/ scripts of a source checkout"
        )
    out = subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise ConfigError(f"{path.name} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def run_bench(
    what: str,
    subjects: int | None = None,
    seed: int = 0,
    workers: int = 1,
    json_output: bool = False,
    out_dir: Path = Path("runs/bench"),
    rest: list[str] | None = None,
) -> int:
    """Run one benchmark and print its JSON."""
    rest = list(rest or [])
    if "--json" in rest:  # `activevital bench NAME --json`: the flag after the name lands in rest
        rest.remove("--json")
        json_output = True
    if what == "codec":
        from activevital.evaluation.codec_bench import run

        _emit(run(), json_output)
    elif what == "perf":
        from activevital.evaluation.codec_bench import run

        result = {"benchmark": "perf", "threads": 1, "codec": run()}
        result["simulator"] = _script("sim_perf.py", [])
        result["vitals_chain"] = _script("vitals_perf.py", [])
        _emit(result, json_output)
    elif what == "align":
        from activevital.evaluation.alignment import main as align_main

        # Arguments of the alignment benchmark: [n_starts [seed [paradigm]]].
        align_main([str(subjects or 20), str(seed), *rest])
    elif what == "tables":
        from activevital.evaluation.tables import run_tables

        _emit(run_tables(subjects=subjects, seed=seed, workers=workers, out_dir=out_dir), json_output)
    elif what == "soak":
        from activevital.evaluation.soak import main as soak_main

        soak_main(rest)  # prints its one JSON object itself
    elif what == "scaling":
        from activevital.evaluation.scaling import main as scaling_main

        scaling_main(rest)  # prints its one JSON object itself
    else:
        raise ConfigError(f"unknown benchmark {what!r}")
    return 0
