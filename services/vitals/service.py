"""``activevital vitals``: radar frames in, breathing and heart-rate estimates out, every hop.

Wires :class:`~activevital.services.vitals.pipeline.VitalsPipeline` to the bus: ``radar/config`` and
``radar/frames`` in (plus ``vision/chest`` as the range prior and ``controller/status`` for arm motion),
``vitals/estimate`` and ``vitals/waveform`` out, and the ``vitals/latest`` and ``vitals/history``
queryables (``vitals/history?seconds=S`` answers the estimates of the last S seconds of sensor time).
"""

from __future__ import annotations

import time
from collections import deque

from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings, get
from activevital.common.errors import ActiveVitalError, ConfigError
from activevital.common.keys import Stream
from activevital.common.messages import (
    ChestAnchor,
    ControllerStatus,
    Message,
    RadarConfig,
    RadarFrame,
    VitalsEstimate,
    VitalsWaveform,
)
from activevital.common.service import ServiceContext, run_service
from activevital.services.vitals.pipeline import VitalsPipeline, VitalsSettings


class VitalsServiceSettings(BaseModel):
    """Settings of the vitals service."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    pipeline: VitalsSettings = Field(default_factory=VitalsSettings)
    history_s: float = Field(
        default=3600.0, gt=0, description="[s] sensor time of estimates kept for vitals/history"
    )
    radar_key: str | None = Field(
        default=None,
        description="[-] key expression of the radar frames (default: this robot's radar/frames)",
    )


def parse_history_seconds(parameters: str) -> float | None:
    """The ``seconds=S`` of a ``vitals/history`` query (None: everything kept)."""
    for part in parameters.split(";"):
        name, _, value = part.partition("=")
        if name.strip() == "seconds":
            try:
                seconds = float(value)
            except ValueError:
                raise ConfigError(f"vitals/history: seconds={value!r} is not a number") from None
            if not seconds > 0:
                raise ConfigError("vitals/history: seconds must be positive")
            return seconds
    return None


def main(settings: VitalsServiceSettings) -> int:
    """Run the vitals service until SIGINT/SIGTERM."""

    def body(ctx: ServiceContext) -> None:
        pipeline = VitalsPipeline(settings.pipeline)
        estimates = ctx.publisher(Stream.VITALS_ESTIMATE, VitalsEstimate)
        waveforms = ctx.publisher(Stream.VITALS_WAVEFORM, VitalsWaveform)
        history: deque[VitalsEstimate] = deque()

        def latest(_: str) -> list[Message]:
            return [history[-1]] if history else []

        def recent(parameters: str) -> list[Message]:
            seconds = parse_history_seconds(parameters)
            if not history or seconds is None:
                return list(history)
            cutoff = history[-1].header.stamp_ns - int(seconds * 1e9)
            return [e for e in history if e.header.stamp_ns >= cutoff]

        ctx.queryable(Stream.VITALS_LATEST, latest)
        ctx.queryable(Stream.VITALS_HISTORY, recent)
        ctx.subscribe(Stream.RADAR_CONFIG, RadarConfig)
        ctx.subscribe(Stream.RADAR_FRAMES, RadarFrame, key_expr=settings.radar_key)
        ctx.subscribe(Stream.VISION_CHEST, ChestAnchor)
        ctx.subscribe(Stream.CONTROLLER_STATUS, ControllerStatus)
        ctx.detail["algorithm"] = settings.pipeline.algorithm
        configured = _ask_config(ctx, pipeline)
        latencies: deque[float] = deque(maxlen=1000)

        while not ctx.stop.is_set():
            for tag, _, message in ctx.poll(0.1):
                if tag == Stream.RADAR_FRAMES.value:
                    if not configured:
                        ctx.count("frames_before_config")
                        continue
                    received = time.perf_counter()
                    try:
                        results = pipeline.push_frame(message)  # type: ignore[arg-type]
                    except ActiveVitalError as exc:
                        ctx.rejects.reject(ctx.bus.key(Stream.RADAR_FRAMES), exc)
                        continue
                    for estimate, waveform in results:
                        estimates.put(estimate)
                        waveforms.put(waveform)
                        latencies.append(time.perf_counter() - received)
                        history.append(estimate)
                        ctx.count("estimates")
                    while (
                        history
                        and history[-1].header.stamp_ns - history[0].header.stamp_ns
                        > settings.history_s * 1e9
                    ):
                        history.popleft()
                elif tag == Stream.RADAR_CONFIG.value:
                    pipeline.set_config(message)  # type: ignore[arg-type]
                    configured = True
                    ctx.detail["config_id"] = message.config_id()  # type: ignore[attr-defined]
                elif tag == Stream.VISION_CHEST.value:
                    pipeline.push_anchor(message)  # type: ignore[arg-type]
                elif tag == Stream.CONTROLLER_STATUS.value:
                    pipeline.push_controller_status(message)  # type: ignore[arg-type]
            for name, value in pipeline.counters.items():
                ctx.counters[f"pipeline_{name}"] = value
            if latencies:
                ordered = sorted(latencies)
                ctx.detail["latency_p99_ms"] = f"{1e3 * ordered[int(0.99 * (len(ordered) - 1))]:.2f}"

    return run_service("vitals", settings.bus, body)


def _ask_config(ctx: ServiceContext, pipeline: VitalsPipeline) -> bool:
    """Ask the radar for its configuration in case its announcement went out before we subscribed."""
    try:
        configs = get(ctx.session, ctx.bus.key(Stream.RADAR_CONFIG), RadarConfig, timeout_s=1.0)
    except ActiveVitalError:
        return False
    if not configs:
        return False
    pipeline.set_config(configs[0])
    ctx.detail["config_id"] = configs[0].config_id()
    return True
