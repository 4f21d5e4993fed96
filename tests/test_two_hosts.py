"""The deployment across two network hosts: a robot and a second computer in two network namespaces.

The test makes two namespaces joined by a veth pair (the robot at 10.213.N.1, the second computer at
10.213.N.2; nothing leaves them), generates certificates with scripts/gen-certs.sh and runs the
deploy/zenoh configurations (paths to the certificates rewritten to the test's folder): the router,
radar (simulated, --speed 4), camera, controller, arm, vitals and recorder on the robot over loopback;
vision on the second computer over mutual TLS. The tests run in file order on one deployment:
vitals from the second computer, the doctor, attackers, a router restart, a 10 s cut of the vision
host's link, and last the recording, checked by seq per key against the fault windows.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ROBOT_ID = "nsrobot"
# 2x, not 4x: the simulated camera renders about 15 frames per wall second on this 2-core machine with
# the deployment beside it, and at 4x that is 3.7 Hz of sensor time, under the doctor's 4 Hz floor for a
# 15 Hz camera (the doctor test failed that way, alone and in a fresh-clone run).
SPEED = 2.0
# Sensor seconds of scenario; the deployment is stopped when the checks are done, long before.
SCENARIO_S = 1200.0
ATTACK_SEQ = 777_777
CUT_S = 10.0

pytestmark = [pytest.mark.netns, pytest.mark.slow]


def _namespaces_unavailable() -> str | None:
    if os.geteuid() != 0:
        return "network namespaces need root (ip netns add); run as root to test two hosts"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) to make network namespaces"
    probe = f"avprobe{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot make a network namespace: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


_REASON = _namespaces_unavailable()
if _REASON is not None:
    pytestmark.append(pytest.mark.skip(reason=_REASON))


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, text=True)


def wait_until(what: str, predicate: Callable[[], object], timeout_s: float, poll_s: float = 0.5):
    """The predicate's first truthy value; fails with ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(poll_s)


@dataclass
class Deployment:
    """Two hosts, their processes, and the wall-clock windows of the faults [ns]."""

    robot_ns: str
    second_ns: str
    robot_veth: str
    work: Path
    robot_env: dict[str, str]
    router_env: dict[str, str]
    vision_env: dict[str, str]
    viewer_config: Path
    record: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    router_down: list[tuple[int, int]] = field(default_factory=list)
    link_down: list[tuple[int, int]] = field(default_factory=list)
    vision_recovered: list[tuple[int, int]] = field(default_factory=list)

    def start(self, name: str, ns: str, env: dict[str, str], *args: str) -> subprocess.Popen:
        log = open(self.work / f"{name}.log", "ab")  # noqa: SIM115 - handed to the child
        proc = subprocess.Popen(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "activevital.cli", *args],
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        self.procs[name] = proc
        return proc

    def cli(self, ns: str, env: dict[str, str], *args: str, timeout_s: float = 60.0):
        return subprocess.run(
            ["ip", "netns", "exec", ns, sys.executable, "-m", "activevital.cli", *args],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )

    def python(self, ns: str, env: dict[str, str], code: str, timeout_s: float = 60.0):
        return subprocess.run(
            ["ip", "netns", "exec", ns, sys.executable, "-c", code],
            env=env,
            capture_output=True,
            text=True,
            timeout=timeout_s,
        )

    def alive(self) -> set[str]:
        out = self.cli(self.robot_ns, self.robot_env, "status", "--json", "--timeout", "1")
        try:
            return set(json.loads(out.stdout.strip().splitlines()[-1]))
        except (ValueError, IndexError):
            return set()

    def log(self, name: str) -> str:
        path = self.work / f"{name}.log"
        return path.read_text(errors="replace")[-3000:] if path.is_file() else ""

    def assert_running(self) -> None:
        for name, proc in self.procs.items():
            assert proc.poll() is None, f"{name} exited with {proc.returncode}:\n{self.log(name)}"

    def stop(self, name: str, timeout_s: float = 10.0) -> int | None:
        proc = self.procs.get(name)
        if proc is None or proc.poll() is not None:
            return None if proc is None else proc.returncode
        proc.send_signal(signal.SIGTERM)
        try:
            return proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
            return None


ROBOT_SERVICES = ["recorder", "vitals", "controller", "arm", "camera"]
ALL_SERVICES = {"router", "recorder", "vitals", "controller", "arm", "camera", "vision", "radar_ingest"}


def _configs(work: Path, certs: Path) -> tuple[Path, Path, Path, Path]:
    """The deploy/zenoh files with their certificate paths pointing at the test's certificates."""
    out = []
    for name in ("robot-router", "robot-service", "second-computer"):
        text = (REPO / "deploy" / "zenoh" / f"{name}.json5").read_text()
        path = work / f"{name}.json5"
        path.write_text(text.replace("/etc/activevital/certs", str(certs)))
        out.append(path)
    viewer = work / "viewer.json5"
    viewer.write_text(
        out[2].read_text().replace("vision.pem", "viewer.pem").replace("vision-key.pem", "viewer-key.pem")
    )
    out.append(viewer)
    return out[0], out[1], out[2], out[3]


@pytest.fixture(scope="module")
def deployment(tmp_path_factory):
    work = tmp_path_factory.mktemp("two-hosts")
    tag = os.getpid() % 100_000
    subnet = 1 + os.getpid() % 250
    robot_ns, second_ns = f"avrobot{tag}", f"avsecond{tag}"
    robot_veth, second_veth = f"avr{tag}", f"avs{tag}"
    robot_ip, second_ip = f"10.213.{subnet}.1", f"10.213.{subnet}.2"
    certs = work / "certs"
    subprocess.run(
        [
            "bash",
            str(REPO / "scripts" / "gen-certs.sh"),
            "-o",
            str(certs),
            "-a",
            robot_ip,
            "vision",
            "viewer",
        ],
        check=True,
        capture_output=True,
    )
    subprocess.run(
        ["bash", str(REPO / "scripts" / "gen-certs.sh"), "-o", str(work / "other-ca"), "vision"],
        check=True,
        capture_output=True,
    )
    router_cfg, service_cfg, second_cfg, viewer_cfg = _configs(work, certs)
    base = {k: v for k, v in os.environ.items() if not k.startswith("ACTIVEVITAL_")}
    base.update(
        {
            "ACTIVEVITAL_ROBOT_ID": ROBOT_ID,
            # This deployment's vitals history, not ~/.local/state's: an earlier run's estimates there
            # (the simulated clock restarts at 0) would be "the newest" and never be overtaken.
            "ACTIVEVITAL_STATE_DIR": str(work / "state"),
            "PYTHONUNBUFFERED": "1",
            "OMP_NUM_THREADS": "1",
            "OPENBLAS_NUM_THREADS": "1",
            "MKL_NUM_THREADS": "1",
        }
    )
    robot_env = {
        **base,
        "ACTIVEVITAL_CONNECT": "tcp/127.0.0.1:7447",
        "ACTIVEVITAL_ZENOH_CONFIG": str(service_cfg),
    }
    router_env = {
        **base,
        "ACTIVEVITAL_LISTEN": f"tcp/127.0.0.1:7447,tls/{robot_ip}:7447",
        "ACTIVEVITAL_ZENOH_CONFIG": str(router_cfg),
    }
    vision_env = {
        **base,
        "ACTIVEVITAL_CONNECT": f"tls/{robot_ip}:7447",
        "ACTIVEVITAL_ZENOH_CONFIG": str(second_cfg),
    }
    d = Deployment(
        robot_ns=robot_ns,
        second_ns=second_ns,
        robot_veth=robot_veth,
        work=work,
        robot_env=robot_env,
        router_env=router_env,
        vision_env=vision_env,
        viewer_config=viewer_cfg,
        record=work / "run.mcap",
    )
    try:
        _ip("netns", "add", robot_ns)
        _ip("netns", "add", second_ns)
        _ip("link", "add", robot_veth, "type", "veth", "peer", "name", second_veth)
        _ip("link", "set", robot_veth, "netns", robot_ns)
        _ip("link", "set", second_veth, "netns", second_ns)
        _ip("-n", robot_ns, "addr", "add", f"{robot_ip}/24", "dev", robot_veth)
        _ip("-n", second_ns, "addr", "add", f"{second_ip}/24", "dev", second_veth)
        for ns, veth in ((robot_ns, robot_veth), (second_ns, second_veth)):
            _ip("-n", ns, "link", "set", "lo", "up")
            _ip("-n", ns, "link", "set", veth, "up")
        d.start("router", robot_ns, router_env, "router")
        wait_until("the router", lambda: "router" in d.alive(), 60)
        d.start("recorder", robot_ns, robot_env, "record", "-o", str(d.record))
        d.start("vitals", robot_ns, robot_env, "vitals")
        d.start("controller", robot_ns, robot_env, "controller", "--paradigm", "active")
        d.start("arm", robot_ns, robot_env, "arm", "--driver", "sim")
        d.start("camera", robot_ns, robot_env, "camera", "--driver", "sim")
        d.start("vision", second_ns, vision_env, "vision", "--keypoints", "sim")
        wait_until("every service alive", lambda: ALL_SERVICES - {"radar_ingest"} <= d.alive(), 120, 1.0)
        d.start(
            "radar_ingest", robot_ns, robot_env, "radar-ingest", "--driver", "sim",
            "--duration", str(SCENARIO_S), "--speed", str(SPEED),
        )  # fmt: skip
        wait_until("radar_ingest alive", lambda: "radar_ingest" in d.alive(), 60)
        yield d
    finally:
        order = ["radar_ingest", "camera", "vision", "controller", "arm", "vitals", "recorder", "router"]
        for name in order:
            d.stop(name)
        for proc in d.procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        subprocess.run(["ip", "netns", "del", robot_ns], capture_output=True)
        subprocess.run(["ip", "netns", "del", second_ns], capture_output=True)


def _latest_vitals(d: Deployment) -> dict | None:
    out = d.cli(d.second_ns, d.vision_env, "query", "vitals", "--json", "--timeout", "2")
    if out.returncode != 0:
        return None
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_vitals_reach_a_query_from_the_second_computer(deployment):
    d = deployment
    estimate = wait_until("an estimate answered over TLS", lambda: _latest_vitals(d), 120, 1.0)
    assert estimate["algorithm"] and estimate["stamp_s"] > 0
    d.assert_running()


def test_doctor_from_the_second_computer(deployment):
    d = deployment
    code = (
        "import sys; from activevital.common.bus import bus_settings_from_env; "
        "from activevital.doctor import run_doctor; "
        "sys.exit(run_doctor(bus_settings_from_env(), "
        "['radar_ingest','camera','vision','controller','arm','vitals','recorder'], True, 4.0, 0.05))"
    )

    last: list[dict] = []

    def healthy():
        out = d.python(d.second_ns, d.vision_env, code)
        report = json.loads(out.stdout.strip().splitlines()[-1])
        last[:] = [report]
        return report if report["healthy"] else None

    try:
        report = wait_until("a healthy doctor report", healthy, 60, 1.0)
    except pytest.fail.Exception:
        # Say what the doctor found wrong (it timed out once in a loaded fresh-clone run of the suite).
        found = last[0] if last else {}
        problems = {k: v for k, v in found.items() if k in ("problems", "notes", "services", "streams")}
        pytest.fail(f"no healthy doctor report in 60 s; the last one: {json.dumps(problems)[:4000]}")
    assert report["simulated_speed"] == SPEED
    assert report["streams"]["radar/frames"]["sensor_hz"] == pytest.approx(20.0, rel=0.3)
    assert any("sensor stamps start at 0" in n for n in report["notes"])
    # One host's clock, seen through two namespaces: the skew is the round trip at most.
    for clock in report["clocks"]["services"].values():
        assert abs(clock["offset_s"]) <= 0.05 + clock["uncertainty_s"]


_ATTACK = """
import json, sys, time, zenoh
from activevital.common import codec
from activevital.common.bus import bus_settings_from_env, zenoh_config
from activevital.common.messages import ArmCommand, Header, SimClock
mode, root, seq = sys.argv[1], sys.argv[2], int(sys.argv[3])
config = zenoh_config(bus_settings_from_env())
config.insert_json5("connect/timeout_ms", json.dumps({"client": 4000}))
config.insert_json5("connect/exit_on_failure", json.dumps({"client": True}))
if mode == "no-cert":
    config.insert_json5("transport/link/tls/connect_certificate", "null")
    config.insert_json5("transport/link/tls/connect_private_key", "null")
elif mode == "other-ca":
    config.insert_json5("transport/link/tls/connect_certificate", json.dumps(root + "/vision.pem"))
    config.insert_json5("transport/link/tls/connect_private_key", json.dumps(root + "/vision-key.pem"))
try:
    s = zenoh.open(config)
except Exception as exc:
    print(json.dumps({"joined": False, "error": str(exc)[:300]}))
    sys.exit(0)
robot = bus_settings_from_env()
# Reading is allowed: take the simulator's clock so that the commands are fresh, not refused as stale.
clock = None
for reply in s.get(robot.key("sim/clock"), timeout=3.0):
    if reply.ok is not None:
        clock = codec.decode(reply.ok.payload.to_bytes(), SimClock)
pub = s.declare_publisher(robot.key("arm/command"))
for i in range(40):
    now = int((time.time_ns() - clock.epoch_wall_ns) * clock.speed) if clock else 0
    cmd = ArmCommand(header=Header(stamp_ns=max(now, 0), frame_id="base", seq=seq),
                     position_m=(0.3, 0.0, 0.9), max_speed_m_s=0.2)
    pub.put(codec.encode(cmd))
    time.sleep(0.02)
print(json.dumps({"joined": True, "routers": len(list(s.info.routers_zid())), "clock": clock is not None}))
s.close()
"""


def _attack(d: Deployment, ns: str, env: dict[str, str], mode: str, seq: int = ATTACK_SEQ) -> dict:
    out = subprocess.run(
        ["ip", "netns", "exec", ns, sys.executable, "-c", _ATTACK, mode, str(d.work / "other-ca"), str(seq)],
        env=env, capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    lines = out.stdout.strip().splitlines()
    assert lines, out.stderr[-3000:]
    return json.loads(lines[-1])


@pytest.mark.parametrize("mode", ["no-cert", "other-ca"])
def test_a_client_without_the_right_certificate_cannot_join(deployment, mode):
    result = _attack(deployment, deployment.second_ns, deployment.vision_env, mode)
    assert result["joined"] is False, result


def test_a_client_allowed_to_join_cannot_move_the_arm(deployment):
    d = deployment
    viewer_env = {**d.vision_env, "ACTIVEVITAL_ZENOH_CONFIG": str(d.viewer_config)}
    # The viewer identity (read only) and the vision identity (allowed to publish anchors) both join
    # and put fresh commands on arm/command; the router drops them. The same commands from the robot's
    # loopback are the control: they do reach the arm, which acknowledges their seq in arm/state.
    assert _attack(d, d.second_ns, viewer_env, "viewer") == {"joined": True, "routers": 1, "clock": True}
    assert _attack(d, d.second_ns, d.vision_env, "vision") == {"joined": True, "routers": 1, "clock": True}
    assert _attack(d, d.robot_ns, d.robot_env, "local", ATTACK_SEQ + 1)["joined"] is True
    d.assert_running()


def test_router_restart_every_service_recovers(deployment):
    d = deployment
    # An estimate to compare with must exist before the router goes (alone, this test starts early).
    before = wait_until("an estimate before the restart", lambda: _latest_vitals(d), 120, 1.0)
    down = time.time_ns()
    assert d.stop("router") in (0, -signal.SIGTERM)
    d.start("router", d.robot_ns, d.router_env, "router")
    wait_until("every service back after the router restart", lambda: d.alive() >= ALL_SERVICES, 60, 1.0)
    d.router_down.append((down, time.time_ns()))
    after = wait_until(
        "a new estimate after the restart",
        lambda: (
            (v := _latest_vitals(d)) is not None
            and before is not None
            and v["stamp_s"] > before["stamp_s"]
            and v
        ),
        60,
        1.0,
    )
    assert after["stamp_s"] > before["stamp_s"]
    d.assert_running()


def _vision_anchors(d: Deployment) -> int:
    out = d.cli(d.robot_ns, d.robot_env, "status", "--json")
    try:
        statuses = json.loads(out.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return -1
    vision = statuses.get("vision")
    return vision["counters"].get("anchors", 0) if vision else -1


def test_vision_host_cut_off_and_restored(deployment):
    d = deployment
    wait_until("vision alive before the cut", lambda: "vision" in d.alive(), 30)
    cut = time.time_ns()
    _ip("-n", d.robot_ns, "link", "set", d.robot_veth, "down")
    try:
        time.sleep(CUT_S)  # the fault itself: the vision host is unreachable for 10 s
    finally:
        _ip("-n", d.robot_ns, "link", "set", d.robot_veth, "up")
    d.link_down.append((cut, time.time_ns()))
    d.vision_recovered.append((cut, time.time_ns()))
    first = wait_until("vision back after the cut", lambda: (n := _vision_anchors(d)) > 0 and n, 60, 1.0)
    wait_until("vision publishing again", lambda: _vision_anchors(d) > first, 30, 1.0)
    d.vision_recovered[-1] = (cut, time.time_ns())
    d.assert_running()


def _gap_explained(before_ns: int, after_ns: int, windows: list[tuple[int, int]], slack_ns: int) -> bool:
    return any(before_ns <= end + slack_ns and after_ns >= start - slack_ns for start, end in windows)


def test_the_recording_has_every_sample_published_while_connected(deployment):
    from activevital.common.messages import ArmCommand, ArmState, ControllerStatus, Status
    from activevital.common.recording import read_recording

    d = deployment
    for name in ["radar_ingest", "camera", "vision", "controller", "arm", "vitals"]:
        assert d.stop(name) in (0, -signal.SIGTERM), d.log(name)
    assert d.stop("recorder") in (0, -signal.SIGTERM), d.log("recorder")

    last: dict[str, tuple[int, int]] = {}
    gaps: dict[str, list[tuple[int, int, int]]] = {}
    counts: dict[str, int] = {}
    stops_in_cut = 0
    moves_in_cut = 0
    states_in_cut: dict[str, int] = {}
    attacked = 0
    control = 0
    slack = int(3.5e9)  # one lease (3 s) and a reconnection attempt
    for rec in read_recording(d.record):
        message = rec.decode()
        stream = rec.key.split("/", 2)[2]
        if isinstance(message, Status):
            continue
        seq = message.header.seq
        counts[stream] = counts.get(stream, 0) + 1
        if stream in last and seq > last[stream][0] + 1:
            gaps.setdefault(stream, []).append((last[stream][0], seq, last[stream][1], rec.log_time_ns))
        if stream not in last or seq > last[stream][0]:
            last[stream] = (seq, rec.log_time_ns)
        # From 2 s into the cut (the anchor has gone stale) to the moment the link comes back.
        in_cut = any(s + int(2e9) <= rec.log_time_ns <= e for s, e in d.link_down)
        if isinstance(message, ArmCommand):
            if in_cut:
                stops_in_cut += message.stop
                moves_in_cut += not message.stop
        elif isinstance(message, ControllerStatus) and in_cut:
            states_in_cut[message.state.value] = states_in_cut.get(message.state.value, 0) + 1
        elif isinstance(message, ArmState):
            attacked += message.last_command_seq == ATTACK_SEQ
            control += message.last_command_seq == ATTACK_SEQ + 1
    assert counts.get("radar/frames", 0) > 100 and counts.get("vision/chest", 0) > 10, counts
    assert control > 0, "the control commands from the robot's loopback never reached the arm"
    assert attacked == 0, "an arm/command from a remote client without the right reached the arm"
    # While vision is cut off the anchor goes stale: the controller only ever sends stop.
    assert stops_in_cut > 0 and moves_in_cut == 0, (stops_in_cut, moves_in_cut)
    assert states_in_cut and set(states_in_cut) <= {"lost", "acquire"}, states_in_cut
    vision_keys = {"vision/chest", "vision/keypoints"}
    # Images are published with drop-when-congested by design (a newer one replaces them), and the
    # controller numbers its steps, not its commands: neither promises consecutive seqs per key.
    not_gapless = {"camera/color", "camera/depth", "arm/command"}
    unexplained = {}
    for stream, found in gaps.items():
        if stream in not_gapless:
            continue
        windows = d.router_down + (d.vision_recovered if stream in vision_keys else [])
        bad = [g for g in found if not _gap_explained(g[2], g[3], windows, slack)]
        if bad:
            unexplained[stream] = bad
    assert not unexplained, f"samples missing while publisher and recorder were connected: {unexplained}"
