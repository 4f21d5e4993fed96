"""``activevital doctor``: check a running deployment and say in plain words what is wrong.

Four checks, in the order a robot owner would fix things:

1. the router is reachable (a session opens within the timeout and reports a router);
2. every expected service is alive (its liveliness token ``activevital/{robot}/alive/{service}``);
3. every stream flows at its expected rate, counted per key for ``timeout_s`` seconds, in the
   stream's own sensor time and in wall time (a simulated run at ``speed`` x is allowed ``speed``
   times the wall rate; the speed comes from the simulator's ``sim/clock``; a lock-step simulation is
   judged in sensor time only);
4. the clocks of the computers agree within ``max_clock_skew_s``: each service's status reply is
   stamped with its host's wall clock, compared with this computer's clock at the middle of the
   query's round trip (the round trip bounds the error). Where sensor stamps are Unix time (real
   sensors with synchronised clocks), the delay from stamp to arrival is also compared per stream
   and across hosts; a simulated run stamps sensor time from 0, and the doctor says so instead.
"""

from __future__ import annotations

import json
import math
import statistics
import threading
import time
from dataclasses import dataclass, field

from activevital.common import codec
from activevital.common.bus import BusSettings, connect_timeout, open_session
from activevital.common.errors import ActiveVitalError, ConfigError
from activevital.common.keys import Stream, liveliness_key, status_key, stream_of
from activevital.common.messages import Message, SimClock, Status

# Stamps before 2001-09-09 (1e9 s of Unix time) are not Unix time: simulated or a free-running clock.
UNIX_STAMP_MIN_NS = 10**18
# Where the deployment in docs/deploy.md puts each service [A]: used only to phrase the advice.
SECOND_COMPUTER_SERVICES = frozenset({"vision"})
UNIT_OF_SERVICE = {"radar_ingest": "activevital-radar-ingest", "recorder": "activevital-recorder"}


@dataclass(frozen=True)
class ExpectedRate:
    """What one stream should look like on a healthy deployment."""

    stream: Stream
    nominal_hz: float  # [Hz] sensor-time rate of the architecture's key table
    min_hz: float  # [Hz] below this (sensor time, or wall time / speed) the stream is reported
    service: str  # the service that publishes it


# The architecture's key table [A]: a stream is reported below ~70 % of its nominal rate; camera and
# vision run at the camera's configured rate (5-30 Hz), so only the floor of that range is checked.
EXPECTED_RATES: tuple[ExpectedRate, ...] = (
    ExpectedRate(Stream.RADAR_FRAMES, 20.0, 14.0, "radar_ingest"),
    ExpectedRate(Stream.CAMERA_COLOR, 15.0, 4.0, "camera"),
    # The keypoint model's rate (ViTPose-B on one core, the controller's default anchor_rate_hz), and
    # half of it as the floor: at 1.4 Hz the newest anchor stays well inside the controller's
    # staleness bound (latency + 3 periods), and the camera's depth on every 2nd frame already halves
    # the frames a slowed camera gives the model.
    ExpectedRate(Stream.VISION_CHEST, 2.8, 1.4, "vision"),
    ExpectedRate(Stream.ARM_STATE, 50.0, 35.0, "arm"),
    ExpectedRate(Stream.CONTROLLER_STATUS, 10.0, 5.0, "controller"),
    ExpectedRate(Stream.VITALS_ESTIMATE, 0.5, 0.3, "vitals"),
)


@dataclass
class _StreamWatch:
    """Arrivals on one stream: sensor stamps and this computer's wall clock at arrival [ns]."""

    stamps_ns: list[int] = field(default_factory=list)
    arrivals_ns: list[int] = field(default_factory=list)
    undecodable: int = 0


def _where(service: str) -> str:
    return "the second computer" if service in SECOND_COMPUTER_SERVICES else "the robot"


def _unit(service: str) -> str:
    return UNIT_OF_SERVICE.get(service, f"activevital-{service.replace('_', '-')}")


def _open(bus: BusSettings, timeout_s: float):
    """A session that gives up after ``timeout_s`` (at least 3 s, as the other one-shot commands)
    instead of retrying the router forever."""
    return open_session(bus, connect_timeout_s=connect_timeout(timeout_s))


def _alive(zsession, bus: BusSettings, timeout_s: float) -> set[str]:
    replies = zsession.liveliness().get(liveliness_key(bus.robot_id, "*"), timeout=timeout_s)
    return {str(r.ok.key_expr).rsplit("/", 1)[-1] for r in replies if r.ok is not None}


def _sim_speed(zsession, bus: BusSettings, timeout_s: float) -> float | None:
    """The simulator's speed from ``sim/clock``, or None when no simulator answers (real sensors);
    0.0 for a lock-step simulation, whose pace is the slowest service's (only sensor-time rates tell)."""
    for reply in zsession.get(bus.key(Stream.SIM_CLOCK), timeout=timeout_s):
        if reply.ok is not None:
            try:
                clock = codec.decode(reply.ok.payload.to_bytes(), SimClock)
            except ActiveVitalError:
                continue
            return 0.0 if clock.lockstep_step_s is not None else clock.speed
    return None


def _status_clock(zsession, bus: BusSettings, service: str, timeout_s: float) -> dict | None:
    """Offset of ``service``'s host clock from ours [s] (positive: theirs is ahead) and its error bound."""
    sent = time.time_ns()
    replies = list(zsession.get(status_key(bus.robot_id, service), timeout=timeout_s))
    received = time.time_ns()
    for reply in replies:
        if reply.ok is None:
            continue
        try:
            status = codec.decode(reply.ok.payload.to_bytes(), Status)
        except ActiveVitalError:
            continue
        midpoint = (sent + received) / 2
        return {
            "offset_s": (status.header.stamp_ns - midpoint) / 1e9,
            "uncertainty_s": (received - sent) / 2e9,
            "state": status.state,
        }
    return None


def _watch_streams(zsession, bus: BusSettings, watch_s: float) -> dict[str, _StreamWatch]:
    watches = {e.stream.value: _StreamWatch() for e in EXPECTED_RATES}
    lock = threading.Lock()

    def on_sample(sample) -> None:
        arrival = time.time_ns()
        try:
            stream = stream_of(bus.robot_id, str(sample.key_expr))
        except ValueError:
            return
        watch = watches.get(stream)
        if watch is None:
            return
        try:
            message: Message = codec.decode(sample.payload.to_bytes())
        except ActiveVitalError:
            with lock:
                watch.undecodable += 1
            return
        with lock:
            watch.stamps_ns.append(message.header.stamp_ns)
            watch.arrivals_ns.append(arrival)

    subscribers = [zsession.declare_subscriber(bus.key(e.stream), on_sample) for e in EXPECTED_RATES]
    try:
        time.sleep(watch_s)  # the measurement window itself
    finally:
        for sub in subscribers:
            sub.undeclare()
    return watches


def _rate_hz(times_ns: list[int]) -> float | None:
    if len(times_ns) < 2:
        return None
    span = max(times_ns) - min(times_ns)
    return (len(times_ns) - 1) / (span / 1e9) if span > 0 else None


def _check_stream(
    expected: ExpectedRate,
    watch: _StreamWatch,
    watch_s: float,
    speed: float,
    alive: set[str],
    sensor_s: float | None = None,
) -> tuple[dict, list[str]]:
    # In lock-step (speed 0) the window is the sensor time the run covered while we watched
    # (``sensor_s``): a stream rarer than that window is not judged, however slow the pace.
    window_s = sensor_s if speed == 0.0 and sensor_s is not None else watch_s
    name = expected.stream.value
    n = len(watch.stamps_ns)
    sensor_hz = _rate_hz(watch.stamps_ns)
    # Wall rate over the whole window, so that a stream that stopped half-way reads as slow.
    wall_hz = n / watch_s if watch_s > 0 else 0.0
    row = {
        "samples": n,
        "sensor_hz": sensor_hz,
        "wall_hz": wall_hz,
        "expected_hz": expected.nominal_hz,
        "min_hz": expected.min_hz,
        "publisher": expected.service,
        "undecodable": watch.undecodable,
    }
    problems: list[str] = []
    if watch.undecodable:
        problems.append(
            f"{name}: {watch.undecodable} samples did not decode (a publisher of another version?)"
        )
    if n == 0 and speed == 0.0 and expected.nominal_hz * window_s < 1.0:
        return row, problems
    if n == 0:
        if expected.service in alive:
            problems.append(
                f"{name}: nothing in {watch_s:g} s although {expected.service} is alive "
                f"(is its input flowing? see `activevital status`)"
            )
        else:
            problems.append(f"{name}: nothing in {watch_s:g} s ({expected.service} is not alive)")
        return row, problems
    # A stream slower than one sample per window cannot be judged by rate within it.
    judged = expected.nominal_hz * window_s >= 2.0
    per_speed = wall_hz / speed if speed > 0 else (sensor_hz or 0.0)  # 0: lock-step, see _sim_speed
    if judged and per_speed < expected.min_hz:
        speed_note = (
            f" (simulated at {speed:g}x: {wall_hz:.1f} Hz of wall time)" if speed not in (0.0, 1.0) else ""
        )
        speed_note = " (lock-step simulation: sensor time)" if speed == 0.0 else speed_note
        problems.append(
            f"{name} at {per_speed:.1f} Hz, expected {expected.nominal_hz:g} Hz{speed_note}: "
            f"{expected.service} or its link is too slow"
        )
    elif judged and sensor_hz is not None and sensor_hz < expected.min_hz:
        problems.append(
            f"{name} stamps advance at {sensor_hz:.1f} Hz of sensor time, expected {expected.nominal_hz:g} Hz"
        )
    return row, problems


def _stream_delays(watches: dict[str, _StreamWatch]) -> dict[str, float]:
    """Median delay from sensor stamp to arrival here [s], for streams stamped in Unix time."""
    delays = {}
    for name, watch in watches.items():
        pairs = [
            (s, a) for s, a in zip(watch.stamps_ns, watch.arrivals_ns, strict=True) if s >= UNIX_STAMP_MIN_NS
        ]
        if pairs:
            delays[name] = statistics.median((a - s) / 1e9 for s, a in pairs)
    return delays


def _check_clocks(
    clocks: dict[str, dict | None], delays: dict[str, float], watches: dict[str, _StreamWatch], bound_s: float
) -> tuple[dict, list[str], list[str]]:
    problems: list[str] = []
    notes: list[str] = []
    for service, clock in sorted(clocks.items()):
        if clock is None:
            continue
        allowed = bound_s + clock["uncertainty_s"]
        if abs(clock["offset_s"]) > allowed:
            direction = "ahead of" if clock["offset_s"] > 0 else "behind"
            problems.append(
                f"the clock of {_where(service)} (running {service}) is {abs(clock['offset_s']):.3f} s "
                f"{direction} this computer's, more than the {bound_s:g} s allowed: run chrony or another "
                f"NTP client on both computers"
            )
    for name, delay in sorted(delays.items()):
        if delay < -bound_s:
            problems.append(
                f"{name} arrives {-delay:.3f} s before its own stamp: the clock that stamps it is ahead of "
                f"this computer's by more than {bound_s:g} s"
            )
    by_host: dict[str, list[float]] = {}
    for expected in EXPECTED_RATES:
        name = expected.stream.value
        if name in delays:
            by_host.setdefault(_where(expected.service), []).append(delays[name])
    if len(by_host) == 2:
        robot = statistics.median(by_host["the robot"])
        second = statistics.median(by_host["the second computer"])
        notes.append(
            f"stamp-to-arrival delay: robot streams {robot:.3f} s, second-computer streams {second:.3f} s"
        )
    unstamped = sorted(
        name for name, w in watches.items() if w.stamps_ns and max(w.stamps_ns) < UNIX_STAMP_MIN_NS
    )
    if unstamped:
        notes.append(
            "sensor stamps start at 0 (a simulated run, or sensors with their own clock) on "
            f"{', '.join(unstamped)}: the clocks were compared from the services' status stamps only"
        )
    return {"services": clocks, "stream_delay_s": delays, "bound_s": bound_s}, problems, notes


def run_doctor(
    bus: BusSettings, expect: list[str], as_json: bool, timeout_s: float, max_clock_skew_s: float
) -> int:
    """Check the deployment reachable through ``bus``; print the findings; 0 when healthy, else 1.

    Parameters
    ----------
    bus
        How to reach the robot's router (the same settings as every service on this computer).
    expect
        Service names (as in their liveliness tokens, e.g. ``radar_ingest``) that must be alive.
    as_json
        Print one JSON object instead of plain words.
    timeout_s
        [s] how long to wait for the router and to watch the streams.
    max_clock_skew_s
        [s] largest allowed difference between this computer's clock and a service host's clock.
    """
    for flag, value in (("--timeout", timeout_s), ("--max-clock-skew", max_clock_skew_s)):
        if not (math.isfinite(value) and value > 0):
            raise ConfigError(f"doctor: {flag} {value!r}: expected a positive, finite number of seconds")
    report: dict = {"robot_id": bus.robot_id, "endpoints": bus.connect or bus.listen}
    problems: list[str] = []
    notes: list[str] = []
    try:
        zsession = _open(bus, timeout_s)
    except Exception as exc:  # zenoh raises its own ZError; every cause reads the same to the user
        # open_session's message names the endpoint and asks the router and TLS questions
        problems.append(str(exc))
        report["router"] = {"reachable": False}
        return _finish(report, problems, notes, as_json)
    try:
        routers = [str(z) for z in zsession.info.routers_zid()]
        report["router"] = {"reachable": bool(routers) or bus.mode == "router", "zid": routers}
        if not report["router"]["reachable"]:
            problems.append("a session opened but no router answers: is this computer configured as a peer?")
        alive = _alive(zsession, bus, min(timeout_s, 3.0))
        report["alive"] = sorted(alive)
        for service in expect:
            if service not in alive:
                problems.append(
                    f"{service} is not alive: start {_unit(service)} on {_where(service)} "
                    f"(systemctl start {_unit(service)}; its log: journalctl -u {_unit(service)})"
                )
        speed = _sim_speed(zsession, bus, min(timeout_s, 2.0))
        report["simulated_speed"] = speed  # 0.0: lock-step
        watches = _watch_streams(zsession, bus, timeout_s)
        covered_s = max(
            ((max(w.stamps_ns) - min(w.stamps_ns)) / 1e9 for w in watches.values() if w.stamps_ns),
            default=0.0,
        )
        streams = {}
        for expected in EXPECTED_RATES:
            if expected.service not in expect and expected.service not in alive:
                continue
            row, found = _check_stream(
                expected,
                watches[expected.stream.value],
                timeout_s,
                1.0 if speed is None else speed,
                alive,
                sensor_s=covered_s,
            )
            streams[expected.stream.value] = row
            problems += found
        report["streams"] = streams
        clocks = {s: _status_clock(zsession, bus, s, min(timeout_s, 2.0)) for s in sorted(alive)}
        clock_report, found, clock_notes = _check_clocks(
            clocks, _stream_delays(watches), watches, max_clock_skew_s
        )
        report["clocks"] = clock_report
        problems += found
        notes += clock_notes
        for service, clock in clocks.items():
            if clock is None:
                problems.append(f"{service} is alive but its status queryable did not answer")
            elif clock["state"] != "running":
                problems.append(
                    f"{service} reports state {clock['state']!r}: see journalctl -u {_unit(service)}"
                )
    finally:
        zsession.close()
    return _finish(report, problems, notes, as_json)


def _finish(report: dict, problems: list[str], notes: list[str], as_json: bool) -> int:
    report["healthy"] = not problems
    report["problems"] = problems
    report["notes"] = notes
    if as_json:
        print(json.dumps(report))
        return 0 if not problems else 1
    print(f"robot {report['robot_id']!r} via {', '.join(report['endpoints'])}")
    router = report.get("router", {})
    print(f"  router: {'reachable' if router.get('reachable') else 'NOT reachable'}")
    if "alive" in report:
        print(f"  alive: {', '.join(report['alive']) or 'nothing'}")
    for name, row in report.get("streams", {}).items():
        sensor = f"{row['sensor_hz']:.1f}" if row["sensor_hz"] is not None else "--"
        print(
            f"  {name:18s} {row['samples']:5d} samples  {row['wall_hz']:6.1f} Hz wall  {sensor:>6s} Hz sensor"
            f"  (expected {row['expected_hz']:g} Hz, from {row['publisher']})"
        )
    for service, clock in sorted(report.get("clocks", {}).get("services", {}).items()):
        if clock is not None:
            print(
                f"  clock of {service:14s} {clock['offset_s'] * 1e3:+8.1f} ms (± {clock['uncertainty_s'] * 1e3:.1f} ms)"
            )
    for note in notes:
        print(f"  note: {note}")
    if problems:
        print("problems:")
        for p in problems:
            print(f"  - {p}")
    else:
        print("healthy")
    return 0 if not problems else 1
