"""``activevital replay`` as a real process: same keys, same payloads, in order, paced by the rate."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.bus import BusSettings, session
from activevital.common.recording import RecordingWriter

from .conftest import cli_env, start_cli, stop_process, wait_for


def _recording(path: Path, robot: str = "rec") -> list[tuple[str, bytes]]:
    """Two streams over 2 s of log time: 20 radar frames at 10 Hz and 5 estimates."""
    written = []
    with RecordingWriter(path) as writer:
        for i in range(20):
            frame = m.RadarFrame(
                header=m.Header(stamp_ns=7_000_000_000 + i * 50_000_000, seq=i),
                config_id="c",
                frame_index=i,
                adc=np.full((3, 2, 8), i, np.int16),
            )
            key = f"activevital/{robot}/radar/frames"
            writer.write_message(key, frame, log_time_ns=1_000_000_000 + i * 100_000_000)
            written.append((key, codec.encode(frame)))
            if i % 4 == 0:
                status = m.EStop(header=m.Header(stamp_ns=i), engaged=False)
                writer.write_message(
                    f"activevital/{robot}/arm/estop", status, log_time_ns=1_000_000_000 + i * 100_000_000 + 1
                )
                written.append((f"activevital/{robot}/arm/estop", codec.encode(status)))
    return written


def test_replay_publishes_the_same_payloads_on_the_same_keys_paced_by_rate(
    router_endpoint: str, tmp_path: Path
) -> None:
    path = tmp_path / "in.mcap"
    written = _recording(path)
    received: list[tuple[str, bytes, float]] = []
    bus = BusSettings(robot_id="rec", connect=[router_endpoint])
    with session(bus) as s:
        sub = s.declare_subscriber(
            "activevital/rec/**",
            lambda smp: received.append((str(smp.key_expr), smp.payload.to_bytes(), time.monotonic())),
        )
        proc = start_cli(
            ["replay", str(path), "--rate", "2"], cli_env(router_endpoint, "rec"), tmp_path / "replay.log"
        )
        try:
            wait_for(
                lambda: len([r for r in received if "/alive/" not in r[0]]) >= len(written),
                60,
                "every replayed sample",
            )
            wait_for(lambda: proc.poll() is not None, 30, "replay to finish by itself at the end")
        finally:
            if proc.poll() is None:
                stop_process(proc)
        sub.undeclare()
    data = [(k, p) for k, p, _ in received if k.endswith(("radar/frames", "arm/estop"))]
    assert data == written  # same keys, same bytes (same stamps inside), same order
    frames = [t for k, _, t in received if k.endswith("radar/frames")]
    # 1.9 s of recorded spacing at rate 2 is about 0.95 s of wall time; a tolerant lower bound only.
    assert frames[-1] - frames[0] > 0.6
    assert proc.returncode == 0


def test_replay_keys_start_and_end_select_a_part(router_endpoint: str, tmp_path: Path) -> None:
    path = tmp_path / "in.mcap"
    _recording(path)
    received: list[m.RadarFrame] = []
    bus = BusSettings(robot_id="rec", connect=[router_endpoint])
    with session(bus) as s:
        sub = s.declare_subscriber(
            "activevital/rec/**",
            lambda smp: (
                received.append(codec.decode(smp.payload.to_bytes()))
                if not str(smp.key_expr).startswith("activevital/rec/alive")
                and "status" not in str(smp.key_expr)
                else None
            ),
        )
        proc = start_cli(
            [
                "replay",
                str(path),
                "--rate",
                "20",
                "--keys",
                "activevital/*/radar/**",
                "--start",
                "0.5",
                "--end",
                "1.0",
            ],
            cli_env(router_endpoint, "rec"),
            tmp_path / "replay.log",
        )
        wait_for(lambda: proc.poll() is not None, 60, "replay to finish")
        sub.undeclare()
    indices = [r.frame_index for r in received if isinstance(r, m.RadarFrame)]
    assert indices == [5, 6, 7, 8, 9]
    assert not any(isinstance(r, m.EStop) for r in received)
