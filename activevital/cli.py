"""The one ``activevital`` command: a subcommand per service and tool.

Argument parsing lives here and only here; each subcommand builds its settings once (defaults <
``--config`` file < environment < command line) and hands them to the module's ``main(settings)``.
A user mistake (bad file, bad value) prints one line ``activevital: error: ...`` and exits 2, without a
traceback.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from activevital.common.errors import ActiveVitalError


def _bus_args(p: argparse.ArgumentParser) -> None:
    g = p.add_argument_group("bus")
    g.add_argument("--config", type=Path, help="settings file (JSON or TOML), same nesting as the settings")
    g.add_argument("--robot-id", help="robot name, the second chunk of every key (env ACTIVEVITAL_ROBOT_ID)")
    g.add_argument(
        "--connect",
        action="append",
        help="Zenoh endpoint to connect to (repeatable; default tcp/127.0.0.1:7447)",
    )
    g.add_argument("--listen", action="append", help="Zenoh endpoint to listen on (repeatable)")
    g.add_argument("--mode", choices=["client", "peer", "router"], help="Zenoh session mode (default client)")
    g.add_argument("--zenoh-config", type=Path, help="Zenoh JSON5 config loaded first (TLS, access control)")
    g.add_argument("--log-level", default="INFO", help="logging level (DEBUG, INFO, WARNING)")


def _bus_cli(a: argparse.Namespace) -> dict[str, Any]:
    return {
        "robot_id": a.robot_id,
        "connect": a.connect,
        "listen": a.listen,
        "mode": a.mode,
        "zenoh_config": str(a.zenoh_config) if a.zenoh_config else None,
    }


def _settings(model, service: str, a: argparse.Namespace, values: dict[str, Any]):
    from activevital.common.settings import build_settings

    return build_settings(model, service, a.config, {"bus": _bus_cli(a), **values})


# --------------------------------------------------------------------------------------------------
# services


def _cmd_router(a: argparse.Namespace) -> int:
    from activevital.router import RouterSettings, main

    return main(_settings(RouterSettings, "router", a, {}))


def _cmd_radar_ingest(a: argparse.Namespace) -> int:
    from activevital.services.radar_ingest.service import RadarIngestSettings, main

    values = {
        "driver": a.driver,
        "scenario": a.scenario,
        "seed": a.seed,
        "duration_s": a.duration,
        "speed": a.speed,
        "cfg": a.cfg,
        "device": a.device,
        "host": a.host,
        "data_port": a.data_port,
        "path": a.path,
        "radar_id": a.radar_id,
    }
    return main(_settings(RadarIngestSettings, "radar_ingest", a, values))


def _cmd_camera(a: argparse.Namespace) -> int:
    from activevital.services.vision.camera import CameraSettings, main

    values = {
        "driver": a.driver,
        "fps": a.fps,
        "width": a.width,
        "height": a.height,
        "jpeg_quality": a.jpeg_quality,
        "depth_codec": a.depth_codec,
        "device": a.device,
        "depth_dir": a.depth_dir,
        "intrinsics": a.intrinsics,
        "recording": a.recording,
    }
    return main(_settings(CameraSettings, "camera", a, values))


def _cmd_vision(a: argparse.Namespace) -> int:
    from activevital.services.vision.service import VisionSettings, main

    keypoints = a.keypoints or ("vitpose" if a.model else None)
    values = {"keypoints": keypoints, "model": a.model, "device": a.device, "person_box": a.person_box}
    return main(_settings(VisionSettings, "vision", a, values))


def _cmd_controller(a: argparse.Namespace) -> int:
    from activevital.services.controller.service import ControllerServiceSettings, main

    values = {
        "control": {
            "paradigm": a.paradigm,
            "orientation": a.orientation,
            "d_ref_m": a.d_ref,
            "anchor_max_age_s": a.anchor_max_age,
        }
    }
    return main(_settings(ControllerServiceSettings, "controller", a, values))


def _cmd_arm(a: argparse.Namespace) -> int:
    if a.driver == "ros2":
        from activevital.services.controller.arms.ros2 import Ros2ArmSettings, main
    else:
        from activevital.services.controller.arms.sim import ArmSettings as Ros2ArmSettings  # type: ignore[assignment]
        from activevital.services.controller.arms.sim import main  # type: ignore[assignment]
    return main(
        _settings(Ros2ArmSettings, "arm", a, {"driver": a.driver, "max_command_age_s": a.max_command_age})
    )


def _cmd_vitals(a: argparse.Namespace) -> int:
    from activevital.services.vitals.service import VitalsServiceSettings, main

    return main(
        _settings(
            VitalsServiceSettings,
            "vitals",
            a,
            {"pipeline": {"algorithm": a.algorithm}, "robots": a.robots},
        )
    )


def _cmd_record(a: argparse.Namespace) -> int:
    from activevital.services.recorder.record import RecorderSettings, main

    values = {"output": a.output, "keys": a.keys, "duration_s": a.duration}
    return main(_settings(RecorderSettings, "recorder", a, values))


def _cmd_replay(a: argparse.Namespace) -> int:
    from activevital.services.recorder.replay import ReplaySettings, main

    values = {
        "input": a.input,
        "rate": a.rate,
        "loop": a.loop or None,
        "keys": a.keys,
        "start_s": a.start,
        "end_s": a.end,
    }
    return main(_settings(ReplaySettings, "replay", a, values))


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
    )
    if a.json:
        print(json.dumps(report))
    else:
        print_report(report)
    return 0


def _cmd_query(a: argparse.Namespace) -> int:
    from activevital.tools import query_vitals

    return query_vitals(_bus_settings(a), history_s=a.history, as_json=a.json, timeout_s=a.timeout)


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
    from activevital.tools import import_recording

    return import_recording(a.kind, a.path, a.output, cfg=a.cfg, device=a.device)


def _cmd_recover(a: argparse.Namespace) -> int:
    from activevital.tools import recover_recording

    return recover_recording(a.recording, a.output)


def _cmd_bench(a: argparse.Namespace) -> int:
    from activevital.evaluation.bench import run_bench

    return run_bench(
        a.what, subjects=a.subjects, seed=a.seed, workers=a.workers, json_output=a.json, out_dir=a.out
    )


def _bus_settings(a: argparse.Namespace):
    from pydantic import BaseModel, Field

    from activevital.common.bus import BusSettings
    from activevital.common.settings import build_settings

    class _Only(BaseModel):
        bus: BusSettings = Field(default_factory=BusSettings)

    return build_settings(_Only, "client", a.config, {"bus": _bus_cli(a)}).bus


# --------------------------------------------------------------------------------------------------


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``activevital`` command."""
    parser = argparse.ArgumentParser(
        prog="activevital", description="ActiveVital: contactless vital signs from a robot-mounted radar."
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add(
        name: str, handler: Callable[[argparse.Namespace], int], help_text: str, bus: bool = True
    ) -> argparse.ArgumentParser:
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(handler=handler)
        if bus:
            _bus_args(p)
        else:
            p.add_argument("--log-level", default="WARNING", help="logging level")
        return p

    add("router", _cmd_router, "run the robot's local Zenoh router (every process connects to it)")

    p = add("radar-ingest", _cmd_radar_ingest, "publish one radar's frames and configuration")
    p.add_argument("--driver", choices=["sim", "dca1000", "infineon", "file"])
    p.add_argument("--radar-id")
    p.add_argument("--scenario", help="sim: built-in scenario name or JSON file")
    p.add_argument("--seed", type=int)
    p.add_argument("--duration", type=float, help="sim: scenario duration [s]")
    p.add_argument("--speed", type=float, help="sim: simulated seconds per wall second")
    p.add_argument("--cfg", type=Path, help="dca1000/file: TI mmWave .cfg")
    p.add_argument("--device", help="dca1000/file: TI family (xwr14xx, xwr16xx, xwr18xx, xwr68xx)")
    p.add_argument("--host", help="dca1000: local address the capture card sends to")
    p.add_argument("--data-port", type=int)
    p.add_argument("--path", type=Path, help="file: DCA1000 .bin or Infineon recording folder")

    p = add("camera", _cmd_camera, "publish an RGB-D camera (run where the camera is plugged in)")
    p.add_argument("--driver", choices=["sim", "realsense", "opencv", "replay"])
    p.add_argument("--fps", type=float)
    p.add_argument("--width", type=int)
    p.add_argument("--height", type=int)
    p.add_argument("--jpeg-quality", type=int)
    p.add_argument("--depth-codec", choices=["png", "zstd16"])
    p.add_argument("--device", help="opencv: V4L2 index or video file; realsense: serial number")
    p.add_argument("--depth-dir", type=Path, help="opencv: folder of 16-bit PNG or .npy depth frames")
    p.add_argument("--intrinsics", type=Path, help="opencv: CameraInfo JSON")
    p.add_argument("--recording", type=Path, help="replay: MCAP recording")

    p = add("vision", _cmd_vision, "keypoints and chest anchor from the camera's images")
    p.add_argument("--keypoints", choices=["sim", "vitpose"])
    p.add_argument("--model", help="ViTPose model directory or hub id (implies --keypoints vitpose)")
    p.add_argument("--device", help="torch device: cpu, cuda")
    p.add_argument("--person-box", choices=["full", "hog"])

    p = add("controller", _cmd_controller, "align the radar to the chest")
    p.add_argument("--paradigm", choices=["static", "proximity", "active"])
    p.add_argument("--orientation", choices=["normal", "translation"])
    p.add_argument("--d-ref", type=float, help="standoff distance D_ref [m]")
    p.add_argument(
        "--anchor-max-age", type=float, help="an anchor older than this [s, sensor time] stops motion"
    )

    p = add("arm", _cmd_arm, "an arm driver: the simulated arm or a ROS 2 bridge")
    p.add_argument("--driver", choices=["sim", "ros2"], default="sim")
    p.add_argument(
        "--max-command-age", type=float, help="commands older than this [s, sensor time] are refused"
    )

    p = add("vitals", _cmd_vitals, "breathing and heart rate from the radar frames")
    p.add_argument("--algorithm", help="activevital, second-order-de, bandpass, scattering-model, ti")
    p.add_argument(
        "--robots", help="robot ids whose radars to serve, as a key chunk ('*' = all; default: --robot-id)"
    )

    p = add("record", _cmd_record, "record every key of the robot to MCAP")
    p.add_argument("-o", "--output", type=Path, required=True)
    p.add_argument("--keys", help="key expression (default: activevital/ROBOT/**)")
    p.add_argument("--duration", type=float, help="stop after this many wall seconds")

    p = add("replay", _cmd_replay, "publish a recording on the same keys with the same stamps")
    p.add_argument("input", type=Path)
    p.add_argument("--rate", type=float)
    p.add_argument("--loop", action="store_true")
    p.add_argument("--keys", help="key expression of the keys to replay")
    p.add_argument("--start", type=float, help="offset into the recording [s]")
    p.add_argument("--end", type=float, help="offset into the recording to stop at [s]")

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

    p = add("evaluate", _cmd_evaluate, "recompute vitals from a recording and score them", bus=False)
    p.add_argument("recording", type=Path)
    p.add_argument("--algorithm", default=None)
    p.add_argument(
        "--reference", type=Path, help="CSV of time [s] and HR or BR, for recordings without sim/truth"
    )
    p.add_argument("--reference-kind", choices=["hr", "br"], default="br")
    p.add_argument("--window", type=float, help="analysis window [s] (default 20; whole record if shorter)")
    p.add_argument("--json", action="store_true")

    p = add("query", _cmd_query, "ask a running vitals service")
    p.add_argument("what", choices=["vitals"])
    p.add_argument("--history", type=float, help="the estimates of the last S seconds")
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=float, default=3.0)

    p = add("status", _cmd_status, "list the live services and their status")
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=float, default=2.0)

    p = add("doctor", _cmd_doctor, "check a deployment: router, services, stream rates, clocks")
    p.add_argument(
        "--expect",
        default="radar_ingest,camera,vision,controller,arm,vitals",
        help="comma-separated services that must be alive",
    )
    p.add_argument("--json", action="store_true")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to watch the streams")
    p.add_argument(
        "--max-clock-skew", type=float, default=0.05, help="allowed clock difference between computers [s]"
    )

    p = add("import", _cmd_import, "convert a real radar capture to an MCAP recording", bus=False)
    p.add_argument("kind", choices=["dca1000", "infineon"])
    p.add_argument("path", type=Path)
    p.add_argument("--cfg", type=Path, help="dca1000: the TI mmWave .cfg the capture was made with")
    p.add_argument("--device", default=None, help="dca1000: TI family")
    p.add_argument("-o", "--output", type=Path, required=True)

    p = add(
        "recover", _cmd_recover, "rewrite a recording cut short (recorder killed) with its index", bus=False
    )
    p.add_argument("recording", type=Path)
    p.add_argument("-o", "--output", type=Path, help="default: RECORDING.recovered.mcap")

    p = add("bench", _cmd_bench, "benchmarks (simulated, seeded) printing JSON", bus=False)
    p.add_argument(
        "what", nargs="?", default="tables", choices=["tables", "align", "perf", "codec", "soak", "scaling"]
    )
    p.add_argument("rest", nargs=argparse.REMAINDER, help="options passed to the soak and scaling benchmarks")
    p.add_argument("--subjects", type=int, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--workers", type=int, default=1)
    p.add_argument("--out", type=Path, default=Path("runs/bench"))
    p.add_argument("--json", action="store_true")
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``activevital`` command."""
    # One BLAS thread per process: the services are many small processes on few cores, and a threaded
    # OpenBLAS made the radar simulator 7x slower on a busy 2-core machine. numpy is imported lazily by
    # the subcommands, so this still comes before it loads.
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ.setdefault(var, "1")
    parser = build_parser()
    args = parser.parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
