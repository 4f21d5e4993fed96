"""The demo's lifecycle: whatever stops it (SIGTERM, SIGHUP, SIGINT, or SIGKILL that it never sees),
none of the processes it started is left after 5 s; and on a machine where the default endpoint is
free, the other commands reach a running demo with no flags."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from .conftest import free_port, wait_for

pytestmark = pytest.mark.slow

SERVICES = 8  # router, recorder, vitals, controller, arm, vision, camera, radar_ingest
GONE_WITHIN_S = 5.0


def _children(pid: int) -> list[int]:
    """Pids of the live (not zombie) processes whose parent is ``pid``."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            stat = _stat(int(entry))
            if stat is not None and stat[1] == pid and stat[0] != "Z":
                out.append(int(entry))
    return out


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of ``pid``, or None when it no longer exists."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text.rsplit(")", 1)[1].split()
    return fields[0], int(fields[1])


def _alive(pids: list[int]) -> list[int]:
    """Those of ``pids`` still running (a zombie waiting for a reaper has stopped)."""
    return [p for p in pids if (s := _stat(p)) is not None and s[0] != "Z"]


class _Demo:
    """A demo as a user starts it, its output collected as it comes."""

    def __init__(self, argv: list[str], env: dict[str, str] | None = None) -> None:
        self.lines: list[str] = []
        self.proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            text=True,
            env=env,
            start_new_session=True,  # the signal comes from the test alone, not from a shared group
        )
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line)

    def output(self) -> str:
        return "".join(self.lines)

    def wait_exit(self, timeout_s: float) -> int:
        """The exit code, once the process has ended and its last output has been read: the reader
        thread can still hold the final lines when ``wait`` returns."""
        code = self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=timeout_s)
        return code

    def wait_running(self, timeout_s: float = 180.0) -> None:
        """Until the table header is printed: every service alive and the simulated radar started."""
        wait_for(
            lambda: any("HR true" in line for line in self.lines) or self.proc.poll() is not None,
            timeout_s,
            "the demo to start every process",
        )
        assert self.proc.poll() is None, self.output()[-3000:]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._reader.join(timeout=5)


def _demo_argv(tmp_path: Path, *extra: str) -> list[str]:
    return [
        sys.executable,
        "-m",
        "activevital.cli",
        "demo",
        "--duration",
        "300",
        "--speed",
        "1",
        "--record",
        str(tmp_path / "demo.mcap"),
        *extra,
    ]


@pytest.mark.parametrize(
    "sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGINT, signal.SIGKILL], ids=lambda s: s.name
)
def test_a_stopped_demo_leaves_none_of_its_processes(sig: signal.Signals, tmp_path: Path) -> None:
    demo = _Demo(_demo_argv(tmp_path, "--listen", f"tcp/127.0.0.1:{free_port()}"))
    children: list[int] = []
    try:
        demo.wait_running()
        children = _children(demo.proc.pid)
        assert len(children) == SERVICES, (children, demo.output()[-3000:])
        demo.proc.send_signal(sig)
        sent = time.monotonic()
        wait_for(
            lambda: not _alive(children), GONE_WITHIN_S, f"the demo's processes to stop after {sig.name}"
        )
        took = time.monotonic() - sent
        if sig != signal.SIGKILL:
            # The demo itself stops them, says so, and exits with 128 + the signal.
            code = demo.wait_exit(30)
            assert code == 128 + sig, demo.output()[-3000:]
            assert (
                f"demo stopped by {sig.name}: every process it started ({SERVICES}) was stopped"
                in demo.output()
            )
            assert "Traceback" not in demo.output()
        else:
            # The demo never saw it; its children stopped by themselves (parent-death signal or watchdog).
            assert demo.proc.wait(timeout=5) == -signal.SIGKILL
        print(f"{sig.name}: {len(children)} processes gone {took:.2f} s after the signal")
    finally:
        demo.close()
        for pid in _alive(children):  # never leave anything behind, even when the test fails
            os.kill(pid, signal.SIGKILL)


def _netns_unavailable() -> str | None:
    if os.geteuid() != 0:
        return "a private network namespace needs root (ip netns add)"
    if shutil.which("ip") is None:
        return "no `ip` command (iproute2) to make a network namespace"
    probe = f"avlife{os.getpid()}"
    made = subprocess.run(["ip", "netns", "add", probe], capture_output=True, text=True)
    if made.returncode != 0:
        return f"cannot make a network namespace: {made.stderr.strip()}"
    subprocess.run(["ip", "netns", "del", probe], capture_output=True)
    return None


@pytest.mark.netns
@pytest.mark.skipif(_netns_unavailable() is not None, reason=str(_netns_unavailable()))
def test_other_commands_reach_a_demo_with_no_flags(tmp_path: Path) -> None:
    """In a network namespace of its own (so that the default port is certainly free, and no other run
    on this machine is reached by mistake) the demo takes tcp/127.0.0.1:7447 and the default robot id,
    and `status`, `query vitals` and `record` find it with no flag at all."""
    ns = f"avdemo{os.getpid()}"
    subprocess.run(["ip", "netns", "add", ns], check=True, capture_output=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("ACTIVEVITAL_")}
    demo: _Demo | None = None
    try:
        subprocess.run(["ip", "-n", ns, "link", "set", "lo", "up"], check=True, capture_output=True)
        inside = ["ip", "netns", "exec", ns]
        demo = _Demo([*inside, *_demo_argv(tmp_path, "--speed", "4")], env=env)
        demo.wait_running()
        assert "bus tcp/127.0.0.1:7447   robot robot0" in demo.output(), demo.output()
        assert "other shells reach it with no flags" in demo.output(), demo.output()

        def cli(*args: str) -> subprocess.CompletedProcess:
            return subprocess.run(
                [*inside, sys.executable, "-m", "activevital.cli", *args],
                capture_output=True,
                text=True,
                timeout=120,
                env=env,
            )

        status = cli("status", "--json")
        assert status.returncode == 0, status.stderr
        assert {"router", "vitals", "radar_ingest"} <= set(json.loads(status.stdout.splitlines()[-1]))
        wait_for(
            lambda: cli("query", "vitals", "--json").returncode == 0,
            120,
            "a first vitals estimate",
            interval_s=1.0,
        )
        record = tmp_path / "plain.mcap"
        recorded = cli("record", "-o", str(record), "--duration", "3")
        assert recorded.returncode == 0, recorded.stderr
        from activevital.common.keys import Stream, key
        from activevital.common.recording import read_recording

        keys = {m.key for m in read_recording(record)}
        assert key("robot0", Stream.RADAR_FRAMES) in keys, sorted(keys)
    finally:
        if demo is not None:
            demo.proc.send_signal(signal.SIGTERM)
            try:
                demo.wait_exit(30)
            finally:
                demo.close()
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.mark.netns
@pytest.mark.skipif(_netns_unavailable() is not None, reason=str(_netns_unavailable()))
def test_a_demo_whose_default_port_is_taken_prints_the_command_that_reaches_it(tmp_path: Path) -> None:
    ns = f"avtaken{os.getpid()}"
    subprocess.run(["ip", "netns", "add", ns], check=True, capture_output=True)
    env = {k: v for k, v in os.environ.items() if not k.startswith("ACTIVEVITAL_")}
    inside = ["ip", "netns", "exec", ns]
    holder = demo = None
    try:
        subprocess.run(["ip", "-n", ns, "link", "set", "lo", "up"], check=True, capture_output=True)
        # Something else (here a bare TCP listener) already holds the default port.
        holder = subprocess.Popen(
            [*inside, sys.executable, "-c", _HOLD_7447], stdout=subprocess.PIPE, text=True, env=env
        )
        assert holder.stdout is not None and holder.stdout.readline().strip() == "listening"
        demo = _Demo([*inside, *_demo_argv(tmp_path)], env=env)
        demo.wait_running()
        hint = next(line for line in demo.lines if "other shells reach it with" in line)
        assert "(tcp/127.0.0.1:7447 is in use)" in hint, hint
        command = hint.split("reach it with: ", 1)[1].split(" (", 1)[0].split()
        assert command[:3] == ["activevital", "query", "vitals"] and command[3] == "--connect", hint
        assert command[4] != "tcp/127.0.0.1:7447" and "--robot-id" not in command, hint
        status = subprocess.run(
            [*inside, sys.executable, "-m", "activevital.cli", "status", "--json", *command[3:]],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert status.returncode == 0, status.stderr
        assert {"router", "vitals", "radar_ingest"} <= set(json.loads(status.stdout.splitlines()[-1]))
    finally:
        if demo is not None:
            demo.proc.send_signal(signal.SIGTERM)
            try:
                demo.wait_exit(30)
            finally:
                demo.close()
        if holder is not None:
            holder.kill()
            holder.wait()
        subprocess.run(["ip", "netns", "del", ns], capture_output=True)


_HOLD_7447 = """
import socket, sys, time
s = socket.socket()
s.bind(("127.0.0.1", 7447))
s.listen()
print("listening", flush=True)
time.sleep(600)
"""
