"""Starting, watching and stopping ActiveVital processes: what the demo and the benchmarks share.

Every process is ``python -m activevital.cli ...`` in its own session (so a signal to the parent's
group does not reach it), with stdin closed and stdout/stderr in a log file. Stopping sends SIGTERM
and escalates to SIGKILL after a grace period, reporting which process needed it.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from activevital.common.bus import BusSettings
from activevital.common.errors import ActiveVitalError, BusError
from activevital.common.keys import liveliness_key

STOP_GRACE_S = 5.0


@dataclass
class Proc:
    """A started process: its name, handle and log file."""

    name: str
    popen: subprocess.Popen
    log_path: Path


def local_bus(robot_id: str) -> tuple[str, dict[str, str], BusSettings]:
    """A fresh loopback endpoint for a self-contained run: (endpoint, environment for its processes,
    bus settings for the caller). The environment names the endpoint and robot for every child, drops
    any deployment Zenoh config, and keeps BLAS to one thread per process."""
    import os

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = dict(os.environ)
    env.update({"ACTIVEVITAL_CONNECT": endpoint, "ACTIVEVITAL_ROBOT_ID": robot_id, "PYTHONUNBUFFERED": "1"})
    env.pop("ACTIVEVITAL_ZENOH_CONFIG", None)
    for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    return endpoint, env, BusSettings(robot_id=robot_id, connect=[endpoint])


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_port(port: int, proc: Proc, timeout_s: float) -> None:
    """Wait until ``proc`` (a router) accepts TCP on 127.0.0.1:``port``; BusError if it dies or times out."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.popen.poll() is not None:
            raise BusError(f"the router exited with code {proc.popen.returncode}; see {proc.log_path}")
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.05)
    raise BusError(f"the router did not listen on 127.0.0.1:{port} within {timeout_s} s")


def start(name: str, args: list[str], env: dict[str, str], log_dir: Path) -> Proc:
    """Start ``activevital ARGS`` in its own session with output to ``log_dir/NAME.log``."""
    log_path = log_dir / f"{name}.log"
    log = open(log_path, "wb")  # noqa: SIM115 - handed to the child, closed at stop
    popen = subprocess.Popen(
        [sys.executable, "-m", "activevital.cli", *args],
        env=env,
        stdin=subprocess.DEVNULL,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    log.close()
    return Proc(name, popen, log_path)


def stop(procs: list[Proc]) -> list[str]:
    """SIGTERM every process (in the order given), SIGKILL any that outlives the grace period."""
    problems = []
    for p in procs:
        if p.popen.poll() is None:
            p.popen.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + STOP_GRACE_S
    for p in procs:
        try:
            p.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.popen.wait()
            problems.append(f"{p.name} ignored SIGTERM for {STOP_GRACE_S} s and was killed")
            continue
        if p.popen.returncode not in (0, -signal.SIGTERM):
            problems.append(f"{p.name} exited with code {p.popen.returncode} (log: {p.log_path})")
    return problems


def wait_alive(bus: BusSettings, zsession, names: list[str], procs: list[Proc], timeout_s: float) -> None:
    """Wait until every service in ``names`` has its liveliness token; fail with its log if one exits."""
    deadline = time.monotonic() + timeout_s
    missing = set(names)
    while missing and time.monotonic() < deadline:
        for p in procs:
            if p.popen.poll() is not None:
                tail = p.log_path.read_text(errors="replace")[-2000:]
                raise ActiveVitalError(f"{p.name} exited at start (code {p.popen.returncode}):\n{tail}")
        for reply in zsession.liveliness().get(liveliness_key(bus.robot_id, "*"), timeout=1.0):
            if reply.ok is not None:
                missing.discard(str(reply.ok.key_expr).rsplit("/", 1)[-1])
        if missing:
            time.sleep(0.1)
    if missing:
        raise ActiveVitalError(f"services not alive after {timeout_s} s: {sorted(missing)}")
