"""The whole demo as real processes: JSON summary, live query, clean stop, and an exact offline replay."""

from __future__ import annotations

import json
import math
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from .conftest import free_port, wait_for

pytestmark = pytest.mark.slow

ALIGNMENT_KEYS = (
    "aligned",
    "time_to_align_s",
    "lateral_error_m",
    "vertical_error_m",
    "depth_error_m",
    "incidence_deg",
)
METRIC_KEYS = (
    "hr_mae_bpm",
    "hr_rmse_bpm",
    "br_mae_bpm",
    "bi_mae_s",
    "bi_rmse_s",
    "hr_windows",
    "bi_intervals",
)


def _processes_with_env(marker: str) -> list[int]:
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            environ = Path(f"/proc/{pid}/environ").read_bytes()
        except OSError:
            continue
        if marker.encode() in environ:
            found.append(int(pid))
    return found


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("demo")
    record = out / "demo.mcap"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "activevital.cli",
            "demo",
            "--duration",
            "40",
            "--speed",
            "4",
            "--json",
            "--record",
            str(record),
            # Not the default endpoint: another run on this machine may hold it (a test in its own
            # network namespace checks the flag-free default, test_demo_lifecycle.py).
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    stderr_lines: list[str] = []
    reader = threading.Thread(target=lambda: stderr_lines.extend(iter(proc.stderr.readline, "")), daemon=True)
    reader.start()
    # stdout has its own reader: communicate() would read (and close) stderr under the thread above
    stdout_parts: list[str] = []
    out_reader = threading.Thread(target=lambda: stdout_parts.append(proc.stdout.read()), daemon=True)
    out_reader.start()

    def endpoint() -> str | None:
        for line in list(stderr_lines):
            match = re.search(r"bus (tcp/127\.0\.0\.1:\d+)", line)
            if match:
                return match.group(1)
        return None

    wait_for(lambda: endpoint() is not None or proc.poll() is not None, 120, "the demo to print its endpoint")
    bus = endpoint()
    assert bus, "".join(stderr_lines)
    # The demo prints the exact flags another shell needs (here: the endpoint it was told to take).
    hint = next(line for line in stderr_lines if "other shells reach it with:" in line)
    flags = re.search(r"activevital query vitals ((?:--\S+ \S+ ?)+)", hint).group(1).split()
    assert flags[:2] == ["--connect", bus], hint
    # While the demo runs, a second shell asks the live vitals service.
    wait_for(
        lambda: any(re.match(r"\s+\d+\.\d\s", line) for line in stderr_lines) or proc.poll() is not None,
        180,
        "a first window",
    )
    query = subprocess.run(
        [
            sys.executable,
            "-m",
            "activevital.cli",
            "query",
            "vitals",
            "--json",
            *flags,
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    status = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "status", "--json", *flags],
        capture_output=True,
        text=True,
        timeout=60,
    )
    proc.wait(timeout=300)
    reader.join(timeout=5)
    out_reader.join(timeout=5)
    stdout = "".join(stdout_parts)
    return {
        "returncode": proc.returncode,
        "stdout": stdout,
        "stderr": "".join(stderr_lines),
        "query": query,
        "status": status,
        "bus": bus,
        "record": record,
    }


def test_demo_exits_zero_with_every_key_finite(demo_run: dict) -> None:
    assert demo_run["returncode"] == 0, demo_run["stderr"][-3000:]
    summary = json.loads(demo_run["stdout"].strip().splitlines()[-1])
    for name in ("scenario", "paradigm", "algorithm", "duration_s", *METRIC_KEYS, "alignment", "recording"):
        assert name in summary, name
    # Every window is scored whatever the gate says; the gated HR figures exist only when the gate trusted
    # a window, and the coverage says how many it trusted (the rotated, off-axis default subject's
    # first 40 s leave it none at present: README, "Two commands").
    gated_hr = ("hr_mae_bpm", "hr_rmse_bpm")
    for name in (*[k for k in METRIC_KEYS if k not in gated_hr], "hr_all_mae_bpm", "hr_all_windows"):
        assert isinstance(summary[name], (int, float)) and math.isfinite(summary[name]), (name, summary[name])
    assert summary["hr_valid"] == f"{summary['hr_windows']}/{summary['windows']}"
    for name in gated_hr:
        value = summary[name]
        assert (value is None) == (summary["hr_windows"] == 0) and (value is None or math.isfinite(value))
    for name in ALIGNMENT_KEYS:
        value = summary["alignment"][name]
        assert value is not None and (isinstance(value, bool) or math.isfinite(value)), (name, value)
    assert summary["simulated"] is True and summary["duration_s"] == 40
    assert summary["hr_all_windows"] >= 1 and summary["bi_intervals"] >= 1
    assert Path(summary["recording"]) == demo_run["record"] and demo_run["record"].stat().st_size > 100_000
    assert "HR true" in demo_run["stderr"]  # the readable table went to stderr, the JSON alone to stdout


def test_no_process_is_left_running(demo_run: dict) -> None:
    assert _processes_with_env(f"ACTIVEVITAL_CONNECT={demo_run['bus']}") == []


def test_live_query_returned_the_latest_estimate(demo_run: dict) -> None:
    query = demo_run["query"]
    assert query.returncode == 0, query.stderr
    latest = json.loads(query.stdout.strip().splitlines()[-1])
    assert latest["algorithm"] == "activevital" and latest["stamp_s"] >= 20.0
    assert {"hr_bpm", "br_bpm", "breath_intervals_s", "range_m"} <= set(latest)


def test_status_lists_every_live_service_with_its_counters(demo_run: dict) -> None:
    status = demo_run["status"]
    assert status.returncode == 0, status.stderr
    services = json.loads(status.stdout.strip().splitlines()[-1])
    expected = {"router", "recorder", "vitals", "controller", "arm", "vision", "camera", "radar_ingest"}
    assert expected <= set(services), sorted(services)
    assert all(services[name] and services[name]["state"] == "running" for name in expected)
    assert services["radar_ingest"]["counters"]["frames"] > 0
    # vitals reads the arm's poses, and our chain took the arm's motion out of its breathing
    vitals = services["vitals"]["counters"]
    assert vitals["pipeline_arm_states"] > 0 and vitals["pipeline_ego_windows"] >= 1, vitals


def test_evaluate_reproduces_the_live_estimates_exactly(demo_run: dict) -> None:
    out = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "evaluate", str(demo_run["record"]), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout.strip().splitlines()[-1])
    replay = report["replay"]
    assert replay["live_windows"] >= 5
    assert replay["identical"], replay
    summary = json.loads(demo_run["stdout"].strip().splitlines()[-1])
    assert report["hr_mae_bpm"] == summary["hr_mae_bpm"] and report["bi_mae_s"] == summary["bi_mae_s"]
