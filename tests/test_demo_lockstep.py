"""Lock-step: the same scenario and seed give the same estimates and alignment figures on an idle and on
a loaded machine, because the simulated clock waits for every service instead of running away."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from .conftest import free_port

pytestmark = pytest.mark.slow

DURATION_S = "30"  # windows end at 20, 22, ... 28 s


def _demo(record: Path) -> dict:
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "activevital.cli",
            "demo",
            "--duration",
            DURATION_S,
            "--speed",
            "8",  # not 1: lock-step by default
            "--json",
            "--record",
            str(record),
            "--listen",
            f"tcp/127.0.0.1:{free_port()}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        stdin=subprocess.DEVNULL,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout.strip().splitlines()[-1])


def _estimates(record: Path) -> list[dict]:
    from activevital.common.recording import read_recording

    return [
        m.decode().model_dump(mode="json") for m in read_recording(record, "activevital/*/vitals/estimate")
    ]


def test_a_scenario_gives_the_same_estimates_beside_a_cpu_bound_process(tmp_path: Path) -> None:
    quiet = _demo(tmp_path / "quiet.mcap")
    hogs = [
        subprocess.Popen([sys.executable, "-c", "while True: pass"], stdin=subprocess.DEVNULL)
        for _ in range(os.cpu_count() or 1)
    ]
    try:
        loaded = _demo(tmp_path / "loaded.mcap")
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()
    assert quiet["lockstep"] is True and loaded["lockstep"] is True
    first, second = _estimates(tmp_path / "quiet.mcap"), _estimates(tmp_path / "loaded.mcap")
    # Something to compare: estimates (rates, peaks, quality figures), not only flags.
    assert len(first) == 5 and any(e["br_bpm"] is not None or e["hr_bpm"] is not None for e in first), [
        (e["header"]["stamp_ns"], e["hr_bpm"], e["br_bpm"], e["flags"]) for e in first
    ]
    # every window: rates, peaks, quality, flags, bins; on a failure, the fields that differ
    differ = [
        (
            a["header"]["stamp_ns"] / 1e9,
            {k: (a[k], b.get(k)) for k in a if a[k] != b.get(k) and k != "header"},
        )
        for a, b in zip(first, second, strict=False)
        if a != b
    ]
    assert len(first) == len(second) and not differ, (len(first), len(second), differ)
    assert quiet["alignment"] == loaded["alignment"]
    for name in ("hr_mae_bpm", "br_mae_bpm", "bi_mae_s", "hr_windows", "bi_intervals"):
        assert quiet[name] == loaded[name], name


def test_a_lockstep_stall_names_the_participant_behind() -> None:
    from activevital.common.messages import Header, SimAck
    from activevital.demo import _behind, _Live

    live = _Live()
    assert _behind(live) == ""  # real time: nothing to say
    for name, index in (("arm", 520), ("camera", 520), ("vision", 519)):
        published = {"camera/color": 174} if name == "camera" else {}
        live.acks[name] = SimAck(header=Header(stamp_ns=0), service=name, index=index, published=published)
    said = _behind(live)
    assert "vision at step 519" in said and "camera 520" in said and "arm at step" not in said
