"""``activevital dashboard``: the caregiver page, served on localhost, fed from the bus.

The server is an ordinary bus client. Every request of the page becomes the query any client makes:
``vitals/latest`` and ``vitals/alarms`` for the live view, ``vitals/trend`` for the 24 h trend,
``vitals/alarms/ack?id=ID`` for the acknowledge button; the breathing waveform is the last
``vitals/waveform`` it received. It keeps no vitals state of its own, so the page shows what the
vitals service answers and nothing else. The page and its script ship in the package
(``activevital/dashboard/static``): no CDN, it works offline.

It binds 127.0.0.1 by default and refuses any other address unless ``allow_remote`` is set; a remote
page should go through the deployment's identity model instead (the dashboard joins the bus as a
client with its own certificate, e.g. ``viewer``, and stays on loopback behind an authenticating
proxy). Requests whose ``Host`` is not the bound address are refused (DNS rebinding), and an
acknowledgement must come from the page's own script (a custom header a cross-site form cannot send).
"""

from __future__ import annotations

import ipaddress
import json
import logging
import threading
import time
from http import HTTPStatus
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from importlib import resources
from typing import Any
from urllib.parse import urlparse

from pydantic import BaseModel, ConfigDict, Field, model_validator

from activevital.common import codec
from activevital.common.bus import BusSettings, get, open_session
from activevital.common.errors import ActiveVitalError, BusError, ConfigError, DecodeError
from activevital.common.keys import Stream
from activevital.common.messages import VitalsAlarm, VitalsEstimate, VitalsTrend, VitalsWaveform
from activevital.common.service import install_stop_handlers

log = logging.getLogger(__name__)

_NS = 1_000_000_000
_STATIC = {
    "/": ("index.html", "text/html; charset=utf-8"),
    "/app.js": ("app.js", "text/javascript; charset=utf-8"),
    "/style.css": ("style.css", "text/css; charset=utf-8"),
}
ACK_HEADER = "X-ActiveVital-Ack"


class DashboardSettings(BaseModel):
    """Settings of the caregiver page."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    host: str = Field(default="127.0.0.1", description="[-] address the page is served on")
    port: int = Field(default=8470, ge=0, le=65535, description="[-] TCP port (0: any free port)")
    allow_remote: bool = Field(
        default=False, description="[-] allow an address other than loopback (see the module docstring)"
    )
    query_timeout_s: float = Field(default=2.0, gt=0, description="[s] timeout of each bus query")
    trend_hours: float = Field(default=24.0, gt=0, le=24 * 31, description="[h] span of the trend")
    trend_bucket_s: float = Field(default=300.0, ge=1, description="[s] bucket of the trend")

    @model_validator(mode="after")
    def _loopback_unless_allowed(self) -> DashboardSettings:
        if not self.allow_remote and not _is_loopback(self.host):
            raise ValueError(
                f"host {self.host!r} is not a loopback address; the page has no login of its own "
                "(set allow_remote only behind an authenticating proxy)"
            )
        return self


def _is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def estimate_row(e: VitalsEstimate) -> dict[str, Any]:
    """What the page shows of an estimate."""
    return {
        "stamp_s": e.header.stamp_ns / _NS,
        "hr_bpm": e.hr_bpm,
        "br_bpm": e.br_bpm,
        "hr_valid": e.hr_valid,
        "br_valid": e.br_valid,
        "hr_quality_db": e.hr_quality_db,
        "br_quality_db": e.br_quality_db,
        "flags": e.flags,
        "algorithm": e.algorithm,
        "range_m": e.range_m,
    }


def alarm_row(a: VitalsAlarm) -> dict[str, Any]:
    """What the page shows of an alarm."""
    return {
        "id": a.alarm_id,
        "kind": a.kind.value,
        "severity": a.severity,
        "message": a.message,
        "started_s": a.started_ns / _NS,
        "raised_s": a.raised_ns / _NS,
        "condition_active": a.condition_active,
        "acknowledged": a.acknowledged,
        "restored": a.restored,
    }


class Dashboard:
    """The bus side of the page: the queries it makes and the last waveform."""

    def __init__(self, settings: DashboardSettings, zsession: Any) -> None:
        self.settings = settings
        self.session = zsession
        self.bus = settings.bus
        self._lock = threading.Lock()
        self._waveform: VitalsWaveform | None = None

        def on_waveform(sample) -> None:
            try:
                waveform = codec.decode(sample.payload.to_bytes(), VitalsWaveform)
            except DecodeError:
                return
            with self._lock:
                self._waveform = waveform

        self._subscriber = zsession.declare_subscriber(self.bus.key(Stream.VITALS_WAVEFORM), on_waveform)

    def close(self) -> None:
        """Undeclare the subscriber (before the session closes)."""
        self._subscriber.undeclare()

    def _get(self, selector: str, cls):
        return get(self.session, selector, cls, timeout_s=self.settings.query_timeout_s)

    def live(self) -> dict[str, Any]:
        """Latest estimate, open alarms and the last breathing waveform."""
        latest = self._get(self.bus.key(Stream.VITALS_LATEST), VitalsEstimate)
        alarms = self._get(self.bus.key(Stream.VITALS_ALARMS), VitalsAlarm)
        with self._lock:
            waveform = self._waveform
        wave = None
        if waveform is not None:
            step = max(1, waveform.breath_mm.size // 400)  # the page draws at most 400 points
            wave = {
                "start_s": waveform.window_start_ns / _NS,
                "dt_s": step / waveform.sample_rate_hz,
                "breath_mm": [round(float(v), 4) for v in waveform.breath_mm[::step]],
            }
        return {
            "robot_id": self.bus.robot_id,
            "latest": estimate_row(latest[-1]) if latest else None,
            "alarms": [alarm_row(a) for a in alarms],
            "waveform": wave,
            "served_at": time.time(),
        }

    def trend(self) -> dict[str, Any]:
        """HR and BR medians per bucket over the trend span."""
        s = self.settings
        selector = f"{self.bus.key(Stream.VITALS_TREND)}?_time=[now(-{s.trend_hours:g}h)..];bucket={s.trend_bucket_s:g}s"
        replies = self._get(selector, VitalsTrend)
        if not replies:
            return {"bucket_s": s.trend_bucket_s, "t_s": [], "hr_bpm": [], "br_bpm": [], "now_s": None}
        t = replies[0]
        return {
            "bucket_s": t.bucket_s,
            "now_s": t.header.stamp_ns / _NS,
            "span_s": s.trend_hours * 3600.0,
            "t_s": [int(v) / _NS for v in t.bucket_start_ns],
            "hr_bpm": [float(v) if n else None for v, n in zip(t.hr_bpm, t.hr_count, strict=True)],
            "br_bpm": [float(v) if n else None for v, n in zip(t.br_bpm, t.br_count, strict=True)],
        }

    def acknowledge(self, alarm_id: str) -> dict[str, Any]:
        """Acknowledge one alarm through the vitals service's queryable."""
        replies = self._get(f"{self.bus.key(Stream.VITALS_ALARM_ACK)}?id={alarm_id}", VitalsAlarm)
        if not replies:
            raise BusError(f"no vitals service answered the acknowledgement of alarm {alarm_id!r}")
        return alarm_row(replies[0])


def _handler(dashboard: Dashboard, allowed_hosts: set[str]):
    class Handler(BaseHTTPRequestHandler):
        server_version = "activevital-dashboard"

        def log_message(self, format: str, *args: Any) -> None:  # quiet: the page polls twice a second
            log.debug("%s " + format, self.address_string(), *args)

        def _send(self, status: int, body: bytes, content_type: str) -> None:
            self.send_response(status)
            self.send_header("Content-Type", content_type)
            self.send_header("Content-Length", str(len(body)))
            self.send_header("Cache-Control", "no-store")
            self.send_header("X-Content-Type-Options", "nosniff")
            self.send_header("Content-Security-Policy", "default-src 'self'")
            self.end_headers()
            self.wfile.write(body)

        def _json(self, status: int, value: Any) -> None:
            self._send(status, json.dumps(value).encode(), "application/json")

        def _host_ok(self) -> bool:
            host = (self.headers.get("Host") or "").strip().lower()
            if host in allowed_hosts:
                return True
            self._json(HTTPStatus.MISDIRECTED_REQUEST, {"error": f"host {host!r} is not served here"})
            return False

        def do_GET(self) -> None:
            if not self._host_ok():
                return
            path = urlparse(self.path).path
            if path in _STATIC:
                name, content_type = _STATIC[path]
                body = resources.files("activevital.dashboard").joinpath("static", name).read_bytes()
                self._send(HTTPStatus.OK, body, content_type)
                return
            try:
                if path == "/api/live":
                    self._json(HTTPStatus.OK, dashboard.live())
                elif path == "/api/trend":
                    self._json(HTTPStatus.OK, dashboard.trend())
                else:
                    self._json(HTTPStatus.NOT_FOUND, {"error": f"no page {path}"})
            except ActiveVitalError as exc:
                self._json(HTTPStatus.BAD_GATEWAY, {"error": str(exc)})

        def do_POST(self) -> None:
            if not self._host_ok():
                return
            if urlparse(self.path).path != "/api/ack":
                self._json(HTTPStatus.NOT_FOUND, {"error": "no such action"})
                return
            if self.headers.get(ACK_HEADER) != "1":
                self._json(HTTPStatus.FORBIDDEN, {"error": "acknowledge from the page itself"})
                return
            try:
                length = min(int(self.headers.get("Content-Length") or 0), 4096)
                alarm_id = str(json.loads(self.rfile.read(length) or b"{}").get("id", "")).strip()
            except (ValueError, AttributeError):
                self._json(HTTPStatus.BAD_REQUEST, {"error": 'expected {"id": "ALARM_ID"}'})
                return
            if not alarm_id:
                self._json(HTTPStatus.BAD_REQUEST, {"error": 'expected {"id": "ALARM_ID"}'})
                return
            try:
                self._json(HTTPStatus.OK, dashboard.acknowledge(alarm_id))
            except BusError as exc:
                text = str(exc)
                self._json(HTTPStatus.BAD_REQUEST, {"error": text.split(" failed: ", 1)[-1]})

    return Handler


def main(settings: DashboardSettings) -> int:
    """Serve the page until SIGINT/SIGTERM."""
    stop = threading.Event()
    install_stop_handlers(stop)  # no lock taken in a signal handler (see there)
    zsession = open_session(settings.bus)
    dashboard = None
    server = None
    try:
        dashboard = Dashboard(settings, zsession)
        try:
            server = ThreadingHTTPServer((settings.host, settings.port), _handler(dashboard, set()))
        except OSError as exc:
            raise ConfigError(
                f"dashboard: cannot listen on {settings.host}:{settings.port} ({exc.strerror or exc})"
            ) from None
        port = server.server_address[1]
        names = (
            {settings.host, "localhost", "127.0.0.1", "[::1]"}
            if _is_loopback(settings.host)
            else {settings.host}
        )
        allowed = {f"{name}:{port}" for name in names} | ({"localhost"} if port == 80 else set())
        server.RequestHandlerClass = _handler(dashboard, allowed)
        server.daemon_threads = True
        thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.2}, daemon=True)
        thread.start()
        url = f"http://{settings.host}:{port}/"
        print(
            f"activevital dashboard: {url} (robot {settings.bus.robot_id!r} via {settings.bus.connect})",
            flush=True,
        )
        stop.wait()
        return 0
    finally:
        if server is not None:
            server.shutdown()
            server.server_close()
        if dashboard is not None:
            dashboard.close()
        zsession.close()
