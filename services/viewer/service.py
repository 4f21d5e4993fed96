"""``activevital view``: the robot live in Foxglove, over Foxglove's WebSocket protocol.

Subscribes to the robot's streams (:data:`~activevital.services.viewer.mapping.STREAMS`), turns them
into Foxglove's schemas (:class:`~activevital.services.viewer.mapping.FoxgloveMapper`) and serves them
with the Foxglove SDK's WebSocket server; open ``ws://HOST:PORT`` in Foxglove ("Open connection",
Foxglove WebSocket) and load ``deploy/foxglove/activevital-layout.json``.

On a dashboard laptop it joins the robot as the ``viewer`` identity, read only: ``--zenoh-config
deploy/zenoh/viewer.json5`` with ``viewer.pem`` (mutual TLS to the robot's router). ``--tls-cert`` and
``--tls-key`` make the WebSocket itself ``wss://``. Images are the newest only (a slow viewer skips
frames, counted as ``images_skipped``); the Zenoh callbacks never block on the viewer.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings
from activevital.common.errors import ConfigError
from activevital.common.keys import Stream
from activevital.common.service import ServiceContext, run_service
from activevital.services.viewer.channels import FoxgloveChannels
from activevital.services.viewer.mapping import (
    DEFAULT_CAMERA_OFFSET_M,
    DEPTH,
    STREAMS,
    TOPICS,
    FoxgloveMapper,
)

_LATEST_ONLY = (Stream.CAMERA_COLOR.value, Stream.CAMERA_DEPTH.value)


class ViewerSettings(BaseModel):
    """Settings of the live Foxglove view."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    host: str = Field(default="127.0.0.1", description="[-] address the WebSocket server listens on")
    port: int = Field(default=8765, ge=0, le=65535, description="[-] WebSocket port (0: any free port)")
    tls_cert: Path | None = Field(
        default=None, description="[-] PEM certificate: serve wss:// instead of ws://"
    )
    tls_key: Path | None = Field(default=None, description="[-] PEM PKCS#8 private key of tls_cert")
    depth: bool = Field(default=True, description="[-] serve the depth image (about 0.6 MB per frame, raw)")
    camera_offset_m: tuple[float, float, float] = Field(
        default=DEFAULT_CAMERA_OFFSET_M,
        description="[m] camera centre relative to the radar, mount frame (a simulated run's overrides it)",
    )
    range_profile_every: int = Field(default=2, ge=1, description="[-] one range profile per N radar frames")


def _tls(settings: ViewerSettings) -> tuple[bytes | None, bytes | None]:
    if (settings.tls_cert is None) != (settings.tls_key is None):
        raise ConfigError("--tls-cert and --tls-key go together")
    if settings.tls_cert is None or settings.tls_key is None:
        return None, None
    out = []
    for path in (settings.tls_cert, settings.tls_key):
        try:
            out.append(Path(path).read_bytes())
        except OSError as exc:
            raise ConfigError(f"{path}: cannot read ({exc.strerror})") from None
    return out[0], out[1]


def served_topics(depth: bool) -> list[str]:
    """Every topic the live view advertises (all of the mapper's; depth only when served)."""
    return [topic for topic in TOPICS if depth or topic != DEPTH]


def main(settings: ViewerSettings) -> int:
    """Serve the live view until SIGINT/SIGTERM."""
    cert, key = _tls(settings)

    def body(ctx: ServiceContext) -> None:
        import foxglove

        context = foxglove.Context()
        # Every channel exists before the server listens, so each client gets them all in its first
        # advertisement. A channel created while a client connects can be refused to that client's
        # subscription ("subscribe to unknown channel", foxglove-sdk 0.30.3, now and then) and then never
        # delivers to it; its topic stays empty in Foxglove until the user reconnects.
        channels = FoxgloveChannels(context)
        channels.open(served_topics(settings.depth))
        try:
            server = foxglove.start_server(
                name=f"ActiveVital {settings.bus.robot_id}",
                host=settings.host,
                port=settings.port,
                context=context,
                tls_cert=cert,
                tls_key=key,
            )
        except Exception as exc:  # the SDK's own error type: a taken port, a bad certificate
            channels.close()
            raise ConfigError(
                f"cannot serve the Foxglove view on {settings.host}:{settings.port}: {exc}"
            ) from None
        mapper = FoxgloveMapper(settings.camera_offset_m, settings.range_profile_every)
        scheme = "wss" if cert else "ws"
        ctx.detail["url"] = f"{scheme}://{settings.host}:{server.port}"
        try:
            for stream, cls in STREAMS.items():
                if stream == Stream.CAMERA_DEPTH.value and not settings.depth:
                    continue
                ctx.subscribe(stream, cls)
            ctx.detail["ready"] = "true"
            while not ctx.stop.is_set():
                batch = ctx.poll(0.05)
                newest = {tag: i for i, (tag, _, _) in enumerate(batch) if tag in _LATEST_ONLY}
                for i, (tag, _, message) in enumerate(batch):
                    if tag in _LATEST_ONLY and newest[tag] != i:
                        ctx.count("images_skipped")
                        continue
                    try:
                        converted = mapper.convert(tag, message)
                    except Exception as exc:  # a valid message the view cannot draw (a depth payload
                        # that does not decode, keypoints of another shape): counted, the view goes on
                        ctx.rejects.reject(tag, exc)
                        continue
                    for topic, out in converted:
                        channels.log(topic, out)
                    ctx.count("received")
                ctx.counters["logged"] = sum(channels.logged.values())
        finally:
            channels.close()
            server.stop()

    return run_service("viewer", settings.bus, body)
