"""The recorder killed with SIGKILL while a simulated radar publishes.

The torn file still reads with mcap's own reader in stream (non-indexed) mode up to its last complete
chunk; ``activevital recover`` rewrites it with summary and index, so the indexed reader and
``activevital evaluate`` take it; the data lost is the time between the last recovered log_time and
the kill, bounded by the flush interval plus the time to fill one chunk.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

from activevital.common.bus import BusSettings, get, session
from activevital.common.keys import status_key
from activevital.common.messages import Status
from activevital.common.recording import read_recording, summary

from .conftest import cli_env, start_cli, stop_process, wait_for

ROBOT = "killed_recorder"
SPEED = 4.0


def test_sigkilled_recording_reads_recovers_and_loses_at_most_a_chunk(
    router_endpoint: str, tmp_path: Path
) -> None:
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    out = tmp_path / "killed.mcap"
    env = cli_env(router_endpoint, ROBOT)
    recorder = start_cli(["record", "-o", str(out)], env, tmp_path / "recorder.log")
    radar = None
    bus = BusSettings(robot_id=ROBOT, connect=[router_endpoint])
    try:
        with session(bus) as s:

            def recorded() -> int:
                replies = get(s, status_key(ROBOT, "recorder"), Status, timeout_s=1.0)
                return replies[0].counters.get("recorded", 0) if replies else -1

            wait_for(lambda: recorded() >= 0, 60.0, "the recorder to answer status")
            radar = start_cli(
                [
                    "radar-ingest",
                    "--driver",
                    "sim",
                    "--scenario",
                    "aligned",
                    "--duration",
                    "120",
                    "--speed",
                    str(SPEED),
                ],
                env,
                tmp_path / "radar.log",
            )
            # 24 s of sensor time at 4x: several chunks written, one open
            wait_for(lambda: recorded() >= 480, 60.0, "480 samples recorded", interval_s=0.2)
            time.sleep(1.5)
            killed_ns = time.time_ns()
            recorder.send_signal(signal.SIGKILL)
            recorder.wait(timeout=5)
        assert recorder.returncode == -signal.SIGKILL
    finally:
        for proc in (radar, recorder):
            if proc is not None and proc.poll() is None:
                stop_process(proc)

    # the standard reader, in stream mode, reads every complete chunk and stops at the torn tail
    streamed = 0
    with open(out, "rb") as f:
        try:
            for _ in NonSeekingReader(f).iter_messages(log_time_order=False):  # file order: no sorting buffer
                streamed += 1
        except (McapError, EOFError, ValueError) as exc:
            torn = str(exc) or type(exc).__name__
        else:
            torn = ""
    assert streamed > 0

    recovered = tmp_path / "recovered.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "recover", str(out), "-o", str(recovered)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["messages_kept"] == streamed
    assert not recovered.with_name(recovered.name + ".partial").exists()
    info = summary(recovered)  # the indexed reader: summary and statistics are there
    assert info["messages"] == streamed
    frames = list(read_recording(recovered, "activevital/*/radar/frames"))
    assert len(frames) > 300
    lost_s = (killed_ns - report["last_log_time_ns"]) / 1e9
    # at most the open chunk (512 KiB, about 0.35 s of frames at 4x) plus the 1 s flush interval
    assert 0 <= lost_s < 2.5, lost_s
    print(
        f"\nSIGKILL: {streamed} messages kept, {lost_s:.2f} s of wall time lost (torn tail: {torn or 'none'})"
    )

    evaluated = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "evaluate", str(recovered), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert evaluated.returncode == 0, evaluated.stderr
    assert json.loads(evaluated.stdout.strip().splitlines()[-1])["windows"] >= 1
