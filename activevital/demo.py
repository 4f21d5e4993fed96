"""``activevital demo``: the whole simulated closed loop, every service its own OS process.

It starts a router on the default endpoint (``tcp/127.0.0.1:7447``; a free port when that one is
taken, ``--listen`` to choose) with the default robot id, so that ``activevital query vitals``,
``status``, ``record`` and ``doctor`` reach it without flags (when they cannot, it prints the flags).
Then the recorder, vitals, controller, arm, vision and camera services; it waits until each is alive
(liveliness), then starts the simulated radar, which owns the simulated clock. While the scenario runs
it prints one row per vitals window (true versus estimated HR and BR, the controller state and the
incidence angle).

At the end, or on SIGTERM, SIGHUP or SIGINT, it stops every process with SIGTERM (SIGKILL after a grace
period, reported); a demo killed outright (SIGKILL) takes its processes with it
(:func:`activevital.processes.die_with_parent`). At a normal end it scores the recording with the
paper's protocol and prints a summary (and, with ``--json``, one JSON object as the last line of
stdout).

All results are simulated: the summary names the scenario and seed that produce them."""

from __future__ import annotations

import json
import math
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from activevital import processes
from activevital.common import codec
from activevital.common.bus import DEFAULT_ENDPOINT, BusSettings, session
from activevital.common.errors import ActiveVitalError, BusError, ConfigError
from activevital.common.keys import Stream, check_robot_id
from activevital.common.messages import ControllerStatus, SimAck, SimTruth, VitalsEstimate
from activevital.processes import Proc

ANCHOR_MAX_AGE_S = 0.5
COMMAND_MAX_AGE_S = 0.5
LOCKSTEP_STEP_S = 0.05
"""[s] sensor time per lock-step step: one radar frame; a camera frame to the arm command it causes takes
one step and the arm's next tick (20-70 ms), the latency of a quick robot computer."""


@dataclass
class DemoOptions:
    """What the user asked for on the command line."""

    scenario: str = "unconstrained"
    paradigm: str = "active"
    duration_s: float = 75.0
    speed: float = 1.0
    seed: int | None = None
    record: Path | None = None
    algorithm: str = "activevital"
    json_output: bool = False
    orientation: str = "normal"
    listen: str | None = None
    robot_id: str | None = None
    view_port: int | None = None  # also run `activevital view` (the live Foxglove view) on this port
    lockstep: bool | None = None
    """None: lock-step whenever ``speed`` is not 1 (see :func:`lockstep_on`)."""
    lockstep_step_s: float = LOCKSTEP_STEP_S
    start_timeout_s: float = 90.0


def lockstep_on(options: DemoOptions) -> bool:
    """Whether the run is lock-step: as asked, else whenever ``speed`` is not 1 (at 1x the demo is the
    real-time rehearsal, every process keeping up with the world as it would on a robot)."""
    return options.lockstep if options.lockstep is not None else options.speed != 1.0


@dataclass
class _Live:
    """What the demo sees on the bus while the run goes on."""

    truths: list[SimTruth] = field(default_factory=list)
    estimates: list[VitalsEstimate] = field(default_factory=list)
    status: ControllerStatus | None = None
    acks: dict[str, SimAck] = field(default_factory=dict)  # lock-step: the last acknowledgement of each
    lock: threading.Lock = field(default_factory=threading.Lock)


def _fmt(v: float | None, width: int = 6) -> str:
    return f"{v:{width}.1f}" if v is not None and math.isfinite(v) else " " * (width - 2) + "--"


def run_demo(options: DemoOptions) -> int:
    """Run the demo; returns the exit code (0 when every process started, ran and stopped cleanly,
    128 + N when signal N stopped it, after every process it started was stopped)."""
    from activevital.sim.scenario import load_scenario

    scenario = load_scenario(options.scenario)
    seed = options.seed if options.seed is not None else scenario.seed
    if options.duration_s <= 0 or options.speed <= 0:
        raise ConfigError("--duration and --speed must be positive")
    lockstep = lockstep_on(options)
    if lockstep and not 0 < options.lockstep_step_s <= 1:
        raise ConfigError("--lockstep-step must be in (0, 1] s")
    from activevital.services.vitals import algorithms

    if options.algorithm not in algorithms.names():  # before any process starts or file is written
        raise ConfigError(
            f"--algorithm {options.algorithm!r}: unknown; choose one of {', '.join(algorithms.names())}"
        )
    # Sensor-time latency bounds scale with the speed in real time (the same wall latency is older in
    # sensor time); in lock-step no latency depends on the machine, so they are the 1x values.
    scale = 1.0 if lockstep else max(1.0, options.speed)
    robot_id = _robot_id(options)
    listen, connect = _endpoints(options.listen)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    record = options.record or Path("runs") / f"demo-{stamp}.mcap"
    record.parent.mkdir(parents=True, exist_ok=True)
    log_dir = record.with_suffix("").with_name(record.stem + "-logs")
    log_dir.mkdir(parents=True, exist_ok=True)
    out = sys.stdout
    say = (
        (lambda text: print(text, file=sys.stderr))
        if options.json_output
        else (lambda text: print(text, file=out))
    )

    say(
        f"ActiveVital demo (SIMULATED): scenario {scenario.name!r} seed {seed}, paradigm {options.paradigm}, "
        f"{options.duration_s:g} s at {options.speed:g}x "
        + (f"in lock-step ({options.lockstep_step_s:g} s steps)" if lockstep else "in real time")
        + f", algorithm {options.algorithm}"
    )

    procs: list[Proc] = []
    services: list[Proc] = []
    problems: list[str] = []
    live = _Live()
    with _stop_signals() as signals:
        try:
            try:
                router, listen, connect, taken = _start_router(
                    options.listen, listen, connect, robot_id, log_dir
                )
                procs.append(router)
                _, env, bus = processes.local_bus(robot_id, connect)
                say(f"  recording {record}   logs {log_dir}/   bus {connect}   robot {robot_id}")
                say(_reach_hint(connect, robot_id, taken))
                plan = [
                    ("recorder", ["record", "-o", str(record)]),
                    # a history of its own per run: the simulated clock starts at 0 every run
                    (
                        "vitals",
                        [
                            "vitals",
                            "--algorithm",
                            options.algorithm,
                            "--store",
                            str(log_dir / "vitals.sqlite"),
                        ],
                    ),
                    (
                        "controller",
                        [
                            "controller",
                            "--config",
                            str(_controller_config(scenario, options, scale, log_dir)),
                        ],
                    ),
                    # The arm refuses commands older than this in sensor time; it scales with the speed
                    # like the controller's anchor age (see _controller_config).
                    (
                        "arm",
                        [
                            "arm",
                            "--driver",
                            "sim",
                            "--max-command-age",
                            str(COMMAND_MAX_AGE_S * scale),
                        ],
                    ),
                    ("vision", ["vision", "--keypoints", "sim"]),
                    ("camera", ["camera", "--driver", "sim"]),
                ]
                if options.view_port is not None:
                    plan.append(("viewer", ["view", "--port", str(options.view_port)]))
                    say(f"  Foxglove live view: ws://127.0.0.1:{options.view_port} (layout deploy/foxglove/)")
                for name, args in plan:
                    services.append(processes.start(name, args, env, log_dir))
                    procs.append(services[-1])
                with session(bus) as zs:
                    processes.wait_alive(bus, zs, [n for n, _ in plan], procs, options.start_timeout_s)
                    subs = _watch(zs, bus, live)
                    radar_args = [
                        "radar-ingest",
                        "--driver",
                        "sim",
                        "--scenario",
                        options.scenario,
                        "--seed",
                        str(seed),
                        "--duration",
                        str(options.duration_s),
                        "--speed",
                        str(options.speed),
                    ]
                    if lockstep:
                        radar_args += ["--lockstep-step-s", str(options.lockstep_step_s)]
                    radar = processes.start("radar_ingest", radar_args, env, log_dir)
                    procs.append(radar)
                    services.append(radar)
                    processes.wait_alive(bus, zs, ["radar_ingest"], procs, options.start_timeout_s)
                    say(
                        f"{'t [s]':>7} {'HR true':>8} {'HR est':>7} {'BR true':>8} {'BR est':>7} {'state':>8} {'incid.':>7}  flags"
                    )
                    _run_until_done(options, lockstep, live, procs, say)
                    for sub in subs:
                        sub.undeclare()
            finally:
                # A signal from here on is the one already being served: stop, then report it.
                signals.stopping = True
                problems += _stop_all(procs)
        except _Signalled as stopped:
            signals.received = signals.received or stopped.signum
        if signals.received:
            name = signal.Signals(signals.received).name
            say(f"demo stopped by {name}: every process it started ({len(procs)}) was stopped")
            for p in problems:
                say(f"  problem: {p}")
            return 128 + signals.received

    summary = _summarise(options, scenario.name, seed, record, problems, lockstep)
    _print_summary(summary, say)
    if options.json_output:
        print(json.dumps(summary), file=out)
    return 0 if not problems else 1


def _stop_all(procs: list[Proc]) -> list[str]:
    """Stop every process, producers first so nothing new arrives, the recorder after every producer,
    the router last."""
    order = (
        [p for p in procs if p.name == "radar_ingest"]
        + [p for p in procs if p.name not in ("radar_ingest", "recorder", "router")]
        + [p for p in procs if p.name == "recorder"]
        + [p for p in procs if p.name == "router"]
    )
    producers = [p for p in order if p.name not in ("recorder", "router")]
    rest = [p for p in order if p.name in ("recorder", "router")]
    problems = processes.stop(producers)
    for p in rest:
        problems += processes.stop([p])
    return problems


class _Signalled(BaseException):
    """SIGTERM, SIGHUP or SIGINT reached the demo (a BaseException, like KeyboardInterrupt, so that no
    ``except Exception`` on the way swallows it)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@dataclass
class _Signals:
    stopping: bool = False
    received: int = 0


@contextmanager
def _stop_signals() -> Iterator[_Signals]:
    """While inside, SIGTERM (systemd, ``kill``, CI time-outs), SIGHUP (the terminal closed) and SIGINT
    (Ctrl-C) raise :class:`_Signalled` once; a signal that arrives while the demo is already stopping
    is noted and does not interrupt the stopping."""
    state = _Signals()

    def handler(signum: int, frame) -> None:
        if state.stopping or state.received:
            state.received = state.received or signum
            return
        state.received = signum
        raise _Signalled(signum)

    wanted = (signal.SIGTERM, signal.SIGHUP, signal.SIGINT)
    previous = {}
    if threading.current_thread() is threading.main_thread():  # signals reach the main thread only
        previous = {s: signal.signal(s, handler) for s in wanted}
    try:
        yield state
    finally:
        for s, old in previous.items():
            signal.signal(s, old)


def _robot_id(options: DemoOptions) -> str:
    """The demo's robot id: ``--robot-id``, else ``ACTIVEVITAL_ROBOT_ID``, else the default every other
    command uses, so that they find the demo without flags."""
    value = options.robot_id or os.environ.get("ACTIVEVITAL_ROBOT_ID") or BusSettings().robot_id
    try:
        return check_robot_id(value)
    except ValueError as exc:
        raise ConfigError(f"--robot-id: {exc}") from None


_TCP = re.compile(r"^tcp/(?P<host>\[[0-9a-fA-F:.]+\]|[^:/\[\]]+):(?P<port>\d{1,5})$")


def _endpoints(listen: str | None) -> tuple[str, str]:
    """(listen, connect) endpoints: ``--listen`` as given, else the default endpoint; a router listening
    on every address (0.0.0.0, [::]) is reached on loopback."""
    endpoint = listen or DEFAULT_ENDPOINT
    match = _TCP.match(endpoint)
    if not match or not 0 < int(match["port"]) < 65536:
        raise ConfigError(
            f"--listen {endpoint!r}: expected a TCP endpoint tcp/HOST:PORT, e.g. {DEFAULT_ENDPOINT}"
        )
    host = {"0.0.0.0": "127.0.0.1", "[::]": "[::1]"}.get(match["host"], match["host"])
    return endpoint, f"tcp/{host}:{match['port']}"


def _port(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


def _start_router(
    requested: str | None, listen: str, connect: str, robot_id: str, log_dir: Path
) -> tuple[Proc, str, str, str | None]:
    """Start the router on ``listen``; without ``--listen``, on a free port when the default one is
    taken. Returns (router, listen, connect, why the default was not used or None)."""
    env = processes.local_bus(robot_id, connect)[1]
    taken = None
    if requested is None and not processes.port_is_free(_port(listen)):
        taken = f"{listen} is in use"
        listen = connect = f"tcp/127.0.0.1:{processes.free_port()}"
        env = processes.local_bus(robot_id, connect)[1]
    for attempt in range(2):
        router = processes.start("router", ["router", "--listen", listen], env, log_dir)
        try:
            processes.wait_port(_port(listen), router, 30.0)
            return router, listen, connect, taken
        except BusError as exc:
            processes.stop([router])
            if requested is not None:
                raise BusError(
                    f"--listen {requested}: the router cannot listen there (in use?): {exc}"
                ) from None
            if attempt == 1:
                raise
            # Someone took the default port between the check and the router's bind: a free one.
            taken = f"{listen} was taken while the demo started"
            listen = connect = f"tcp/127.0.0.1:{processes.free_port()}"
            env = processes.local_bus(robot_id, connect)[1]
    raise AssertionError("unreachable")


def _reach_hint(connect: str, robot_id: str, taken: str | None) -> str:
    """The line that tells the user how another shell reaches this demo: no flags when the demo is
    where a plain ``activevital status`` looks (this shell's environment), else the exact flags."""
    from activevital.common.bus import bus_settings_from_env

    try:
        plain = bus_settings_from_env()
        flags = []
        if plain.connect != [connect]:
            flags += ["--connect", connect]
        if plain.robot_id != robot_id:
            flags += ["--robot-id", robot_id]
    except ConfigError:
        flags = ["--connect", connect, "--robot-id", robot_id]
    if not flags:
        return "  other shells reach it with no flags: activevital query vitals | status | record -o FILE | doctor"
    why = f" ({taken})" if taken else ""
    return (
        f"  other shells reach it with: activevital query vitals {' '.join(flags)}{why}"
        f"  (the same flags for status, record, doctor)"
    )


def _controller_config(scenario, options: DemoOptions, scale: float, folder: Path) -> Path:
    """The controller's settings for this run: the simulated camera's calibration and the arm's limits."""
    from activevital.evaluation.alignment import controller_settings_for

    control = controller_settings_for(scenario, options.orientation, options.paradigm)
    # Staleness is judged in sensor time; faster than real time, the same wall-clock latency of the
    # processes is `speed` times older in sensor time, so the bound scales with the speed (`scale`).
    control = control.model_copy(update={"anchor_max_age_s": ANCHOR_MAX_AGE_S * scale})
    path = folder / "controller.json"
    path.write_text(json.dumps({"control": control.model_dump(mode="json")}, indent=2))
    return path


def _watch(zs, bus: BusSettings, live: _Live) -> list:
    def on(kind):
        def callback(sample) -> None:
            try:
                message = codec.decode(sample.payload.to_bytes(), kind)
            except ActiveVitalError:
                return
            with live.lock:
                if kind is SimTruth:
                    live.truths.append(message)
                elif kind is VitalsEstimate:
                    live.estimates.append(message)
                elif kind is SimAck:
                    known = live.acks.get(message.service)
                    if known is None or message.index > known.index:
                        live.acks[message.service] = message
                else:
                    live.status = message

        return callback

    return [
        zs.declare_subscriber(bus.key(Stream.SIM_TRUTH), on(SimTruth)),
        zs.declare_subscriber(bus.key(Stream.VITALS_ESTIMATE), on(VitalsEstimate)),
        zs.declare_subscriber(bus.key(Stream.CONTROLLER_STATUS), on(ControllerStatus)),
        zs.declare_subscriber(bus.key(Stream.SIM_ACK), on(SimAck)),
    ]


def _run_until_done(options: DemoOptions, lockstep: bool, live: _Live, procs: list[Proc], say) -> None:
    """Print windows as they come; return when the scenario's sensor time has run out."""
    end_ns = int(options.duration_s * 1e9)
    printed = 0
    last_progress = time.monotonic()
    last_truth_ns = -1
    # Lock-step runs as fast as the slowest process allows: only a stall (no progress) ends it early.
    wall_budget = math.inf if lockstep else options.duration_s / options.speed + 60.0
    started = time.monotonic()
    while True:
        for p in procs:
            if p.popen.poll() is not None:
                raise ActiveVitalError(
                    f"{p.name} died during the run (code {p.popen.returncode}); see {p.log_path}"
                )
        with live.lock:
            fresh = live.estimates[printed:]
            truths = list(live.truths[-200:]) if fresh else []
            status = live.status
            newest = live.truths[-1].header.stamp_ns if live.truths else -1
        for e in fresh:
            true_hr, true_br = _truth_rates(truths, e.window_start_ns, e.window_end_ns)
            state = status.state.value if status else "-"
            incidence = truths[-1].incidence_deg if truths else None
            say(
                f"{e.header.stamp_ns / 1e9:7.1f} {_fmt(true_hr, 8)} {_fmt(e.hr_bpm, 7)} {_fmt(true_br, 8)} "
                f"{_fmt(e.br_bpm, 7)} {state:>8} {_fmt(incidence, 7)}  {','.join(e.flags)}"
            )
        printed += len(fresh)
        if newest != last_truth_ns:
            last_truth_ns, last_progress = newest, time.monotonic()
        # Done when the truth clock reached the end and the last window had time to arrive.
        if newest >= end_ns - int(0.2e9) and time.monotonic() - last_progress > 1.0 + 2.0 / options.speed:
            return
        if time.monotonic() - last_progress > 30.0 or time.monotonic() - started > wall_budget:
            raise ActiveVitalError(f"the simulation stopped making progress{_behind(live)}; see the logs")
        time.sleep(0.1)


def _behind(live: _Live) -> str:
    """Lock-step: which participants acknowledged the fewest steps, and what each had published."""
    with live.lock:
        acks = dict(live.acks)
    if not acks:
        return ""
    last = min(a.index for a in acks.values())
    parts = [
        f"{name} at step {a.index} (published {dict(sorted(a.published.items()))})"
        for name, a in sorted(acks.items())
        if a.index == last
    ]
    ahead = ", ".join(f"{name} {a.index}" for name, a in sorted(acks.items()) if a.index != last)
    return f" (lock-step: {'; '.join(parts)} behind{'; ahead: ' + ahead if ahead else ''})"


def _truth_rates(truths: list[SimTruth], start_ns: int, end_ns: int) -> tuple[float | None, float | None]:
    inside = [t for t in truths if start_ns <= t.header.stamp_ns <= end_ns]
    if not inside:
        return None, None
    return sum(t.hr_bpm for t in inside) / len(inside), sum(t.br_bpm for t in inside) / len(inside)


def _summarise(
    options: DemoOptions, scenario: str, seed: int, record: Path, problems: list[str], lockstep: bool
) -> dict:
    from activevital.evaluation.offline import alignment_summary, load_run, score_run

    run = load_run(record)
    metrics = score_run(run)
    summary = {
        "simulated": True,
        "scenario": scenario,
        "seed": seed,
        "paradigm": options.paradigm,
        "orientation": options.orientation,
        "algorithm": options.algorithm,
        "duration_s": options.duration_s,
        "speed": options.speed,
        "lockstep": lockstep,
        "lockstep_step_s": options.lockstep_step_s if lockstep else None,
        **metrics,
        "alignment": alignment_summary(run, d_ref_m=_standoff(options)),
        "recording": str(record),
        "problems": problems,
    }
    return summary


def _standoff(options: DemoOptions) -> float:
    """[m] the distance the controller regulates to in this paradigm (depth errors are against it)."""
    from activevital.services.controller.core import ControllerSettings

    defaults = ControllerSettings()
    return defaults.proximity_distance_m if options.paradigm == "proximity" else defaults.d_ref_m


def _print_summary(summary: dict, say) -> None:
    a = summary["alignment"]
    say("")
    say(
        f"summary (SIMULATED, scenario {summary['scenario']!r}, seed {summary['seed']}, paradigm {summary['paradigm']}):"
    )
    say(
        f"  HR  MAE {_fmt(summary['hr_mae_bpm'])} bpm  RMSE {_fmt(summary['hr_rmse_bpm'])} bpm over the windows the gate trusts"
        f" (hr_valid {summary.get('hr_valid', '-')})"
    )
    if summary.get("hr_all_windows"):
        say(
            f"  HR  MAE {_fmt(summary['hr_all_mae_bpm'])} bpm over every window ({summary['hr_all_windows']}, ungated)"
        )
    say(f"  BR  MAE {_fmt(summary['br_mae_bpm'])} /min")
    say(
        f"  BI  MAE {_fmt(summary['bi_mae_s'], 6)} s  RMSE {_fmt(summary['bi_rmse_s'], 6)} s over {summary['bi_intervals']} intervals"
    )
    say(
        f"  alignment: aligned={a['aligned']} time_to_align={_fmt(a['time_to_align_s'])} s  lateral={_fmt(_cm(a['lateral_error_m']))} cm "
        f"vertical={_fmt(_cm(a['vertical_error_m']))} cm depth={_fmt(_cm(a['depth_error_m']))} cm incidence={_fmt(a['incidence_deg'])} deg"
    )
    say(f"  recording: {summary['recording']}")
    for p in summary["problems"]:
        say(f"  problem: {p}")


def _cm(v: float | None) -> float | None:
    return None if v is None else 100.0 * v
