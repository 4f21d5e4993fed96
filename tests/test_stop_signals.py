"""A stop signal sets the service's stop event even when it lands while the main thread holds that
event's own lock: the state in which two SIGTERMs arriving together (the parent-death signal and the
parent watchdog's) hung a demo's controller and vision for good."""

from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

SCRIPT = textwrap.dedent(
    """
    import os, signal, sys, threading, time
    from activevital.common.service import install_stop_handlers

    stop = threading.Event()
    install_stop_handlers(stop)
    # Hold the event's internal lock, as the main thread does inside stop.wait() or inside the
    # stop.set() of a first signal, and let the signals land meanwhile.
    with stop._cond:
        for _ in range(3):
            os.kill(os.getpid(), signal.SIG{name})
            time.sleep(0.05)
        held_while_set = stop.is_set()
    print("released", held_while_set, flush=True)
    print("stopped" if stop.wait(5.0) else "not stopped", flush=True)
    """
)


@pytest.mark.parametrize("name", ["TERM", "INT"])
def test_a_stop_signal_landing_while_the_stop_lock_is_held_still_stops(name: str) -> None:
    proc = subprocess.run(
        [sys.executable, "-c", SCRIPT.format(name=name)], capture_output=True, text=True, timeout=20
    )
    assert proc.returncode == 0, proc.stderr
    # the event could not be set while the lock was held (nothing set it from the handler), and was
    # set as soon as it was released
    assert proc.stdout.split() == ["released", "False", "stopped"], (proc.stdout, proc.stderr)


def test_other_signals_do_not_stop() -> None:
    script = SCRIPT.replace("signal.SIG{name}", "signal.SIGUSR1").replace("stop.wait(5.0)", "stop.wait(0.5)")
    script = script.replace(
        "install_stop_handlers(stop)",
        "install_stop_handlers(stop); signal.signal(signal.SIGUSR1, lambda *a: None)",
    )
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=20)
    assert proc.stdout.split() == ["released", "False", "not", "stopped"], (proc.stdout, proc.stderr)
