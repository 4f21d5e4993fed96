"""``activevital replay``: publish a recording's samples on the same keys, with the same payloads.

Samples keep their recorded stamps (the payload is untouched); the wall-clock spacing between them is
the recorded spacing (``log_time``) divided by ``rate``. ``--robot-id`` remaps the robot chunk of every
key so that a recording can be replayed beside a live robot.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from activevital.common.bus import BusSettings
from activevital.common.errors import ConfigError
from activevital.common.keys import ROOT
from activevital.common.recording import MESSAGE_ENCODING, check_schemas, read_recording, summary
from activevital.common.service import ServiceContext, run_service


class ReplaySettings(BaseModel):
    """Settings of replay."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    input: Path = Field(description="[-] MCAP recording")
    rate: float = Field(default=1.0, gt=0, le=1000, description="[-] speed factor (2 = twice as fast)")
    loop: bool = Field(default=False, description="[-] start again at the end")
    keys: str | None = Field(default=None, description="[-] key expression of the keys to replay")
    start_s: float = Field(
        default=0.0,
        ge=0,
        description="[s] offset into the recording to start at, as recorded (log time, which replay paces "
        "by; `activevital info` shows it beside sensor time)",
    )
    end_s: float | None = Field(
        default=None, gt=0, description="[s] offset into the recording to stop at, as recorded (log time)"
    )
    remap_robot_id: bool = Field(
        default=True, description="[-] publish under bus.robot_id instead of the recorded robot"
    )

    @field_validator("keys")
    @classmethod
    def _keys(cls, value: str | None) -> str | None:
        from activevital.common.keyexpr import check_key_expr

        return None if value is None else check_key_expr(value)


def check_range(settings: ReplaySettings) -> None:
    """Refuse an ``end_s`` at or before ``start_s`` (ConfigError), before the recording is read."""
    if settings.end_s is not None and settings.end_s <= settings.start_s:
        what = "reversed" if settings.end_s < settings.start_s else "empty"
        raise ConfigError(
            f"replay: the range is {what}: --end {settings.end_s:g} s must come after --start "
            f"{settings.start_s:g} s"
        )


def nothing_to_replay(settings: ReplaySettings, info: dict[str, Any]) -> str | None:
    """Why ``settings`` select no message of the recording ``info`` (:func:`summary`), or None.

    A ``keys`` filter that matches none of its keys, or a ``start_s`` past its end.
    """
    from activevital.common.keyexpr import key_matcher

    playable = sorted(
        topic
        for topic, channel in info["channels"].items()
        if channel["encoding"] == MESSAGE_ENCODING and channel["messages"]
    )
    if settings.keys is not None:
        wanted = key_matcher(settings.keys)
        if not any(wanted(topic) for topic in playable):
            known = ", ".join(playable) or "none"
            return f"--keys {settings.keys} matches none of the keys of {settings.input}: {known}"
    span_s = (info["end_ns"] - info["start_ns"]) / 1e9
    if playable and settings.start_s > span_s:
        return (
            f"--start {settings.start_s:g} s is past the end of {settings.input}, which spans {span_s:.3f} s"
        )
    return None


def main(settings: ReplaySettings) -> int:
    """Replay until the end (or forever with ``loop``), or SIGINT/SIGTERM.

    A selection that holds no message (``keys`` matching no key, ``start_s`` past the end) is said on
    stderr, and the replay ends at once with 0: there is nothing to publish.
    """
    check_range(settings)
    info = summary(settings.input)
    check_schemas(settings.input, info["channels"])
    reason = nothing_to_replay(settings, info)
    if reason is not None:
        print(f"activevital: warning: replay: nothing to publish: {reason}", file=sys.stderr)
        return 0

    def body(ctx: ServiceContext) -> None:
        import zenoh

        t0 = info["start_ns"]
        start_ns = t0 + int(settings.start_s * 1e9)
        end_ns = t0 + int(settings.end_s * 1e9) if settings.end_s is not None else None
        publishers: dict[str, object] = {}
        ctx.detail["input"] = str(settings.input)
        while not ctx.stop.is_set():
            wall0: float | None = None
            log0 = 0
            for recorded in read_recording(settings.input, settings.keys, start_ns, end_ns):
                if ctx.stop.is_set():
                    return
                if wall0 is None:
                    wall0, log0 = time.monotonic(), recorded.log_time_ns
                due = wall0 + (recorded.log_time_ns - log0) / 1e9 / settings.rate
                delay = due - time.monotonic()
                if delay > 0 and ctx.stop.wait(delay):
                    return
                out_key = (
                    _remap(recorded.key, settings.bus.robot_id) if settings.remap_robot_id else recorded.key
                )
                pub = publishers.get(out_key)
                if pub is None:
                    pub = ctx.session.declare_publisher(
                        out_key,
                        congestion_control=zenoh.CongestionControl.BLOCK,
                        reliability=zenoh.Reliability.RELIABLE,
                    )
                    publishers[out_key] = pub
                    ctx.track(pub)
                pub.put(recorded.payload)  # type: ignore[attr-defined]
                ctx.count("published")
            if not settings.loop:
                return

    return run_service("replay", settings.bus, body)


def _remap(full_key: str, robot_id: str) -> str:
    parts = full_key.split("/", 2)
    if len(parts) == 3 and parts[0] == ROOT:
        return f"{ROOT}/{robot_id}/{parts[2]}"
    return full_key
