"""One-shot commands (``query``, ``status``, ``alarms``, ``doctor``) with no router at the endpoint end
within seconds with one line that says so, instead of retrying forever as a service does. Real processes."""

from __future__ import annotations

import json
import subprocess
import sys
import time

import pytest

from .conftest import free_port


@pytest.mark.parametrize("command", [["query", "vitals"], ["status"], ["alarms"]])
def test_a_one_shot_command_without_a_router_says_so_and_exits(command: list[str]) -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    started = time.monotonic()
    out = subprocess.run(
        [sys.executable, "-m", "activevital.cli", *command, "--connect", endpoint],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    took = time.monotonic() - started
    assert out.returncode == 2, out
    assert f"no Zenoh router answered at {endpoint} within 3 s" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    assert took < 30.0


def test_the_doctor_without_a_router_reports_it_unreachable() -> None:
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "activevital.cli",
            "doctor",
            "--json",
            "--timeout",
            "2",
            "--connect",
            endpoint,
        ],
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
    )
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert out.returncode != 0 and report["router"] == {"reachable": False}
    assert any(f"no Zenoh router answered at {endpoint}" in p for p in report["problems"]), report


@pytest.mark.parametrize(
    "command", [["record", "-o", "{tmp}/r.mcap"], ["vitals", "--store", "{tmp}/v.sqlite"]]
)
def test_a_service_waiting_for_its_router_stops_on_sigterm(command: list[str], tmp_path) -> None:
    """A service retries its router for good (systemd may start it first), but SIGTERM (what systemd's
    stop sends) still ends it at once, with nothing left running."""
    import signal

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "activevital.cli",
            *[c.format(tmp=tmp_path) for c in command],
            "--connect",
            endpoint,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        stdin=subprocess.DEVNULL,
    )
    try:
        time.sleep(3.0)  # well inside the wait for the router
        assert proc.poll() is None, proc.communicate()
        proc.send_signal(signal.SIGTERM)
        started = time.monotonic()
        _, err = proc.communicate(timeout=10)
        assert time.monotonic() - started < 5.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert "stopped before a router answered at" in err and "Traceback" not in err, err
