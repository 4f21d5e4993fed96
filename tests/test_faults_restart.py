"""Services killed with SIGKILL mid-run and restarted, as systemd would, in the whole simulated loop.

Router, vitals, controller, arm, vision, camera and the simulated radar run as processes at 4x.
Vision is killed once the controller has aligned: the controller goes to ``lost`` and every arm
command stamped after the last anchor's age limit is a stop (it never moves the arm from stale
data), while the others carry on (vitals keeps estimating). Vision restarted with the same command
rejoins (liveliness and status) and alignment resumes. Then vitals and the controller are each
killed and restarted: each rejoins and its output resumes without any manual step.
"""

from __future__ import annotations

import signal
import threading
from pathlib import Path

from activevital.common import codec
from activevital.common import messages as m
from activevital.common.bus import BusSettings, get, session
from activevital.common.errors import DecodeError
from activevital.common.keys import key, liveliness_key, status_key

from .conftest import cli_env, start_cli, stop_process, wait_for

ROBOT = "restart"
SPEED = 4.0
MAX_AGE_NS = 500_000_000  # the controller's default anchor_max_age_s, sensor time
COMMANDS = {
    "vitals": ["vitals"],
    "controller": ["controller", "--paradigm", "active"],
    "arm": ["arm", "--driver", "sim"],
    "vision": ["vision", "--keypoints", "sim"],
    "camera": ["camera", "--driver", "sim"],
}


class _Seen:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.items: dict[type, list] = {
            m.ControllerStatus: [],
            m.ArmCommand: [],
            m.ChestAnchor: [],
            m.VitalsEstimate: [],
        }

    def callback(self, cls):
        def on(sample) -> None:
            try:
                msg = codec.decode(sample.payload.to_bytes(), cls)
            except DecodeError:
                return
            with self.lock:
                self.items[cls].append(msg)

        return on

    def get(self, cls) -> list:
        with self.lock:
            return list(self.items[cls])


def test_killed_services_rejoin_and_the_arm_never_moves_on_stale_anchors(
    router_endpoint: str, tmp_path: Path
) -> None:
    env = cli_env(router_endpoint, ROBOT)
    logs = tmp_path
    procs = {name: start_cli(args, env, logs / f"{name}.log") for name, args in COMMANDS.items()}
    bus = BusSettings(robot_id=ROBOT, connect=[router_endpoint])
    seen = _Seen()
    try:
        with session(bus) as s:

            def alive() -> set[str]:
                return {
                    str(r.ok.key_expr).rsplit("/", 1)[-1]
                    for r in s.liveliness().get(liveliness_key(ROBOT, "*"), timeout=1.0)
                    if r.ok is not None
                }

            def answers(name: str) -> bool:
                replies = get(s, status_key(ROBOT, name), m.Status, timeout_s=1.0)
                return bool(replies) and replies[0].state == "running"

            subs = [
                s.declare_subscriber(key(ROBOT, stream), seen.callback(cls))
                for stream, cls in (
                    ("controller/status", m.ControllerStatus),
                    ("arm/command", m.ArmCommand),
                    ("vision/chest", m.ChestAnchor),
                    ("vitals/estimate", m.VitalsEstimate),
                )
            ]
            wait_for(lambda: set(COMMANDS) <= alive(), 90.0, "every service alive", interval_s=0.3)
            procs["radar_ingest"] = start_cli(
                [
                    "radar-ingest",
                    "--driver",
                    "sim",
                    "--scenario",
                    "aligned",
                    "--duration",
                    "400",
                    "--speed",
                    str(SPEED),
                ],
                env,
                logs / "radar_ingest.log",
            )

            def aligned_after(stamp_ns: int) -> bool:
                return any(
                    st.aligned and st.header.stamp_ns > stamp_ns for st in seen.get(m.ControllerStatus)
                )

            wait_for(lambda: aligned_after(0), 90.0, "the controller to align", interval_s=0.2)

            # ---- vision dies: the controller must stop the arm, the rest carries on
            procs["vision"].send_signal(signal.SIGKILL)
            procs["vision"].wait(timeout=5)
            anchors_at_kill = len(seen.get(m.ChestAnchor))
            estimates_at_kill = len(seen.get(m.VitalsEstimate))
            wait_for(
                lambda: (sts := seen.get(m.ControllerStatus)) and sts[-1].state == m.ControllerState.LOST,
                30.0,
                "controller/status to go lost",
            )
            wait_for(lambda: len(seen.get(m.VitalsEstimate)) > estimates_at_kill, 30.0, "vitals to carry on")
            assert {"vitals", "controller", "arm", "camera", "radar_ingest"} <= alive()
            last_anchor = max(a.header.stamp_ns for a in seen.get(m.ChestAnchor)[:anchors_at_kill] if a.valid)
            stale = [c for c in seen.get(m.ArmCommand) if c.header.stamp_ns > last_anchor + MAX_AGE_NS]
            assert stale, "the controller must keep commanding (stops) while vision is away"
            assert all(c.stop for c in stale), [c for c in stale if not c.stop][:3]

            # ---- vision restarted: it rejoins and alignment resumes
            procs["vision"] = start_cli(COMMANDS["vision"], env, logs / "vision2.log")
            wait_for(lambda: "vision" in alive() and answers("vision"), 60.0, "vision to rejoin")
            back = max(st.header.stamp_ns for st in seen.get(m.ControllerStatus))
            wait_for(lambda: aligned_after(back), 90.0, "alignment to resume", interval_s=0.2)
            for c in seen.get(m.ArmCommand):  # over the whole run: a moving command has a fresh anchor
                if not c.stop:
                    fresh = [
                        a.header.stamp_ns
                        for a in seen.get(m.ChestAnchor)
                        if a.valid and a.header.stamp_ns <= c.header.stamp_ns
                    ]
                    assert fresh and c.header.stamp_ns - max(fresh) <= MAX_AGE_NS, c

            # ---- vitals and then the controller, each killed and restarted
            for name, output in (("vitals", m.VitalsEstimate), ("controller", m.ControllerStatus)):
                procs[name].send_signal(signal.SIGKILL)
                procs[name].wait(timeout=5)
                wait_for(lambda: name not in alive(), 20.0, f"{name}'s liveliness token to go")  # noqa: B023
                count = len(seen.get(output))
                procs[name] = start_cli(COMMANDS[name], env, logs / f"{name}2.log")
                wait_for(lambda: name in alive() and answers(name), 60.0, f"{name} to rejoin")  # noqa: B023
                wait_for(lambda: len(seen.get(output)) > count, 60.0, f"{name}'s output to resume")  # noqa: B023
            assert all(p.poll() is None for p in procs.values())
            for sub in subs:
                sub.undeclare()
        for proc in procs.values():
            stop_process(proc, timeout_s=5.0)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    for log in logs.glob("*.log"):
        assert "Traceback" not in log.read_text(), log.read_text()
