"""The one ``activevital`` command: a subcommand per service and tool.

Argument parsing lives here and only here; each subcommand builds its settings once (defaults <
``--config`` file < environment < command line) and hands them to the module's ``main(settings)``.
A service's flags are generated from its pydantic settings model (every setting has one, e.g.
``--pipeline.window-s``; ``activevital vitals --help`` lists them), so a new setting needs no edit here.
Every subcommand parses its own options wherever they stand, refuses an unknown one and answers
``--help`` without running. A user mistake (bad file, bad value, unknown option) prints one line
``activevital: error: ...`` and exits 2, without a traceback.

Adding a subcommand: ``p = add("name", _cmd_name, "help")`` in :func:`build_parser`, then its
``p.add_argument(...)`` lines (or ``settings="module:Model"`` for generated flags). Adding a benchmark:
one line in ``activevital.benchmarks.bench.BENCHMARKS``.
"""

from __future__ import annotations

import argparse
import contextlib
import faulthandler
import importlib
import itertools
import json
import logging
import math
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from activevital.common.errors import ActiveVitalError


class _LazySubParsers(argparse._SubParsersAction):
    """Subcommands whose options are added only when the subcommand is parsed.

    Building a service's flags imports its settings model (and numpy, scipy...); deferring it keeps
    ``activevital status`` and ``activevital --help`` fast. ``pending`` maps a name to the function
    that fills its parser.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.pending: dict[str, Callable[[argparse.ArgumentParser], None]] = {}

    def __call__(self, parser, namespace, values, option_string=None) -> None:  # type: ignore[override]
        populate = self.pending.pop(values[0], None) if values else None
        if populate is not None:
            populate(self._name_parser_map[values[0]])
        super().__call__(parser, namespace, values, option_string)


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` with lazy subcommands, no abbreviated options and one-line errors.

    ``intermixed`` (set on a subcommand with two optional positionals, e.g. ``export vitals [FILE]``)
    parses its positionals wherever they stand among the options: plain argparse gives every
    positional its value from the first run of positionals, so ``export vitals --csv ... FILE`` would
    leave ``FILE`` unrecognised.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("allow_abbrev", False)  # generated flags share prefixes (--duration, --duration-s)
        super().__init__(*args, **kwargs)
        self.register("action", "parsers", _LazySubParsers)
        self.intermixed = False
        self._intermixing = False

    def parse_known_args(  # type: ignore[override]
        self, args: Sequence[str] | None = None, namespace: argparse.Namespace | None = None
    ) -> tuple[argparse.Namespace, list[str]]:
        """As argparse's, or :meth:`parse_known_intermixed_args` for an ``intermixed`` parser."""
        if not self.intermixed or self._intermixing:
            return super().parse_known_args(args, namespace)
        self._intermixing = True  # the intermixed parse calls parse_known_args itself (Python 3.11)
        try:
            return self.parse_known_intermixed_args(args, namespace)
        finally:
            self._intermixing = False

    def error(self, message: str) -> Any:  # type: ignore[override]
        """One ``activevital: error:`` line naming the subcommand, and exit code 2."""
        command = self.prog.removeprefix("activevital").strip()
        where = f"{command}: " if command else ""
        self.exit(2, f"activevital: error: {where}{message} (see `{self.prog} --help`)\n")


def populate_on_use(
    subparsers: Any, name: str, populate: Callable[[argparse.ArgumentParser], None], lazy: bool = True
) -> None:
    """Fill subcommand ``name``'s parser with ``populate`` when it is parsed (now, unless ``lazy``)."""
    if lazy and isinstance(subparsers, _LazySubParsers):
        subparsers.pending[name] = populate
    else:
        populate(subparsers.choices[name])


def _models(*specs: str) -> list[Any]:
    """The settings classes named ``module:Class``."""
    out = []
    for spec in specs:
        module, _, cls = spec.partition(":")
        out.append(getattr(importlib.import_module(module), cls))
    return out


def _bus_args(p: argparse.ArgumentParser) -> None:
    from activevital.common.settings import add_settings_arguments

    p.add_argument("--config", type=Path, help="settings file (JSON or TOML), same nesting as the settings")
    p.add_argument("--log-level", default="INFO", help="logging level (DEBUG, INFO, WARNING)")
    add_settings_arguments(p, _bus_only_model(), title="bus")


def _bus_only_model() -> Any:
    """A settings model holding only ``bus``: what the bus clients (query, status, doctor) build."""
    from pydantic import BaseModel, Field

    from activevital.common.bus import BusSettings

    class BusOnly(BaseModel):
        bus: BusSettings = Field(default_factory=BusSettings)

    return BusOnly


def _settings(model, service: str, a: argparse.Namespace, values: dict[str, Any] | None = None):
    """``model`` built from defaults < --config < environment < the flags given (< ``values``)."""
    from activevital.common.settings import _merge, build_settings, settings_values

    return build_settings(model, service, a.config, _merge(settings_values(a), values or {}))


# --------------------------------------------------------------------------------------------------
# services (their flags: the generated ones of build_parser, plus the few hand-written here)


def _cmd_router(a: argparse.Namespace) -> int:
    from activevital.router import RouterSettings, main

    return main(_settings(RouterSettings, "router", a))


def _cmd_radar_ingest(a: argparse.Namespace) -> int:
    from activevital.services.radar_ingest.service import RadarIngestSettings, main

    return main(_settings(RadarIngestSettings, "radar_ingest", a))


def _cmd_camera(a: argparse.Namespace) -> int:
    from activevital.services.vision.camera import CameraSettings, main

    return main(_settings(CameraSettings, "camera", a))


def _cmd_vision(a: argparse.Namespace) -> int:
    from activevital.services.vision.service import VisionSettings, main

    given = vars(a)
    implied = (
        {"keypoints": "vitpose"} if given.get("setting:model") and not given.get("setting:keypoints") else {}
    )
    return main(_settings(VisionSettings, "vision", a, implied))


def _cmd_controller(a: argparse.Namespace) -> int:
    from activevital.services.controller.service import ControllerServiceSettings, main

    return main(_settings(ControllerServiceSettings, "controller", a))


def _cmd_arm(a: argparse.Namespace) -> int:
    if a.driver == "ros2":
        from activevital.services.controller.arms.ros2 import Ros2ArmSettings, main
    else:
        from activevital.services.controller.arms.sim import ArmSettings as Ros2ArmSettings  # type: ignore[assignment]
        from activevital.services.controller.arms.sim import main  # type: ignore[assignment]
    return main(_settings(Ros2ArmSettings, "arm", a, {"driver": a.driver}))


def _cmd_vitals(a: argparse.Namespace) -> int:
    from activevital.services.vitals.service import VitalsServiceSettings, main

    return main(_settings(VitalsServiceSettings, "vitals", a))


def _cmd_record(a: argparse.Namespace) -> int:
    from activevital.services.recorder.record import RecorderSettings, main, parse_duration, parse_size

    splits = {
        "max_size_bytes": parse_size(a.max_size) if a.max_size else None,
        "max_duration_s": parse_duration(a.max_duration) if a.max_duration else None,
    }
    return main(
        _settings(RecorderSettings, "recorder", a, {k: v for k, v in splits.items() if v is not None})
    )


def _cmd_view(a: argparse.Namespace) -> int:
    from activevital.services.viewer.service import ViewerSettings, main

    return main(_settings(ViewerSettings, "viewer", a))


def _cmd_replay(a: argparse.Namespace) -> int:
    from activevital.services.recorder.replay import ReplaySettings, main

    return main(_settings(ReplaySettings, "replay", a, {"input": a.input}))


# --------------------------------------------------------------------------------------------------
# tools


def _cmd_demo(a: argparse.Namespace) -> int:
    from activevital.demo import DemoOptions, run_demo

    options = DemoOptions(
        scenario=a.scenario,
        paradigm=a.paradigm,
        duration_s=a.duration,
        speed=a.speed,
        seed=a.seed,
        record=a.record,
        algorithm=a.algorithm,
        json_output=a.json,
        orientation=a.orientation,
        listen=a.listen,
        robot_id=a.robot_id,
        view_port=a.view,
        lockstep=a.lockstep,
        lockstep_step_s=a.lockstep_step,
    )
    return run_demo(options)


def _cmd_evaluate(a: argparse.Namespace) -> int:
    from activevital.evaluation.offline import evaluate_recording, print_report

    report = evaluate_recording(
        a.recording,
        algorithm=a.algorithm,
        reference=a.reference,
        reference_kind=a.reference_kind,
        window_s=a.window,
        reference_fs=a.reference_fs,
        reference_column=a.reference_column,
        reference_time_column=a.reference_time_column,
        reference_offset_s=a.reference_offset,
        reference_invert=a.reference_invert or None,
        windows=a.windows,
        plot=a.plot,
    )
    if report.get("references_ignored"):
        print(
            f"activevital: warning: evaluate: --reference not used: {report['references_ignored']}",
            file=sys.stderr,
        )
    if a.json:
        print(json.dumps(report))
    else:
        print_report(report)
    return 0


def _cmd_query(a: argparse.Namespace) -> int:
    from activevital.tools import query_vitals

    return query_vitals(_bus_settings(a), history_s=a.history, as_json=a.json, timeout_s=a.timeout)


def _cmd_alarms(a: argparse.Namespace) -> int:
    from activevital.monitor import acknowledge_alarm, list_alarms

    if a.action == "ack":
        if not a.alarm_id:
            from activevital.common.errors import ConfigError

            raise ConfigError("alarms ack: name the alarm to acknowledge (activevital alarms ack ID)")
        return acknowledge_alarm(_bus_settings(a), a.alarm_id, as_json=a.json, timeout_s=a.timeout)
    return list_alarms(_bus_settings(a), time_range=a.time, as_json=a.json, timeout_s=a.timeout)


def _cmd_export(a: argparse.Namespace) -> int:
    from activevital.common.errors import ConfigError

    # `export` holds both kinds: `export vitals ...` (CSV / EDF+) and `export --foxglove IN OUT`.
    if a.foxglove:
        if a.what:
            raise ConfigError("export: either `export vitals ...` or `export --foxglove IN OUT`, not both")
        from activevital.services.viewer.export import export_foxglove

        source, target = Path(a.foxglove[0]), Path(a.foxglove[1])
        if target.is_dir():  # refused before the export runs, not at its final rename
            raise ConfigError(
                f"export --foxglove: {target} is a directory; name the file to write, e.g. "
                f"{target / (source.stem + '.foxglove.mcap')}"
            )
        result = export_foxglove(source, target, overwrite=a.force)
        print(json.dumps(result) if a.json else f"wrote {result['output']}: {result['topics']}")
        return 0
    if a.what != "vitals":
        raise ConfigError("export: say what: `export vitals ...` or `export --foxglove IN.mcap OUT.mcap`")
    if a.start is None or a.end is None or a.output is None:
        raise ConfigError("export vitals: --from, --to and -o are required")
    from activevital.export import ExportRequest, export_vitals

    if not (a.csv or a.edf):
        raise ConfigError("export vitals: choose the format, --csv or --edf")
    request = ExportRequest(
        start=a.start, end=a.end, fmt="edf" if a.edf else "csv", source=a.source, output=a.output
    )
    return export_vitals(request, _bus_settings(a), timeout_s=a.timeout)


def _cmd_dashboard(a: argparse.Namespace) -> int:
    from activevital.dashboard.server import DashboardSettings, main

    return main(_settings(DashboardSettings, "dashboard", a))


def _cmd_status(a: argparse.Namespace) -> int:
    from activevital.tools import show_status

    return show_status(_bus_settings(a), as_json=a.json, timeout_s=a.timeout)


def _cmd_doctor(a: argparse.Namespace) -> int:
    from activevital.doctor import run_doctor

    expect = [e.strip() for e in a.expect.split(",") if e.strip()]
    return run_doctor(
        _bus_settings(a),
        expect=expect,
        as_json=a.json,
        timeout_s=a.timeout,
        max_clock_skew_s=a.max_clock_skew,
    )


def _cmd_import(a: argparse.Namespace) -> int:
    if a.kind == "iq":
        from activevital.importers import import_slowtime_file

        return import_slowtime_file(
            a.path,
            a.output,
            fmt=a.format,
            sample_rate_hz=a.fs,
            columns=a.columns.split(",") if a.columns else None,
            time_column=a.time_column,
            carrier_frequency_hz=a.carrier_hz,
            resample_hz=a.resample,
            range_m=a.range_m,
            range_bin=a.range_bin,
        )
    if a.kind in ("schellenberger2020", "yoo2021"):
        from activevital.importers import import_dataset

        return import_dataset(
            a.kind, a.path, a.output, participant=a.participant, ecg_lead=a.ecg_lead, resample_hz=a.resample
        )
    from activevital.tools import import_recording

    return import_recording(a.kind, a.path, a.output, cfg=a.cfg, device=a.device)


def _cmd_info(a: argparse.Namespace) -> int:
    from activevital.services.recorder.info import recording_info

    return recording_info(a.recordings, as_json=a.json)


def _cmd_recover(a: argparse.Namespace) -> int:
    from activevital.common.errors import ConfigError, RecordingError
    from activevital.tools import recover_recording

    if a.recording.is_dir():
        raise RecordingError(f"{a.recording}: is a directory, not a recording (give an MCAP file)")
    # the default output recover_recording writes to
    target = a.output or a.recording.with_name(a.recording.stem + ".recovered.mcap")
    if target.is_dir():
        raise ConfigError(f"recover: {target} is a directory; name the file to write with -o")
    if target.exists() and not a.force and target.resolve() != a.recording.resolve():
        raise ConfigError(f"recover: {target} exists; remove it or pass --force")
    return recover_recording(a.recording, a.output)


def _cmd_bench(a: argparse.Namespace) -> int:
    from activevital.benchmarks.bench import run_bench

    return run_bench(a)


def _bus_settings(a: argparse.Namespace):
    from activevital.common.settings import build_settings, settings_values

    return build_settings(_bus_only_model(), "client", a.config, settings_values(a)).bus


def _seconds(text: str) -> float:
    """An argparse type: a positive, finite number of seconds (a wait of 0, NaN or inf s makes no sense)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number of seconds") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected a positive, finite number of seconds")
    return value


# --------------------------------------------------------------------------------------------------


def build_parser(lazy: bool = True) -> argparse.ArgumentParser:
    """The argument parser of the ``activevital`` command.

    With ``lazy`` (the command line) a subcommand's generated flags are added when it is parsed; with
    ``lazy=False`` every parser is complete at once (what tests and documentation inspect).
    """
    parser = Parser(
        prog="activevital", description="ActiveVital: contactless vital signs from a robot-mounted radar."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(
        name: str,
        handler: Callable[[argparse.Namespace], int],
        help_text: str,
        bus: bool = True,
        settings: Sequence[str] = (),
        skip: Sequence[str] = (),
        aliases: dict[str, list[str]] | None = None,
        intermixed: bool = False,
    ) -> argparse.ArgumentParser:
        """A subcommand; ``settings`` names its pydantic models (``module:Class``), whose every field
        becomes a flag (``skip``: fields given hand-written arguments; ``aliases``: short names;
        ``intermixed``: positionals anywhere among the options, see :class:`Parser`)."""
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(handler=handler)
        if isinstance(p, Parser):
            p.intermixed = intermixed
        if bus or settings:
            p.add_argument(
                "--config", type=Path, help="settings file (JSON or TOML), same nesting as the settings"
            )
            p.add_argument("--log-level", default="INFO", help="logging level (DEBUG, INFO, WARNING)")
        else:
            p.add_argument("--log-level", default="WARNING", help="logging level")

        def populate(q: argparse.ArgumentParser) -> None:
            from activevital.common.settings import add_settings_arguments

            models = _models(*settings) if settings else [_bus_only_model()]
            add_settings_arguments(q, models, skip=skip, aliases=aliases)

        if bus or settings:
            populate_on_use(sub, name, populate, lazy)
        return p

    add(
        "router",
        _cmd_router,
        "run the robot's local Zenoh router (every process connects to it)",
        settings=["activevital.router:RouterSettings"],
    )
    add(
        "radar-ingest",
        _cmd_radar_ingest,
        "publish one radar's frames and configuration",
        settings=["activevital.services.radar_ingest.service:RadarIngestSettings"],
        aliases={
            "duration_s": ["--duration"],
            "sample_rate_hz": ["--fs"],
            "carrier_frequency_hz": ["--carrier-hz"],
            "iq_format": ["--format"],
        },
    )
    add(
        "camera",
        _cmd_camera,
        "publish an RGB-D camera (run where the camera is plugged in)",
        settings=["activevital.services.vision.camera:CameraSettings"],
    )
    add(
        "vision",
        _cmd_vision,
        "keypoints and chest anchor from the camera's images (--model implies --keypoints vitpose)",
        settings=["activevital.services.vision.service:VisionSettings"],
    )
    add(
        "controller",
        _cmd_controller,
        "align the radar to the chest",
        settings=["activevital.services.controller.service:ControllerServiceSettings"],
        aliases={
            "control.paradigm": ["--paradigm"],
            "control.orientation": ["--orientation"],
            "control.d_ref_m": ["--d-ref"],
            "control.anchor_max_age_s": ["--anchor-max-age"],
        },
    )
    p = add(
        "arm",
        _cmd_arm,
        "an arm driver: the simulated arm or a ROS 2 bridge",
        settings=[
            "activevital.services.controller.arms.sim:ArmSettings",
            "activevital.services.controller.arms.ros2:Ros2ArmSettings",
        ],
        skip=["driver"],
        aliases={"max_command_age_s": ["--max-command-age"]},
    )
    p.add_argument("--driver", choices=["sim", "ros2"], default="sim", help="which arm (default sim)")
    add(
        "vitals",
        _cmd_vitals,
        "breathing and heart rate from the radar frames",
        settings=["activevital.services.vitals.service:VitalsServiceSettings"],
        aliases={"pipeline.algorithm": ["--algorithm"], "alarms.apnea_s": ["--apnea"]},
    )
    p = add(
        "record",
        _cmd_record,
        "record every key of the robot to MCAP",
        settings=["activevital.services.recorder.record:RecorderSettings"],
        aliases={"output": ["-o", "--output"], "duration_s": ["--duration"]},
    )
    p.add_argument(
        "--max-size",
        help="split: a new file (named by its UTC start time) past this size, e.g. 2G (or --max-size-bytes)",
    )
    p.add_argument(
        "--max-duration",
        help="split: a new file (named by its UTC start time) after this long, e.g. 10m (or --max-duration-s)",
    )
    p = add(
        "replay",
        _cmd_replay,
        "publish a recording on the same keys with the same stamps",
        settings=["activevital.services.recorder.replay:ReplaySettings"],
        skip=["input"],
        aliases={"start_s": ["--start"], "end_s": ["--end"]},
    )
    p.add_argument("input", type=Path, help="MCAP recording")

    add(
        "view",
        _cmd_view,
        "the robot live in Foxglove (WebSocket protocol; wss with --tls-cert/--tls-key)",
        settings=["activevital.services.viewer.service:ViewerSettings"],
    )
    p = add("demo", _cmd_demo, "the whole simulated closed loop as separate processes", bus=False)
    p.add_argument("--scenario", default="unconstrained", help="built-in scenario name or JSON file")
    p.add_argument("--paradigm", choices=["static", "proximity", "active"], default="active")
    p.add_argument("--orientation", choices=["normal", "translation"], default="normal")
    p.add_argument("--duration", type=float, default=75.0, help="simulated duration [s]")
    p.add_argument("--speed", type=float, default=1.0, help="simulated seconds per wall second")
    p.add_argument("--seed", type=int)
    p.add_argument("--algorithm", default="activevital")
    p.add_argument("--record", type=Path, help="MCAP file to write (default: runs/demo-TIME.mcap)")
    p.add_argument("--json", action="store_true", help="last stdout line: one JSON object")
    p.add_argument(
        "--view",
        type=int,
        nargs="?",
        const=8765,
        metavar="PORT",
        help="also serve the live Foxglove view on ws://127.0.0.1:PORT (default 8765)",
    )
    p.add_argument(
        "--listen",
        help="the demo router's endpoint (default tcp/127.0.0.1:7447, or a free port when that is taken)",
    )
    p.add_argument("--robot-id", help="robot id of the demo (default: ACTIVEVITAL_ROBOT_ID, else robot0)")
    p.add_argument(
        "--lockstep",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="the simulated clock advances a step only when every service handled the one before: the "
        "same results on an idle or a loaded machine (default: on whenever --speed is not 1)",
    )
    p.add_argument("--lockstep-step", type=float, default=0.05, help="lock-step step [s of sensor time]")

    p = add("evaluate", _cmd_evaluate, "recompute vitals from a recording and score them", bus=False)
    p.add_argument("recording", type=Path)
    p.add_argument("--algorithm", default=None)
    p.add_argument(
        "--reference",
        type=Path,
        action="append",
        help="reference CSV (ECG, PPG, respiration belt, or time [s] + HR or BR); repeatable, e.g. one "
        "ECG and one belt; kind, rate and column from a JSON sidecar FILE.json or the options below; a "
        "simulated recording is scored by its sim/truth instead (the references are still read and "
        "checked, and the report says references_ignored)",
    )
    p.add_argument(
        "--reference-kind",
        choices=["ecg", "ppg", "resp", "hr", "br"],
        help="what the reference holds (default: its sidecar's kind, else br)",
    )
    p.add_argument("--reference-fs", type=float, help="sample rate of an ECG/PPG/resp reference [Hz]")
    p.add_argument("--reference-column", help="the reference's value column (header name or 0-based index)")
    p.add_argument("--reference-time-column", help="hr/br: the time column [s] (default: column 0)")
    p.add_argument(
        "--reference-offset",
        type=float,
        help="stamp-clock time of the reference's first sample [s] (default 0)",
    )
    p.add_argument(
        "--reference-invert",
        action="store_true",
        help="negate an ECG/PPG/resp waveform before peak detection (a belt that slackens on inhalation)",
    )
    p.add_argument(
        "--window",
        type=float,
        help="analysis window [s] (default 20, at least 2; the whole record if shorter, which needs 10 s)",
    )
    p.add_argument(
        "--windows",
        action="store_true",
        help="also list every window: BR, HR, its quality and whether the gate trusted it, HR / BR, the "
        "breath intervals' spread, flags (JSON: per_window)",
    )
    p.add_argument(
        "--plot",
        type=Path,
        metavar="PNG",
        help="draw every window's HR (trusted ones filled) and BR over time into this PNG (needs matplotlib)",
    )
    p.add_argument("--json", action="store_true")

    p = add("query", _cmd_query, "ask a running vitals service")
    p.add_argument("what", choices=["vitals"])
    p.add_argument("--history", type=float, help="the estimates of the last S seconds")
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=_seconds, default=3.0, help="replies [s] (the router: at least 3 s)")

    p = add(
        "alarms",
        _cmd_alarms,
        "list the vitals alarms, or acknowledge one (alarms ack ID)",
        intermixed=True,
    )
    p.add_argument("action", nargs="?", choices=["list", "ack"], default="list")
    p.add_argument("alarm_id", nargs="?", help="ack: the alarm's id (alarms list shows it)")
    p.add_argument("--time", help="list: every alarm of a range, e.g. '[now(-24h)..]' (default: open ones)")
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=_seconds, default=3.0, help="replies [s] (the router: at least 3 s)")

    p = add(
        "export",
        _cmd_export,
        "export vitals (history or a recording) as CSV or EDF+, or a recording for Foxglove (--foxglove IN OUT)",
        intermixed=True,
    )
    p.add_argument("what", nargs="?", choices=["vitals"], help="vitals: estimates as CSV or EDF+")
    p.add_argument("source", nargs="?", type=Path, help="an MCAP recording (default: the live history)")
    p.add_argument("--from", dest="start", help="vitals: start: seconds, now(-1h) or RFC 3339 (required)")
    p.add_argument("--to", dest="end", help="vitals: end: seconds, now() or RFC 3339 (required)")
    kind = p.add_mutually_exclusive_group()
    kind.add_argument("--csv", action="store_true", help="CSV: estimates, breaths, statistics, alarms")
    kind.add_argument(
        "--edf", action="store_true", help="EDF+: HR, BR, breath intervals; alarms as annotations"
    )
    p.add_argument("-o", "--output", type=Path, help="vitals: file to write (required)")
    p.add_argument("--timeout", type=_seconds, default=10.0, help="history queries [s]")
    p.add_argument(
        "--foxglove",
        nargs=2,
        metavar=("IN", "OUT"),
        help="a recording rewritten in Foxglove's schemas (images, plots, 3-D)",
    )
    p.add_argument("--force", action="store_true", help="foxglove: overwrite OUT")
    p.add_argument("--json", action="store_true", help="foxglove: print the result as one JSON object")

    add(
        "dashboard",
        _cmd_dashboard,
        "serve the caregiver page: live HR/BR, waveform, alarms, 24 h trend (http://127.0.0.1:8470/)",
        settings=["activevital.dashboard.server:DashboardSettings"],
    )

    p = add("status", _cmd_status, "list the live services and their status")
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=_seconds, default=2.0, help="replies [s] (the router: at least 3 s)")

    p = add("doctor", _cmd_doctor, "check a deployment: router, services, stream rates, clocks")
    p.add_argument(
        "--expect",
        default="radar_ingest,camera,vision,controller,arm,vitals",
        help="comma-separated services that must be alive",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument(
        "--timeout",
        type=_seconds,
        default=5.0,
        help="seconds to watch the streams (the router: at least 3 s)",
    )
    p.add_argument(
        "--max-clock-skew", type=_seconds, default=0.05, help="allowed clock difference between computers [s]"
    )

    p = add("import", _cmd_import, "convert a real radar capture to an MCAP recording", bus=False)
    p.add_argument("kind", choices=["dca1000", "infineon", "iq", "schellenberger2020", "yoo2021"])
    p.add_argument("path", type=Path)
    p.add_argument("--cfg", type=Path, help="dca1000: the TI mmWave .cfg the capture was made with")
    p.add_argument("--device", default=None, help="dca1000: TI family")
    p.add_argument("--fs", type=float, help="iq: slow-time sample rate [Hz] (or the file's JSON sidecar)")
    p.add_argument("--format", choices=["csv", "npy", "mat"], help="iq: file format (default: suffix)")
    p.add_argument("--columns", help="iq: I and Q columns or .mat variables, e.g. 'I,Q' or '1,3'")
    p.add_argument("--time-column", help="iq: CSV time column [s]; must agree with --fs within 5 %%")
    p.add_argument(
        "--carrier-hz", type=float, help="iq: radar carrier [Hz] (default 60e9; rates do not use it)"
    )
    p.add_argument(
        "--resample",
        type=float,
        help="iq, schellenberger2020: resample to this rate [Hz] (dataset default 20)",
    )
    p.add_argument("--participant", type=int, help="yoo2021: participant number (1-50)")
    p.add_argument(
        "--ecg-lead", type=int, choices=[1, 2], help="schellenberger2020: ECG lead (default: the authors')"
    )
    p.add_argument("--range-m", type=float, help="iq: range of the chest [m], when known")
    p.add_argument("--range-bin", type=int, help="iq: chest range bin of the source, when known")
    p.add_argument("-o", "--output", type=Path, required=True)

    p = add(
        "info", _cmd_info, "keys, types, counts, rates, duration and size per key of MCAP files", bus=False
    )
    p.add_argument("recordings", type=Path, nargs="+")
    p.add_argument("--json", action="store_true", help="one JSON object per file")

    p = add(
        "recover", _cmd_recover, "rewrite a recording cut short (recorder killed) with its index", bus=False
    )
    p.add_argument("recording", type=Path)
    p.add_argument("-o", "--output", type=Path, help="default: RECORDING.recovered.mcap")
    p.add_argument("--force", action="store_true", help="overwrite an existing output")

    p = add(
        "bench", _cmd_bench, "benchmarks (simulated, seeded) printing JSON; `bench NAME --help`", bus=False
    )
    from activevital.benchmarks.bench import add_parsers

    add_parsers(p, populate_on_use if lazy else None)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``activevital`` command."""
    # One BLAS thread per process: the services are many small processes on few cores, and a threaded
    # OpenBLAS made the radar simulator 7x slower on a busy 2-core machine. numpy is imported lazily by
    # the subcommands, so this still comes before it loads.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    # A crash in native code (SIGSEGV, SIGABRT from a library or at interpreter exit) leaves every
    # thread's Python traceback in the service's log instead of a bare exit code.
    with contextlib.suppress(ValueError, OSError):  # stderr without a file descriptor (captured)
        faulthandler.enable()
    if os.environ.get("ACTIVEVITAL_PARENT_PID"):  # started by the demo or a benchmark: die with it
        from activevital.processes import die_with_parent

        die_with_parent()
    parser = build_parser()
    given = list(sys.argv[1:] if argv is None else argv)
    # an unknown option before the subcommand: name it, not the subcommand argparse then misses
    leading = list(itertools.takewhile(lambda arg: arg.startswith("-"), given))
    if any(arg not in ("-h", "--help") for arg in leading):
        unknown_leading = " ".join(arg for arg in leading if arg not in ("-h", "--help"))
        parser.error(f"unrecognized arguments: {unknown_leading}")
    args, unknown = parser.parse_known_args(given)
    if unknown:
        # A subcommand's parser hands unknown options up; name the subcommand that refused them.
        prog = " ".join(["activevital", args.command, *filter(None, [getattr(args, "benchmark", None)])])
        print(
            f"activevital: error: {prog.removeprefix('activevital ')}: unrecognized arguments: "
            f"{' '.join(unknown)} (see `{prog} --help`)",
            file=sys.stderr,
        )
        return 2
    logging.basicConfig(
        level=getattr(logging, str(args.log_level).upper(), logging.INFO),
        format="%(asctime)s %(levelname)s %(name)s: %(message)s",
        stream=sys.stderr,
    )
    try:
        return int(args.handler(args) or 0)
    except ActiveVitalError as exc:
        print(f"activevital: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


def run() -> NoReturn:
    """The process entry point (the ``activevital`` script and ``python -m activevital.cli``): run
    :func:`main` and end the process with its code through :func:`activevital.processes.end_process`."""
    code = main()
    if "zenoh" not in sys.modules:
        sys.exit(code)
    from activevital.processes import end_process

    end_process(code)


if __name__ == "__main__":
    run()
