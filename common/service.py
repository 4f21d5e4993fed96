"""The service shell every ActiveVital process runs in.

A service is a function ``body(ctx)`` that declares its publishers and subscriptions on ``ctx`` and then
loops until ``ctx.stop`` is set. :func:`run_service` does everything around it, the same way for every
service: signal handlers for SIGINT and SIGTERM, the Zenoh session, a liveliness token, the
``{service}/status`` queryable, counting and dropping bad samples, and closing the session in
``finally`` (a Python callback still declared at exit would hang the interpreter).

Subscriptions deliver into one inbox that the body drains on its own thread (``ctx.poll``), so the
service logic runs single-threaded and needs no locks. A service that needs a worker thread (the
camera's capture loop) starts it with ``ctx.thread``: :func:`run_service` joins it at stop before the
session closes, because a thread still running while the interpreter finalises can abort the process.
"""

from __future__ import annotations

import logging
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from typing import Any, TypeVar

from . import codec
from .bus import BusSettings, Publisher, RejectLog, open_session, subscribe
from .errors import ActiveVitalError
from .keys import Stream, liveliness_key, status_key
from .messages import Header, Message, Status

log = logging.getLogger(__name__)

M = TypeVar("M", bound=Message)

INBOX_CAPACITY = 20_000
WORKER_JOIN_S = 3.0
"""[s] how long a stopping service waits for its worker threads (the demo's SIGKILL comes after 5 s)."""


class ServiceContext:
    """What a service body sees: its session, typed declarations, counters and the stop event."""

    def __init__(self, name: str, bus: BusSettings, zsession: Any, stop: threading.Event) -> None:
        self.name = name
        self.bus = bus
        self.session = zsession
        self.stop = stop
        self.counters: dict[str, int] = {}
        self.detail: dict[str, str] = {}
        self.rejects = RejectLog()
        self.state = "starting"
        self.last_error: str | None = None
        self.started = time.monotonic()
        self._inbox: queue.Queue[tuple[str, str, Message]] = queue.Queue(maxsize=INBOX_CAPACITY)
        self._declared: list[Any] = []
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self.subscribed: set[str] = set()
        """Streams given to :meth:`subscribe` (lock-step finds its upstream services from them)."""
        from .lockstep import LockstepGate

        self.lockstep = LockstepGate(self)
        """Lock-step simulation (``activevital.common.lockstep``): inactive unless a sim/step names us."""

    # -- declarations ------------------------------------------------------------------------------
    def publisher(
        self, stream: Stream | str, cls: type[Message], drop_when_congested: bool = False
    ) -> Publisher:
        """A typed publisher on this robot's ``stream``."""
        pub = Publisher(self.session, self.bus.key(stream), cls, drop_when_congested)
        self._declared.append(pub)
        return pub

    def track(self, declared: Any) -> Any:
        """Undeclare ``declared`` (a raw Zenoh publisher, subscriber or queryable) when the service
        stops, before its session closes; returns it."""
        self._declared.append(declared)
        return declared

    def untrack(self, declared: Any) -> None:
        """Undeclare ``declared`` now instead of at stop."""
        self._declared.remove(declared)
        declared.undeclare()

    def subscribe(self, stream: Stream | str, cls: type[Message], key_expr: str | None = None) -> None:
        """Deliver every valid ``cls`` sample of ``stream`` to the inbox (see :meth:`poll`)."""
        tag = stream.value if isinstance(stream, Stream) else stream
        full_key = key_expr or self.bus.key(stream)
        self.subscribed.add(tag)

        def deliver(sample_key: str, message: Message) -> None:
            try:
                self._inbox.put_nowait((tag, sample_key, message))
            except queue.Full:
                self.count("inbox_dropped")
            self.lockstep.received(tag, sample_key)

        self._declared.append(subscribe(self.session, full_key, cls, deliver, self.rejects))

    def queryable(
        self, stream: Stream | str, answer: Callable[[str], list[Message]], full_key: str | None = None
    ) -> None:
        """Answer queries on ``stream`` (or ``full_key``) with ``answer(parameters)``; an exception
        becomes an error reply and is counted, and the service goes on."""
        full_key = full_key or self.bus.key(stream)

        def handler(query) -> None:
            try:
                for message in answer(str(query.parameters)):
                    query.reply(full_key, codec.encode(message))
            except Exception as exc:  # the query boundary: a bad query must not kill the service
                self.rejects.reject(full_key, exc)
                query.reply_err(str(exc))

        self._declared.append(self.session.declare_queryable(full_key, handler))

    def thread(self, target: Callable[[], None], name: str) -> threading.Thread:
        """Start ``target`` on a worker thread that :func:`run_service` joins at stop, before the
        session closes. A worker must return soon after ``stop`` is set: one still running when the
        interpreter exits (a daemon thread) can abort it (SIGABRT) as it takes the GIL or a stdio lock."""
        worker = threading.Thread(target=target, name=name, daemon=True)
        self._threads.append(worker)
        worker.start()
        return worker

    def join_threads(self, timeout_s: float) -> list[str]:
        """Join every worker of :meth:`thread` within ``timeout_s`` in all; the names still running."""
        deadline = time.monotonic() + timeout_s
        for worker in self._threads:
            worker.join(max(0.0, deadline - time.monotonic()))
        return [w.name for w in self._threads if w.is_alive()]

    # -- the loop ----------------------------------------------------------------------------------
    def poll(self, timeout_s: float = 0.05) -> list[tuple[str, str, Message]]:
        """Every message waiting in the inbox (after waiting up to ``timeout_s`` for the first).

        In a lock-step simulation, the messages of the next released step(s) in stamp order instead,
        the steps before acknowledged (``activevital.common.lockstep``).
        """
        if self.lockstep.active:
            return self.lockstep.poll(timeout_s)
        items: list[tuple[str, str, Message]] = []
        try:
            items.append(self._inbox.get(timeout=timeout_s))
        except queue.Empty:
            return items
        items += self.drain_inbox()
        if self.lockstep.active:
            # The first sim/step arrived while we waited: what came after it belongs to a step.
            self.lockstep.hold(items)
            return []
        return items

    def drain_inbox(self) -> list[tuple[str, str, Message]]:
        """Every message waiting in the inbox now, without waiting."""
        items: list[tuple[str, str, Message]] = []
        while True:
            try:
                items.append(self._inbox.get_nowait())
            except queue.Empty:
                return items

    def count(self, counter: str, n: int = 1) -> None:
        """Add ``n`` to the status counter ``counter`` (thread-safe)."""
        with self._lock:
            self.counters[counter] = self.counters.get(counter, 0) + n

    def status(self, stamp_ns: int = 0) -> Status:
        """The service's current :class:`Status`."""
        with self._lock:
            counters = dict(self.counters)
        for k, n in self.rejects.counts.items():
            counters[f"rejected:{k.rsplit('/', 2)[-2]}/{k.rsplit('/', 1)[-1]}"] = n
        counters["rejected"] = self.rejects.total
        return Status(
            header=Header(stamp_ns=stamp_ns),
            service=self.name,
            state=self.state,  # type: ignore[arg-type]
            uptime_s=time.monotonic() - self.started,
            counters=counters,
            last_error=self.last_error or self.rejects.last_error,
            detail=dict(self.detail),
        )

    def close(self) -> None:
        """Undeclare everything this context declared (newest first); idempotent."""
        for declared in reversed(self._declared):
            try:
                declared.undeclare()
            except Exception:  # already gone with a dead session: nothing left to release
                log.debug("undeclare failed", exc_info=True)
        self._declared.clear()


STOP_SIGNALS = (signal.SIGTERM, signal.SIGINT)
_stop_state: dict[str, Any] = {"event": None, "reader": None}
_stop_lock = threading.Lock()


def install_stop_handlers(stop: threading.Event) -> None:
    """SIGINT and SIGTERM set ``stop`` (a background process of a non-interactive shell ignores
    SIGINT; SIGTERM is what systemd and the demo send). Call from the main thread.

    No lock is taken in a signal handler. A Python handler runs in the main thread between two
    bytecodes, possibly while that same thread holds ``stop``'s internal lock (inside ``stop.wait``,
    or inside the ``stop.set`` of a first signal when a second one comes), and ``stop.set()`` there
    waits for itself for ever: a service hung for good after two SIGTERMs arrived together (the
    parent-death signal and the parent watchdog's, :func:`activevital.processes.die_with_parent`).
    So the C-level handler only writes the signal's number to a pipe (``signal.set_wakeup_fd``), the
    Python handler does nothing, and a daemon thread that reads the pipe sets ``stop``. The latest
    call's ``stop`` is the one set (one service per process).
    """
    with _stop_lock:
        _stop_state["event"] = stop
        if _stop_state["reader"] is None:
            read_fd, write_fd = os.pipe()
            os.set_blocking(write_fd, False)
            signal.set_wakeup_fd(write_fd, warn_on_full_buffer=False)
            reader = threading.Thread(
                target=_set_stop_on_signals, args=(read_fd,), name="stop-signals", daemon=True
            )
            reader.start()
            _stop_state["reader"] = reader
    for signum in STOP_SIGNALS:
        signal.signal(signum, _note_stop_signal)


def _note_stop_signal(signum: int, frame: Any) -> None:
    """The Python-level handler of :data:`STOP_SIGNALS`: nothing (the wakeup pipe carries the signal)."""


def _set_stop_on_signals(read_fd: int) -> None:
    """Set the installed stop event for every stop signal written to the wakeup pipe."""
    wanted = {int(s) for s in STOP_SIGNALS}
    while True:
        try:
            data = os.read(read_fd, 64)
        except InterruptedError:
            continue
        if not data:
            return
        if wanted.intersection(data):
            event = _stop_state["event"]
            if event is not None:
                event.set()


def _open_unless_stopped(bus: BusSettings, stop: threading.Event, poll_s: float = 0.1):
    """The session of ``bus``, or None when ``stop`` is set first.

    A client waits for its router for as long as it takes (systemd may start the service first), inside
    ``zenoh.open``, which no signal interrupts: opened in the main thread, a SIGTERM to a service whose
    router never came was seen by no one until SIGKILL. So the session opens in a daemon thread (Zenoh
    lets the interpreter run meanwhile) and the main thread watches ``stop``; a session that opens after
    the service gave up is closed by that thread.
    """
    opened = threading.Event()
    outcome: dict[str, Any] = {}
    lock = threading.Lock()

    def open_it() -> None:
        try:
            zsession = open_session(bus)
        except BaseException as exc:  # handed to the main thread, which raises it
            outcome["error"] = exc
        else:
            with lock:
                abandoned = outcome.get("abandoned", False)
                outcome["session"] = zsession
            if abandoned:
                zsession.close()
        finally:
            opened.set()

    threading.Thread(target=open_it, name="bus-open", daemon=True).start()
    while not opened.wait(poll_s):
        if stop.is_set():
            with lock:
                if "session" not in outcome:
                    outcome["abandoned"] = True
                    return None
    if "error" in outcome:
        raise outcome["error"]
    return outcome["session"]


def run_service(name: str, bus: BusSettings, body: Callable[[ServiceContext], None]) -> int:
    """Run ``body`` as service ``name`` until SIGINT/SIGTERM; returns the process exit code."""
    stop = threading.Event()
    install_stop_handlers(stop)
    zsession = _open_unless_stopped(bus, stop)
    if zsession is None:
        log.info("%s stopped before a router answered at %s", name, bus.connect or bus.listen)
        return 0
    ctx = ServiceContext(name, bus, zsession, stop)
    token = None
    try:
        ctx.lockstep.declare()

        def answer_status(_: str) -> list[Message]:
            return [ctx.status(time.time_ns())]

        ctx.queryable(f"{name}/status", answer_status, full_key=status_key(bus.robot_id, name))
        ctx.state = "running"
        # The token last: whoever sees the service alive can already ask its status (declarations
        # reach the router in the order they are made).
        token = zsession.liveliness().declare_token(liveliness_key(bus.robot_id, name))
        log.info("%s running as %s on %s", name, bus.mode, bus.connect or bus.listen)
        body(ctx)
        return 0
    except ActiveVitalError as exc:
        ctx.state = "error"
        log.error("%s: %s", name, exc)
        return 2
    finally:
        ctx.state = "stopping"
        stop.set()
        # Workers first, while the session still carries what they publish.
        stuck = ctx.join_threads(WORKER_JOIN_S)
        ctx.close()
        if token is not None:
            try:
                token.undeclare()
            except Exception:
                log.debug("liveliness token already gone", exc_info=True)
        zsession.close()
        if stuck:
            # A worker blocked past the grace period: exit without finalizing the interpreter under it
            # (which aborts the process) and say which one it was.
            log.error(
                "%s: worker thread(s) %s did not stop within %g s", name, ", ".join(stuck), WORKER_JOIN_S
            )
            logging.shutdown()
            os._exit(3)
        log.info("%s stopped", name)
