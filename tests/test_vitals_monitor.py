"""The vitals monitor as processes: an apnea alarm survives a killed vitals service, bad input is refused.

Router (a Python session), the vitals service and the simulated radar run as real processes; the
scenario holds the breath for 60 s just after the first breath past 24 s (SIMULATED, scenario
'hold', seed 1). The vitals
service is killed with SIGKILL while the apnea alarm is active and started again on the same store:
every estimate published before the kill is still in the history (the service commits before it
publishes), and the same alarm is re-raised and still active. Then the CLI acknowledges it, and an
unknown alarm id, a malformed ``_time`` selector and an export range with no data each give one
``activevital: error:`` line, after which the store passes SQLite's integrity check with nothing lost.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.bus import BusSettings, get, session
from activevital.common.errors import DecodeError
from activevital.common.keys import key, status_key

from .conftest import cli_env, start_cli, stop_process, wait_for

ROBOT = "monitor"
SPEED = 2.0
APNEA_S = 10.0


def hold_scenario() -> tuple[dict, float]:
    """The scenario, with the breath held from just after the first true breath peak past 24 s, and
    that peak [s]: the apnea threshold is that peak plus ``APNEA_S``."""
    from activevital.sim.scenario import scenario_from_dict
    from activevital.sim.world import World

    doc = {
        "name": "hold",
        "seed": 1,
        "duration_s": 400.0,  # the radar's --duration: the simulated breathing depends on it
        "subject": {"chest_position_m": [1.0, 0.0, 1.05], "yaw_deg": 0.0},
        "arm": {"start_position_m": [0.0, 0.0, 1.05], "start_yaw_deg": 0.0},
    }
    peaks, _ = World(scenario_from_dict(doc)).events_between(20.0, 32.0)
    last = float(next(p for p in peaks if p > 24.0))
    doc["subject"]["apneas"] = [{"start_s": last + 0.3, "duration_s": 60.0}]  # type: ignore[index]
    return doc, last


pytestmark = pytest.mark.slow


class _Seen:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.estimates: list[m.VitalsEstimate] = []
        self.alarms: list[m.VitalsAlarm] = []

    def on(self, cls):
        def callback(sample) -> None:
            try:
                msg = codec.decode(sample.payload.to_bytes(), cls)
            except DecodeError:
                return
            with self.lock:
                (self.estimates if cls is m.VitalsEstimate else self.alarms).append(msg)

        return callback


def _cli(args: list[str], env: dict[str, str]) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "activevital.cli", *args], env=env, capture_output=True, text=True, timeout=60
    )


def test_apnea_alarm_survives_a_killed_vitals_service(router_endpoint: str, tmp_path: Path) -> None:
    from activevital.services.vitals.store import VitalsStore

    env = cli_env(router_endpoint, ROBOT)
    store = tmp_path / "vitals.sqlite"
    scenario = tmp_path / "hold.json"
    doc, last_breath_s = hold_scenario()
    scenario.write_text(json.dumps(doc))
    vitals_cmd = ["vitals", "--store", str(store), "--apnea", str(APNEA_S)]
    procs = {"vitals": start_cli(vitals_cmd, env, tmp_path / "vitals.log")}
    bus = BusSettings(robot_id=ROBOT, connect=[router_endpoint])
    seen = _Seen()
    try:
        with session(bus) as s:
            subs = [
                s.declare_subscriber(key(ROBOT, "vitals/estimate"), seen.on(m.VitalsEstimate)),
                s.declare_subscriber(key(ROBOT, "vitals/alarm"), seen.on(m.VitalsAlarm)),
            ]

            def vitals_ready() -> bool:
                replies = get(s, status_key(ROBOT, "vitals"), m.Status, timeout_s=1.0)
                return bool(replies) and replies[0].detail.get("ready") == "true"

            wait_for(vitals_ready, 60.0, "the vitals service to be ready", interval_s=0.3)
            procs["radar"] = start_cli(
                [
                    "radar-ingest",
                    "--driver",
                    "sim",
                    "--scenario",
                    str(scenario),
                    "--duration",
                    "400",
                    "--speed",
                    str(SPEED),
                ],
                env,
                tmp_path / "radar.log",
            )

            def apnea() -> list[m.VitalsAlarm]:
                with seen.lock:
                    return [a for a in seen.alarms if a.kind == m.AlarmKind.APNEA and a.event == "raised"]

            wait_for(lambda: bool(apnea()), 150.0, "the apnea alarm", interval_s=0.2)
            (raised,) = apnea()
            # raised on the first frame past the threshold of the detected last breath, which is
            # the true last breath within a second: within a second before and 2 s after the true
            # threshold (the detected top of an uneven breath can lie before the true one)
            assert raised.raised_ns - raised.started_ns == pytest.approx(APNEA_S * 1e9, abs=0.06e9)
            assert abs(raised.started_ns / 1e9 - last_breath_s) < 1.0
            assert -1.0 <= raised.raised_ns / 1e9 - (last_breath_s + APNEA_S) <= 2.0

            # ---- kill it during the alarm: everything published so far was stored first
            procs["vitals"].send_signal(signal.SIGKILL)
            procs["vitals"].wait(timeout=10)
            with seen.lock:
                published = [e.header.stamp_ns for e in seen.estimates]
            assert published
            procs["vitals"] = start_cli(vitals_cmd, env, tmp_path / "vitals2.log")

            def restored() -> list[m.VitalsAlarm]:
                with seen.lock:
                    return [a for a in seen.alarms if a.restored]

            wait_for(lambda: bool(restored()), 60.0, "the alarm to be re-raised after the restart")
            (again,) = restored()
            assert again.alarm_id == raised.alarm_id and again.condition_active and again.event == "raised"
            active = get(s, key(ROBOT, "vitals/alarms"), m.VitalsAlarm, timeout_s=3.0)
            assert [a.alarm_id for a in active] == [raised.alarm_id]
            history = get(s, key(ROBOT, "vitals/history") + "?_time=[..]", m.VitalsEstimate, timeout_s=5.0)
            kept = {e.header.stamp_ns for e in history}
            assert set(published) <= kept, sorted(set(published) - kept)
            # the `_time` selector: a bounded range answers exactly the estimates inside it
            lo, hi = sorted(published)[1], sorted(published)[-2]
            part = get(
                s, key(ROBOT, "vitals/history") + f"?_time=]{lo / 1e9}..{hi / 1e9}]", m.VitalsEstimate, 5.0
            )
            assert [e.header.stamp_ns for e in part] == sorted(t for t in kept if lo < t <= hi)
            # `query vitals --history S` (`?seconds=S`, no `_time`): every estimate of the span, not the newest
            rows = json.loads(_cli(["query", "vitals", "--history", "100000", "--json"], env).stdout)
            assert {round(r["stamp_s"] * 1e9) for r in rows} >= set(published) and len(published) > 1
            for sub in subs:
                sub.undeclare()

        # ---- the CLI acknowledges it; bad input gets one clear line and changes nothing
        before = VitalsStore(str(store)).check()
        unknown = _cli(["alarms", "ack", "999"], env)
        assert unknown.returncode == 2
        assert unknown.stderr.strip().splitlines() == [
            f"activevital: error: no open alarm with id '999' (open: {raised.alarm_id})"
        ]
        malformed = _cli(["alarms", "--time", "[now(-1h)..oops]"], env)
        assert malformed.returncode == 2 and len(malformed.stderr.strip().splitlines()) == 1
        assert malformed.stderr.startswith("activevital: error: vitals/alarms: _time=")
        assert "Traceback" not in unknown.stderr + malformed.stderr
        ack = _cli(["alarms", "ack", raised.alarm_id, "--json"], env)
        assert ack.returncode == 0, ack.stderr
        row = json.loads(ack.stdout)
        assert row["alarm_id"] == raised.alarm_id and row["acknowledged"] and row["condition_active"]
        listed = json.loads(_cli(["alarms", "--json"], env).stdout)
        assert [a["alarm_id"] for a in listed] == [raised.alarm_id]  # latched until the condition ends
        after = VitalsStore(str(store)).check()
        assert after["integrity"] == "ok"
        assert after["estimates"] >= before["estimates"] and after["alarms"] == before["alarms"]
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                stop_process(proc, timeout_s=10.0)


def test_vitals_with_an_unusable_store_gives_one_error_line(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    result = subprocess.run(
        [sys.executable, "-m", "activevital.cli", "vitals", "--store", str(blocker / "vitals.sqlite")],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert lines == [lines[0]] and lines[0].startswith(f"activevital: error: {blocker}")


def test_radar_faults_raise_a_sensor_fault_alarm(router_endpoint: str, tmp_path: Path) -> None:
    """Stamps that stop advancing, then frames that stop coming, each raise the sensor-fault alarm."""
    import zenoh

    from .test_vitals_pipeline import frames_of, make_config, synth_cube

    robot = "faulty"
    config = make_config()
    adc, stamps = synth_cube(config, 8.0)
    frames = frames_of(config, adc, stamps)
    stalled = [f.model_copy(update={"header": frames[59].header}) for f in frames[60:80]]  # 1 s, one stamp
    env = cli_env(router_endpoint, robot)
    proc = start_cli(["vitals", "--store", str(tmp_path / "v.sqlite")], env, tmp_path / "vitals.log")
    seen = _Seen()
    try:
        with session(BusSettings(robot_id=robot, connect=[router_endpoint])) as s:
            sub = s.declare_subscriber(key(robot, "vitals/alarm"), seen.on(m.VitalsAlarm))
            config_pub = s.declare_publisher(key(robot, "radar/config"))
            frames_pub = s.declare_publisher(
                key(robot, "radar/frames"), congestion_control=zenoh.CongestionControl.BLOCK
            )

            def configured() -> bool:
                config_pub.put(codec.encode(config))
                replies = get(s, status_key(robot, "vitals"), m.Status, timeout_s=1.0)
                return bool(replies) and replies[0].counters.get("streams", 0) == 1

            wait_for(configured, 60.0, "vitals to take the radar config", interval_s=0.3)

            def events() -> list[tuple[str, str]]:
                with seen.lock:
                    return [(a.event, a.message) for a in seen.alarms if a.kind == m.AlarmKind.SENSOR_FAULT]

            for frame in [*frames[:60], *stalled]:
                frames_pub.put(codec.encode(frame))
            wait_for(lambda: bool(events()), 30.0, "a sensor fault for the stalled stamps")
            assert events()[0] == ("raised", "radar stamps stalled for 10 frames")
            for frame in frames[80:100]:
                frames_pub.put(codec.encode(frame))
            wait_for(lambda: len(events()) >= 2, 30.0, "the fault to end when the stamps advance")
            assert events()[1][0] == "ended"
            # frames stop: after 5 s of wall time (checked once a second) the same unacknowledged
            # alarm is active again
            wait_for(lambda: len(events()) >= 3, 30.0, "a sensor fault for the silent radar")
            event, message = events()[2]
            assert event == "raised" and message in ("no radar frame for 5 s", "no radar frame for 6 s")
            active = get(s, key(robot, "vitals/alarms"), m.VitalsAlarm, timeout_s=3.0)
            assert [(a.kind, a.condition_active) for a in active] == [(m.AlarmKind.SENSOR_FAULT, True)]
            sub.undeclare()
    finally:
        stop_process(proc, timeout_s=10.0)


def test_query_vitals_before_a_first_window_says_the_service_holds_none_yet(
    router_endpoint: str, tmp_path: Path
) -> None:
    robot = "monitor-empty"
    env = cli_env(router_endpoint, robot)
    proc = start_cli(["vitals", "--store", str(tmp_path / "v.sqlite")], env, tmp_path / "vitals.log")
    bus = BusSettings(robot_id=robot, connect=[router_endpoint])
    try:
        with session(bus) as s:

            def ready() -> bool:
                replies = get(s, status_key(robot, "vitals"), m.Status, timeout_s=1.0)
                return bool(replies) and replies[0].detail.get("ready") == "true"

            wait_for(ready, 60.0, "the vitals service to be ready", interval_s=0.3)
        latest = _cli(["query", "vitals"], env)
        history = _cli(["query", "vitals", "--history", "60"], env)
    finally:
        stop_process(proc, timeout_s=10.0)
    assert latest.returncode == history.returncode == 2
    assert latest.stderr.strip() == (
        f"activevital: error: the vitals service of robot {robot!r} answers activevital/{robot}/vitals/latest "
        "but holds no estimate yet (its first window ends one window length after the first radar frame)"
    )
    assert history.stderr.strip().endswith("but holds no estimate of the last 60 s"), history.stderr
