"""Zenoh sessions from settings, and typed publish / subscribe / query helpers.

Defaults are safe for a robot in a home: client mode, one explicit loopback endpoint (the local router,
``activevital router``), multicast scouting off, and nothing listening unless configured. A deployment
that needs TLS or access control passes a Zenoh JSON5 configuration file, which is loaded first; the
explicit settings then override it.
"""

from __future__ import annotations

import json
import logging
import os
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field, field_validator

from . import codec
from .errors import BusError, ConfigError, DecodeError
from .keys import Stream, key
from .messages import Message

log = logging.getLogger(__name__)

DEFAULT_PORT = 7447
DEFAULT_ENDPOINT = f"tcp/127.0.0.1:{DEFAULT_PORT}"
ZENOH_DEFAULT_WAIT_BEFORE_CLOSE_US = 5_000_000
WAIT_BEFORE_CLOSE_US = 60_000_000
ZENOH_DEFAULT_LEASE_MS = 10_000
LEASE_MS = 3_000
# glibc malloc: requests above MMAP get their own mapping; free memory above TRIM at a heap's top goes
# back to the kernel (see keep_freed_buffers_mapped).
MALLOC_MMAP_THRESHOLD_B = 16 << 20
MALLOC_TRIM_THRESHOLD_B = 32 << 20
_M_TRIM_THRESHOLD = -1  # glibc's mallopt parameter numbers (malloc.h)
_M_MMAP_THRESHOLD = -3
_malloc_tuned: bool | None = None

M = TypeVar("M", bound=Message)


class BusSettings(BaseModel):
    """How a process joins the bus."""

    model_config = ConfigDict(extra="forbid")

    robot_id: str = Field(default="robot0", description="[-] robot name, the second chunk of every key")
    mode: Literal["client", "peer", "router"] = Field(
        default="client", description="[enum] Zenoh session mode"
    )
    connect: list[str] = Field(
        default_factory=lambda: [DEFAULT_ENDPOINT], description="[-] endpoints to connect to"
    )
    listen: list[str] = Field(
        default_factory=list, description="[-] endpoints to listen on (router: its address)"
    )
    multicast_scouting: bool = Field(
        default=False, description="[-] Zenoh multicast scouting (off: explicit endpoints only)"
    )
    zenoh_config: Path | None = Field(
        default=None, description="[-] Zenoh JSON5 config file loaded before these settings (TLS, ACL)"
    )

    @field_validator("robot_id")
    @classmethod
    def _robot_id(cls, value: str) -> str:
        from .keys import check_robot_id

        return check_robot_id(value)

    def key(self, stream: Stream | str) -> str:
        """The full key of ``stream`` for this robot."""
        return key(self.robot_id, stream)


def bus_settings_from_env(**overrides: object) -> BusSettings:
    """Bus settings from ``ACTIVEVITAL_ROBOT_ID``, ``ACTIVEVITAL_CONNECT`` (comma-separated),
    ``ACTIVEVITAL_MODE``, ``ACTIVEVITAL_LISTEN`` and ``ACTIVEVITAL_ZENOH_CONFIG``, then ``overrides``."""
    values: dict[str, object] = {}
    env = os.environ
    if env.get("ACTIVEVITAL_ROBOT_ID"):
        values["robot_id"] = env["ACTIVEVITAL_ROBOT_ID"]
    if env.get("ACTIVEVITAL_CONNECT"):
        values["connect"] = [e.strip() for e in env["ACTIVEVITAL_CONNECT"].split(",") if e.strip()]
    if env.get("ACTIVEVITAL_LISTEN"):
        values["listen"] = [e.strip() for e in env["ACTIVEVITAL_LISTEN"].split(",") if e.strip()]
    if env.get("ACTIVEVITAL_MODE"):
        values["mode"] = env["ACTIVEVITAL_MODE"]
    if env.get("ACTIVEVITAL_ZENOH_CONFIG"):
        values["zenoh_config"] = env["ACTIVEVITAL_ZENOH_CONFIG"]
    values.update({k: v for k, v in overrides.items() if v is not None})
    try:
        return BusSettings(**values)  # type: ignore[arg-type]
    except ValueError as exc:
        raise ConfigError(f"bus settings: {exc}") from None


def zenoh_config(settings: BusSettings):  # -> zenoh.Config
    """A finished ``zenoh.Config`` for ``settings``."""
    import zenoh

    if settings.zenoh_config is not None:
        path = Path(settings.zenoh_config)
        if not path.is_file():
            raise ConfigError(f"{path}: Zenoh configuration file not found")
        try:
            config = zenoh.Config.from_file(str(path))
        except Exception as exc:  # zenoh raises its own ZError with a readable message
            raise ConfigError(f"{path}: not a valid Zenoh configuration: {exc}") from None
    else:
        config = zenoh.Config()
    config.insert_json5("mode", json.dumps(settings.mode))
    config.insert_json5("scouting/multicast/enabled", json.dumps(settings.multicast_scouting))
    config.insert_json5(
        "connect/endpoints", json.dumps(settings.connect if settings.mode != "router" else [])
    )
    config.insert_json5("listen/endpoints", json.dumps(settings.listen))
    # A measurement publisher blocks rather than drop (CongestionControl.BLOCK); Zenoh closes a link
    # that stays blocked longer than this (default 5 s), losing what was queued. A loaded robot
    # computer can stall that long, so wait up to a minute unless a config file chose a value.
    block = "transport/link/tx/queue/congestion_control/block/wait_before_close"
    if json.loads(config.get_json(block)) == ZENOH_DEFAULT_WAIT_BEFORE_CLOSE_US:
        config.insert_json5(block, json.dumps(WAIT_BEFORE_CLOSE_US))
    # A peer that dies is noticed after one lease; until then the router may hold a blocked publisher
    # (see above). 3 s instead of Zenoh's 10 s keeps a killed subscriber from stalling the others for
    # long, and matches deploy/zenoh/*.json5.
    lease = "transport/link/tx/lease"
    if json.loads(config.get_json(lease)) == ZENOH_DEFAULT_LEASE_MS:
        config.insert_json5(lease, json.dumps(LEASE_MS))
    if settings.mode == "client":
        # Keep retrying the router forever instead of failing at start: systemd may start us first.
        config.insert_json5("connect/timeout_ms", json.dumps({"client": -1}))
    return config


def keep_freed_buffers_mapped() -> bool:
    """Keep the memory of freed message buffers in this process instead of returning it to the kernel.

    A typed message travels through several buffers of its full size at once: the bytes taken out of
    Zenoh, the arrays' views of them held by the handler, the bytes it encodes to, the copy Zenoh takes.
    glibc's adaptive thresholds (mmap threshold raised to the largest freed block, trim at twice that)
    then give a 256 KB radar frame or a 1 MB image back to the kernel after every message and fault it
    in again on the next: 160 page faults per 256 KB round trip, about a quarter of its time
    (``activevital bench bus``). Fixed thresholds (blocks under :data:`MALLOC_MMAP_THRESHOLD_B` from
    the heap, up to :data:`MALLOC_TRIM_THRESHOLD_B` of free memory kept) stop that; a process holds on
    to its peak heap, not more. Nothing is changed where the user set glibc's own malloc variables
    (``MALLOC_*_``, ``GLIBC_TUNABLES``) or the C library is not glibc. Idempotent.

    Returns
    -------
    bool
        Whether the thresholds are this module's (now or from an earlier call).
    """
    global _malloc_tuned
    if _malloc_tuned is not None:
        return _malloc_tuned
    _malloc_tuned = False
    env = os.environ
    names = ("MMAP_THRESHOLD", "TRIM_THRESHOLD", "TOP_PAD", "MMAP_MAX")
    tunables = env.get("GLIBC_TUNABLES", "")
    if any(f"MALLOC_{n}_" in env or f"glibc.malloc.{n.lower()}" in tunables for n in names):
        return False
    import ctypes
    import platform

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):
        return False
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    _malloc_tuned = bool(mallopt(_M_MMAP_THRESHOLD, MALLOC_MMAP_THRESHOLD_B)) and bool(
        mallopt(_M_TRIM_THRESHOLD, MALLOC_TRIM_THRESHOLD_B)
    )
    return _malloc_tuned


def open_session(settings: BusSettings, connect_timeout_s: float | None = None):  # -> zenoh.Session
    """Open a Zenoh session; the caller closes it in ``finally`` (see :func:`session`).

    A client retries its router forever (a service may start before it), unless ``connect_timeout_s``
    is given: then no router within that time is a :class:`BusError` that says so, which is what a
    one-shot command (``query``, ``status``, ``alarms``, ``doctor``) wants instead of waiting for good.
    The first call in a process also keeps freed message buffers mapped
    (:func:`keep_freed_buffers_mapped`).
    """
    import zenoh

    keep_freed_buffers_mapped()
    config = zenoh_config(settings)
    bounded = settings.mode == "client" and connect_timeout_s is not None
    if bounded and connect_timeout_s is not None:  # (the second test for the type checker)
        timeout_ms = max(1, round(connect_timeout_s * 1000))
        config.insert_json5("connect/timeout_ms", json.dumps({"client": timeout_ms}))
        config.insert_json5("connect/exit_on_failure", json.dumps({"client": True}))
    try:
        return zenoh.open(config)
    except Exception as exc:
        if bounded:
            raise BusError(
                f"no Zenoh router answered at {', '.join(settings.connect) or '(no endpoint)'} within "
                f"{connect_timeout_s:g} s: is the router (or `activevital demo`) running, and is the address "
                "right? (--connect or ACTIVEVITAL_CONNECT; with TLS, a refused certificate looks the same)"
            ) from None
        raise BusError(
            f"cannot open a Zenoh session ({settings.mode} to {settings.connect}): {exc}"
        ) from None


ONE_SHOT_CONNECT_MIN_S = 3.0
"""[s] the least a one-shot command waits for its router (a TLS handshake on a slow link takes a while)."""


def connect_timeout(timeout_s: float) -> float:
    """[s] how long a one-shot command whose replies may take ``timeout_s`` waits for its router."""
    return max(ONE_SHOT_CONNECT_MIN_S, timeout_s)


@contextmanager
def session(settings: BusSettings, connect_timeout_s: float | None = None) -> Iterator[Any]:
    """A Zenoh session closed on exit, whatever happens (a live Python callback would hang the exit);
    ``connect_timeout_s`` as :func:`open_session`."""
    s = open_session(settings, connect_timeout_s)
    try:
        yield s
    finally:
        s.close()


class Publisher:
    """Typed publisher: encodes each message with the codec and puts it on one key."""

    def __init__(
        self, zsession, full_key: str, cls: type[Message], drop_when_congested: bool = False
    ) -> None:
        import zenoh

        self.key = full_key
        self.cls = cls
        # Measurements that must not be lost block; images (which a newer one replaces) are dropped
        # under congestion so that a slow subscriber never stalls capture.
        congestion = zenoh.CongestionControl.DROP if drop_when_congested else zenoh.CongestionControl.BLOCK
        self._pub = zsession.declare_publisher(
            full_key, congestion_control=congestion, reliability=zenoh.Reliability.RELIABLE
        )
        self.published = 0

    def put(self, message: Message) -> None:
        """Encode and publish ``message`` (it must be of this publisher's class)."""
        if type(message) is not self.cls:
            raise TypeError(f"{self.key} carries {self.cls.__name__}, not {type(message).__name__}")
        self._pub.put(codec.encode(message))
        self.published += 1

    def undeclare(self) -> None:
        """Release the publisher (before its session closes)."""
        self._pub.undeclare()


class RejectLog:
    """Counts rejected samples per key and logs at most one line per key per interval."""

    def __init__(self, interval_s: float = 10.0) -> None:
        self.interval_s = interval_s
        self.counts: dict[str, int] = {}
        self.last_error: str | None = None
        self._last_logged: dict[str, float] = {}
        self._lock = threading.Lock()

    def reject(self, full_key: str, error: Exception) -> None:
        """Count one rejected sample on ``full_key``; log it unless this key logged within the interval."""
        with self._lock:
            self.counts[full_key] = self.counts.get(full_key, 0) + 1
            self.last_error = f"{full_key}: {error}"
            now = time.monotonic()
            if now - self._last_logged.get(full_key, -1e9) >= self.interval_s:
                self._last_logged[full_key] = now
                log.warning("rejected a sample on %s (%d so far): %s", full_key, self.counts[full_key], error)

    @property
    def total(self) -> int:
        """[-] rejected samples over every key."""
        with self._lock:
            return sum(self.counts.values())


def subscribe(
    zsession,
    full_key: str,
    cls: type[M],
    on_message: Callable[[str, M], None],
    rejects: RejectLog | None = None,
):
    """Subscribe to ``full_key`` (may be a key expression) and call ``on_message(key, msg)`` for every
    sample that decodes and validates as ``cls``. Samples that do not are counted in ``rejects`` and
    dropped; nothing a sender puts on the bus can raise out of the callback."""

    # A key without wildcards matches only itself, so every sample's key is ``full_key`` and need not be
    # converted from Zenoh's KeyExpr per sample (the callback runs once per message, on a cold core).
    literal = "*" not in full_key and "$" not in full_key

    def callback(sample) -> None:
        try:
            message = codec.decode(sample.payload.to_bytes(), cls)
        except DecodeError as exc:
            if rejects is not None:
                rejects.reject(str(sample.key_expr), exc)
            return
        sample_key = full_key if literal else str(sample.key_expr)
        try:
            on_message(sample_key, message)
        except Exception as exc:  # the one bad-input boundary: a handler bug must not kill the zenoh thread
            log.exception("handler for %s failed", sample_key)
            if rejects is not None:
                rejects.reject(sample_key, exc)

    return zsession.declare_subscriber(full_key, callback)


def get(
    zsession, selector: str, cls: type[M], timeout_s: float = 2.0, payload: bytes | None = None
) -> list[M]:
    """Query ``selector`` and return every reply that decodes as ``cls`` (error replies raise BusError).

    Every reply counts: a queryable of this project answers a list (the history, the open alarms) as
    several replies on its one key, which Zenoh's default consolidation would cut to the newest one
    whenever the selector has no ``_time``."""
    import zenoh

    replies = zsession.get(
        selector, timeout=timeout_s, payload=payload, consolidation=zenoh.ConsolidationMode.NONE
    )
    messages: list[M] = []
    for reply in replies:
        if reply.ok is None:
            raise BusError(f"query {selector} failed: {reply.err.payload.to_string()}")
        messages.append(codec.decode(reply.ok.payload.to_bytes(), cls))
    return messages
