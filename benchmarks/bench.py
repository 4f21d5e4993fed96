"""``activevital bench NAME``: the benchmarks, each printing one JSON object (figures beside baselines).

Every benchmark is one line of :data:`BENCHMARKS`: its name, the module that implements it and a help
line. The module declares its own options and its run function:

- ``add_arguments(parser)``: the benchmark's options on its own ``argparse`` parser (``--json`` is
  added for every benchmark);
- ``run_benchmark(args) -> dict``: run with the parsed options and return the JSON object, which the
  command prints (one line with ``--json``, indented otherwise). Bad options raise ``ConfigError``.

The command imports a benchmark's module only when that benchmark is asked for (or its ``--help``), so
``activevital bench --help`` stays fast. All results come from the simulator and say so, with the seed
that produces them.
"""

from __future__ import annotations

import argparse
import importlib
import json
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from activevital.common.errors import ConfigError

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Benchmark:
    """One benchmark: ``activevital bench NAME`` runs ``MODULE.run_benchmark`` with ``MODULE``'s options."""

    name: str
    module: str
    help: str


BENCHMARKS: list[Benchmark] = [
    Benchmark(
        "tables", "activevital.evaluation.tables", "the paper's Tables 2-4 on seeded simulated subjects"
    ),
    Benchmark(
        "validate-sim",
        "activevital.evaluation.validate_sim",
        "the simulator against the paper's real-subject table (paper-literal chains)",
    ),
    Benchmark(
        "gates",
        "activevital.evaluation.gates",
        "each algorithm's HR gate from heart-free control windows (development seeds)",
    ),
    Benchmark(
        "sim-ablation",
        "activevital.evaluation.sim_ablation",
        "which simulated model moves the paper-literal HR errors (development seeds)",
    ),
    Benchmark(
        "breath-harmonics",
        "activevital.evaluation.breath_harmonics",
        "breathing harmonics of the real BGT60TR13C recording beside the simulator's",
    ),
    Benchmark(
        "apnea",
        "activevital.evaluation.apnea",
        "the apnea alarm on simulated breath holds and hold-free controls",
    ),
    Benchmark("align", "activevital.evaluation.alignment", "closed-loop alignment over seeded random starts"),
    Benchmark("perf", "activevital.benchmarks.bench", "speed of the codec, simulator and vitals chain"),
    Benchmark("codec", "activevital.benchmarks.codec_bench", "the codec against base64 JSON and raw bytes"),
    Benchmark(
        "soak", "activevital.benchmarks.soak", "the whole simulated system for minutes, faster than real time"
    ),
    Benchmark("scaling", "activevital.benchmarks.scaling", "one vitals service fed by K simulated radars"),
    Benchmark(
        "bus", "activevital.benchmarks.bus_bench", "typed bus round trips beside raw zenoh-python, one router"
    ),
    Benchmark(
        "images",
        "activevital.benchmarks.image_bench",
        "camera image codecs: bytes and ms per frame beside raw",
    ),
]


def add_parsers(bench: argparse.ArgumentParser, on_use: Callable[..., None] | None = None) -> None:
    """One subparser per benchmark under ``bench`` (``activevital bench``).

    ``on_use(subparsers, name, populate)`` defers ``populate(parser)`` (which imports the benchmark's
    module and adds its options) until the benchmark is parsed; ``None`` populates every one now.
    """
    sub = bench.add_subparsers(dest="benchmark", required=True, metavar="BENCHMARK")
    for b in BENCHMARKS:
        p = sub.add_parser(b.name, help=b.help, description=b.help)
        p.add_argument("--json", action="store_true", help="print the JSON object on one line")

        def populate(parser: argparse.ArgumentParser, b: Benchmark = b) -> None:
            module = importlib.import_module(b.module)
            module.add_arguments(parser)
            parser.set_defaults(bench_run=module.run_benchmark)

        if on_use is None:
            populate(p)
        else:
            on_use(sub, b.name, populate)


def run_bench(args: argparse.Namespace) -> int:
    """Run the benchmark chosen on the command line and print its JSON object."""
    result = args.bench_run(args)
    print(json.dumps(result) if args.json else json.dumps(result, indent=2))
    return 0


# --------------------------------------------------------------------------------------------------
# perf: the speed scripts of benchmarks/ (run as scripts of a source checkout)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """``bench perf`` takes no options of its own."""


def run_benchmark(args: argparse.Namespace) -> dict[str, Any]:
    """The codec, the simulator and the vitals chain, each beside its baseline (one thread each)."""
    from activevital.benchmarks.codec_bench import run

    result: dict[str, Any] = {"benchmark": "perf", "threads": 1, "codec": run()}
    result["simulator"] = _script("sim_perf.py", [])
    result["vitals_chain"] = _script("vitals_perf.py", [])
    return result


def _script(name: str, args: list[str]) -> dict[str, Any]:
    path = REPO / "benchmarks" / name
    if not path.is_file():
        raise ConfigError(
            f"{path} not found: `activevital bench perf` runs the benchmarks/ scripts of a source checkout"
        )
    out = subprocess.run([sys.executable, str(path), *args], capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise ConfigError(f"{path.name} failed:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])
