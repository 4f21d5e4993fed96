"""``processes.port_is_free``, which decides whether the demo takes the default endpoint, against real
Zenoh routers: a router that just stopped leaves its connections in TIME_WAIT, which must not make the
next demo move to another port (the commands of other shells would then not find it)."""

from __future__ import annotations

import time
from pathlib import Path

from activevital.common.bus import BusSettings, open_session
from activevital.processes import port_is_free

from .conftest import free_port


def _router(port: int):
    return open_session(
        BusSettings(robot_id="ports", mode="router", connect=[], listen=[f"tcp/127.0.0.1:{port}"])
    )


def _time_wait_on(port: int) -> bool:
    """Whether a TCP connection with local ``port`` is in TIME_WAIT (state 06 of ``/proc/net/tcp``)."""
    lines = Path("/proc/net/tcp").read_text().splitlines()[1:]
    return any(
        f[3] == "06" and int(f[1].rsplit(":", 1)[1], 16) == port for f in (line.split() for line in lines)
    )


def test_a_port_is_taken_while_a_router_listens_and_free_once_it_stopped() -> None:
    port = free_port()
    router = _router(port)
    client = None
    try:
        assert not port_is_free(port)
        client = open_session(BusSettings(robot_id="ports", connect=[f"tcp/127.0.0.1:{port}"]))
        time.sleep(0.3)
    finally:
        router.close()  # the router's side closes first: its connection stays in TIME_WAIT
        time.sleep(0.3)
        if client is not None:
            client.close()
    assert _time_wait_on(port), "the stopped router left no connection in TIME_WAIT"
    assert port_is_free(port)
    again = _router(port)  # and a router does bind it, as the check said
    try:
        assert not port_is_free(port)
    finally:
        again.close()
