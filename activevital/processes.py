"""Starting, watching and stopping ActiveVital processes: what the demo and the benchmarks share.

Every process is ``python -m activevital.cli ...`` in its own session (so a signal to the parent's
group does not reach it), with stdin closed and stdout/stderr in a log file. Stopping sends SIGTERM
and escalates to SIGKILL after a grace period, reporting which process needed it.

A child never outlives its starter: :func:`start` names the starter's pid in ``ACTIVEVITAL_PARENT_PID``
and the child (``activevital.cli.main``) calls :func:`die_with_parent`, which asks Linux for SIGTERM when
the parent dies (``prctl(PR_SET_PDEATHSIG)``) and watches the parent pid as well (any POSIX system), so a
demo killed with SIGKILL leaves nothing running.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

from activevital.common.bus import BusSettings
from activevital.common.errors import ActiveVitalError, BusError
from activevital.common.keys import liveliness_key

STOP_GRACE_S = 5.0
PARENT_ENV = "ACTIVEVITAL_PARENT_PID"
PARENT_POLL_S = 0.5
_PR_SET_PDEATHSIG = 1


@dataclass
class Proc:
    """A started process: its name, handle and log file."""

    name: str
    popen: subprocess.Popen
    log_path: Path


def local_bus(robot_id: str, endpoint: str | None = None) -> tuple[str, dict[str, str], BusSettings]:
    """A loopback endpoint for a self-contained run: (endpoint, environment for its processes, bus
    settings for the caller). ``endpoint`` defaults to a fresh free port. The environment names the
    endpoint and robot for every child, drops any deployment Zenoh config, and keeps BLAS to one thread
    per process."""
    endpoint = endpoint or f"tcp/127.0.0.1:{free_port()}"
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


def port_is_free(port: int, host: str = "127.0.0.1") -> bool:
    """True when nothing listens on ``host:port`` (TCP) right now, so a router could bind it.

    Bound as Zenoh binds its listeners, with ``SO_REUSEADDR``: the connections of a router that just
    stopped linger in TIME_WAIT for a minute, which keep a plain bind out but not a router's (Linux
    still refuses it while anything listens there)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind((host, port))
        except OSError:
            return False
    return True


def listens_on(pid: int, port: int) -> bool | None:
    """Whether process ``pid`` holds a listening TCP socket on ``port`` (from ``/proc``); ``None``
    where ``/proc`` cannot tell (not Linux)."""
    inodes = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            if len(fields) > 9 and fields[3] == "0A" and int(fields[1].rsplit(":", 1)[1], 16) == port:
                inodes.add(fields[9])
    try:
        fds = os.listdir(f"/proc/{pid}/fd")
    except OSError:
        return None if not Path("/proc/net/tcp").exists() else False
    for fd in fds:
        with contextlib.suppress(OSError):
            if os.readlink(f"/proc/{pid}/fd/{fd}") in {f"socket:[{i}]" for i in inodes}:
                return True
    return False


def wait_port(port: int, proc: Proc, timeout_s: float) -> None:
    """Wait until ``proc`` (a router) listens on TCP ``port``; BusError if it dies or times out.

    Where ``/proc`` shows socket owners, the listener must be ``proc`` itself (another process on the
    same port is not taken for it); elsewhere a TCP connect to 127.0.0.1:``port`` has to do.
    """
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.popen.poll() is not None:
            raise BusError(f"the router exited with code {proc.popen.returncode}; see {proc.log_path}")
        owned = listens_on(proc.popen.pid, port)
        if owned:
            return
        if owned is None:
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.settimeout(0.2)
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    return
        time.sleep(0.05)
    raise BusError(f"the router did not listen on port {port} within {timeout_s} s; see {proc.log_path}")


def start(name: str, args: list[str], env: dict[str, str], log_dir: Path) -> Proc:
    """Start ``activevital ARGS`` in its own session with output to ``log_dir/NAME.log``.

    The child stops (SIGTERM) when this process dies, however it dies (see :func:`die_with_parent`).
    On Linux the parent-death signal follows the thread that forks, so call this from a thread that
    lives as long as the child should (the main thread).
    """
    log_path = log_dir / f"{name}.log"
    log = open(log_path, "wb")  # noqa: SIM115 - handed to the child, closed at stop
    popen = subprocess.Popen(
        [sys.executable, "-m", "activevital.cli", *args],
        env={**env, PARENT_ENV: str(os.getpid())},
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


def die_with_parent(environ: dict[str, str] | None = None) -> int | None:
    """In a child of :func:`start`: receive SIGTERM when the parent named in ``ACTIVEVITAL_PARENT_PID``
    dies. Returns the parent pid, or ``None`` when the variable is absent (not started by us).

    Two mechanisms, because either alone has a gap: Linux's ``prctl(PR_SET_PDEATHSIG, SIGTERM)`` acts
    at once but only on Linux; a daemon thread that sees ``os.getppid()`` change (the child re-parented)
    covers other systems within :data:`PARENT_POLL_S`. The variable is removed from the environment so
    that this process's own children are not tied to the grandparent.
    """
    env = os.environ if environ is None else environ
    value = env.pop(PARENT_ENV, None)
    if not value or not value.isdigit():
        return None
    parent = int(value)
    if sys.platform.startswith("linux"):
        with contextlib.suppress(OSError, AttributeError):
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0)

    def watch() -> None:
        while True:
            if os.getppid() != parent:  # re-parented: the parent is gone (or died before prctl)
                os.kill(os.getpid(), signal.SIGTERM)
                return
            time.sleep(PARENT_POLL_S)

    if os.getppid() != parent:
        os.kill(os.getpid(), signal.SIGTERM)
    threading.Thread(target=watch, name="parent-watchdog", daemon=True).start()
    return parent


def end_process(code: int) -> NoReturn:
    """End a process that opened a Zenoh session, with ``code``, without finalising the interpreter.

    Closing a session does not wait for the native threads that deliver samples: one may still be
    waiting for the GIL to enter a Python callback, and a native thread that takes the GIL while the
    interpreter finalises is unwound by CPython and aborts the process ("FATAL: exception not
    rethrown", SIGABRT: 3 of 15 camera stops under a flood of samples, and once in CI). Call it once
    every file and session is closed (each command does that in its own ``finally``); stdio and
    logging are flushed here."""
    logging.shutdown()
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):  # a closed pipe: nothing left to say to it
            stream.flush()
    os._exit(code)
