"""``activevital radar-ingest``: one radar source onto ``radar/config`` and ``radar/frames``.

Drivers: ``sim`` (the simulator; it also owns the simulated clock and publishes ``sim/truth``),
``dca1000`` (TI raw ADC over UDP), ``infineon`` (BGT60TR13C through Infineon's SDK) and ``file``
(a DCA1000 ``.bin`` or an Infineon recording folder, paced at its frame rate), and ``iq``: slow-time
I/Q of a continuous-wave, six-port or Doppler radar on ``radar/slowtime``, live from a FIFO, a character
device or standard input (interleaved float32 I, Q), or a slow-time file played at its sample rate.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings
from activevital.common.keys import Stream
from activevital.common.lockstep import PARTICIPANTS
from activevital.common.messages import Header, Message, RadarConfig, RadarFrame, SimTruth, vec3
from activevital.common.service import ServiceContext, run_service

log = logging.getLogger(__name__)


class RadarIngestSettings(BaseModel):
    """Settings of the radar ingest service."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    driver: Literal["sim", "dca1000", "infineon", "file", "iq"] = Field(
        default="sim", description="[enum] radar source"
    )
    radar_id: str = Field(default="radar0", description="[-] name of this radar")
    scenario: str = Field(default="aligned", description="[-] sim: built-in scenario name or JSON file")
    seed: int | None = Field(default=None, description="[-] sim: override the scenario's seed")
    duration_s: float | None = Field(
        default=None, gt=0, description="[s] sim: override the scenario's duration"
    )
    speed: float = Field(default=1.0, gt=0, le=1000, description="[-] sim: simulated seconds per wall second")
    truth_rate_hz: float = Field(default=10.0, gt=0, description="[Hz] sim: sim/truth rate")
    cfg: Path | None = Field(default=None, description="[-] dca1000/file: TI mmWave .cfg file")
    device: str = Field(default="xwr68xx", description="[-] dca1000/file: TI device family")
    host: str = Field(default="192.168.33.30", description="[-] dca1000: address the capture card sends to")
    data_port: int = Field(default=4098, description="[-] dca1000: UDP data port")
    config_port: int = Field(default=4096, description="[-] dca1000: UDP configuration port")
    path: Path | None = Field(
        default=None, description="[-] file: recording to stream; iq: FIFO, device, '-' (stdin) or file"
    )
    sample_rate_hz: float | None = Field(
        default=None, gt=0, le=1e6, description="[Hz] iq: slow-time sample rate"
    )
    carrier_frequency_hz: float = Field(default=60e9, gt=1e9, description="[Hz] iq: radar carrier")
    iq_format: Literal["cf32", "csv", "npy", "mat"] | None = Field(
        default=None, description="[enum] iq: cf32 (float32 I, Q pairs; live default) or a file format"
    )
    block_s: float = Field(default=0.1, gt=0, le=10, description="[s] iq: samples per radar/slowtime block")
    lockstep_step_s: float | None = Field(
        default=None,
        gt=0,
        le=1,
        description="[s] sim: lock-step in steps of this sensor time (every participant handles each "
        "step before the clock advances; speed becomes an upper bound); None: real-time pacing",
    )
    lockstep_participants: list[str] = Field(
        default_factory=lambda: list(PARTICIPANTS),
        description="[-] sim, lock-step: the services that acknowledge every step, in data-flow order",
    )


class _Pub:
    """The radar's publishers and the config it last announced."""

    def __init__(self, ctx: ServiceContext, config: RadarConfig) -> None:
        self.config = config
        self.frames = ctx.publisher(Stream.RADAR_FRAMES, RadarFrame)
        self.config_pub = ctx.publisher(Stream.RADAR_CONFIG, RadarConfig)

        def answer(_: str) -> list[Message]:
            return [self.config]

        ctx.queryable(Stream.RADAR_CONFIG, answer)
        self.config_pub.put(config)
        ctx.detail["config_id"] = config.config_id()


def main(settings: RadarIngestSettings) -> int:
    """Run the radar ingest service until SIGINT/SIGTERM."""
    drivers = {
        "sim": _run_sim,
        "dca1000": _run_dca1000,
        "infineon": _run_infineon,
        "file": _run_file,
        "iq": _run_iq,
    }
    run = drivers[settings.driver]

    def body(ctx: ServiceContext) -> None:
        ctx.detail["driver"] = settings.driver
        run(ctx, settings)

    return run_service("radar_ingest", settings.bus, body)


def _run_sim(ctx: ServiceContext, settings: RadarIngestSettings) -> None:
    from activevital.common.errors import ConfigError
    from activevital.common.messages import ArmState
    from activevital.common.simclock import make_clock, sensor_time_s, serve_clock, wall_time_ns
    from activevital.sim import imu as sim_imu
    from activevital.sim.geometry import Pose
    from activevital.sim.radar import RadarSimulator
    from activevital.sim.scenario import load_scenario
    from activevital.sim.truth import TruthStream
    from activevital.sim.world import World

    scenario = load_scenario(settings.scenario)
    updates = {
        k: v for k, v in {"seed": settings.seed, "duration_s": settings.duration_s}.items() if v is not None
    }
    if updates:
        scenario = scenario.model_copy(update=updates)
    world = World(scenario)
    radar = RadarSimulator(scenario, world)
    config = radar.config.model_copy(update={"radar_id": settings.radar_id})
    pub = _Pub(ctx, config)
    truth_pub = ctx.publisher(Stream.SIM_TRUTH, SimTruth)
    ctx.subscribe(Stream.ARM_STATE, ArmState)
    lockstep = settings.lockstep_step_s
    if lockstep is not None and "radar_ingest" not in settings.lockstep_participants:
        raise ConfigError(
            "radar-ingest --lockstep-participants must include radar_ingest (it owns the clock)"
        )
    clock = make_clock(
        scenario.name,
        scenario.model_dump_json(),
        scenario.duration_s,
        settings.speed,
        lockstep_step_s=lockstep,
    )
    serve_clock(ctx, clock)
    ctx.detail["scenario"] = scenario.name
    ctx.detail["seed"] = str(scenario.seed)
    ctx.detail["lockstep"] = "true" if lockstep else "false"

    start = scenario.arm.start_position_m
    pose = Pose(
        vec3(start),
        yaw_rad=_deg(scenario.arm.start_yaw_deg),
        pitch_rad=_deg(getattr(scenario.arm, "start_pitch_deg", 0.0)),
    )
    period = config.frame_period_s
    n_frames = int(scenario.duration_s / period)
    truths = TruthStream(scenario, world, settings.truth_rate_hz)
    config_id = config.config_id()
    imu = sim_imu.for_scenario(scenario)

    def emit(frame_index: int, t: float, pose: Pose) -> None:
        adc = radar.frame(frame_index, t, pose)
        stamp = round(t * 1e9)
        pub.frames.put(
            RadarFrame(
                header=Header(stamp_ns=stamp, frame_id="radar", seq=frame_index),
                radar_id=settings.radar_id,
                config_id=config_id,
                frame_index=frame_index,
                adc=adc,
                imu=None if imu is None else imu.sample(frame_index, t, pose),
            )
        )
        ctx.count("frames")
        for truth in truths.due(t, pose):
            truth_pub.put(truth)

    if lockstep is not None:
        _lockstep_sim(ctx, settings, clock, period, n_frames, pose, emit)
        ctx.detail["finished"] = "true"
        ctx.stop.wait()
        return
    frame_index = 0
    while not ctx.stop.is_set() and frame_index < n_frames:
        t = frame_index * period
        delay = (wall_time_ns(clock, t) - _now_ns()) / 1e9
        if delay > 0 and ctx.stop.wait(delay):
            break
        # The radar sees the arm where it last reported itself: the closed loop runs live, as on a robot.
        for _, _, message in ctx.poll(0.0):
            state: ArmState = message  # type: ignore[assignment]
            pose = Pose(vec3(state.position_m), yaw_rad=state.yaw_rad, pitch_rad=state.pitch_rad)
        emit(frame_index, t, pose)
        frame_index += 1
        ctx.detail["sensor_time_s"] = f"{sensor_time_s(clock):.2f}"
    ctx.detail["finished"] = "true"
    ctx.stop.wait()


def _lockstep_sim(ctx: ServiceContext, settings, clock, period: float, n_frames: int, pose, emit) -> None:
    """Own the lock-step clock and be its radar: announce each step once every participant handled
    the one before (repeating an announcement nobody answers), never ahead of ``speed`` x wall time;
    in each step, the frames of its sensor time, each seen from the arm pose stamped at or before it."""
    import math

    from activevital.common.lockstep import REPEAT_S, make_step
    from activevital.common.messages import ArmState, SimStep
    from activevital.common.simclock import wall_time_ns
    from activevital.sim.geometry import Pose

    participants = list(settings.lockstep_participants)
    step_ns = round(settings.lockstep_step_s * 1e9)
    n_steps = math.ceil(round(clock.duration_s * 1e9) / step_ns)
    announcer = ctx.publisher(Stream.SIM_STEP, SimStep)
    gate = ctx.lockstep
    poses: list[tuple[int, Pose]] = [(-1, pose)]
    frame_index = 0
    for k in range(n_steps):
        if k > 0 and not _until_acked(ctx, announcer, make_step(k - 1, step_ns, participants), participants):
            return
        delay = (wall_time_ns(clock, k * step_ns / 1e9) - _now_ns()) / 1e9
        if delay > 0 and ctx.stop.wait(delay):
            return
        step = make_step(k, step_ns, participants)
        announcer.put(step)
        released = gate.next_step(REPEAT_S)
        while released is None:
            if ctx.stop.is_set():
                return
            announcer.put(step)  # a participant subscribed late (or missed it): say it again
            released = gate.next_step(REPEAT_S)
        for _, _, message in released.messages:
            state: ArmState = message  # type: ignore[assignment]
            poses.append(
                (
                    state.header.stamp_ns,
                    Pose(vec3(state.position_m), yaw_rad=state.yaw_rad, pitch_rad=state.pitch_rad),
                )
            )
        while frame_index < n_frames and round(frame_index * period * 1e9) <= released.end_ns:
            stamp = round(frame_index * period * 1e9)
            seen = [p for s, p in poses if s <= stamp][-1]
            emit(frame_index, frame_index * period, seen)
            frame_index += 1
        del poses[: max(0, len(poses) - 64)]
        gate.ack_handled()  # our frames of this step are out: the radar's part of the step is done
        ctx.detail["sensor_time_s"] = f"{released.end_ns / 1e9:.2f}"
        ctx.detail["lockstep_step"] = str(k)
    _until_acked(ctx, announcer, make_step(n_steps - 1, step_ns, participants), participants)


def _until_acked(ctx: ServiceContext, announcer, step, participants: list[str]) -> bool:
    """Wait until every participant acknowledged ``step``, repeating it meanwhile; False on stop."""
    from activevital.common.lockstep import REPEAT_S

    while not ctx.lockstep.wait_acked(step.index, participants, REPEAT_S):
        if ctx.stop.is_set():
            return False
        announcer.put(step)
    return True


def _deg(value: float) -> float:
    import math

    return math.radians(value)


def _now_ns() -> int:
    import time

    return time.time_ns()


def _stream_frames(
    ctx: ServiceContext, config: RadarConfig, frames, paced: bool, counters: dict[str, int] | None = None
) -> None:
    """Publish ``config`` then every frame (paced by the frames' stamps for files); driver counters
    are copied into the service's status as they change."""
    import time

    pub = _Pub(ctx, config)
    t_wall0 = time.monotonic()
    t_stamp0: int | None = None
    for frame in frames:
        if ctx.stop.is_set():
            return
        if paced:
            t_stamp0 = frame.header.stamp_ns if t_stamp0 is None else t_stamp0
            due = t_wall0 + (frame.header.stamp_ns - t_stamp0) / 1e9
            delay = due - time.monotonic()
            if delay > 0 and ctx.stop.wait(delay):
                return
        pub.frames.put(frame)
        ctx.count("frames")
        if frame.flags:
            ctx.count("flagged_frames")
        for name, value in (counters or {}).items():
            ctx.counters[f"driver_{name}"] = value


def _run_dca1000(ctx: ServiceContext, settings: RadarIngestSettings) -> None:
    from activevital.common.errors import ConfigError
    from activevital.services.radar_ingest.drivers.dca1000 import Dca1000Receiver
    from activevital.services.radar_ingest.drivers.ti_cfg import read_ti_cfg

    if settings.cfg is None:
        raise ConfigError(
            "radar-ingest --driver dca1000 needs --cfg FILE (the TI mmWave .cfg the radar runs)"
        )
    cfg = read_ti_cfg(settings.cfg)
    with Dca1000Receiver(
        cfg,
        settings.device,
        host=settings.host,
        data_port=settings.data_port,
        config_port=settings.config_port,
        radar_id=settings.radar_id,
    ) as receiver:
        _stream_frames(
            ctx, receiver.config, receiver.frames(stop=ctx.stop), paced=False, counters=receiver.counters
        )


def _run_infineon(ctx: ServiceContext, settings: RadarIngestSettings) -> None:
    from activevital.services.radar_ingest.drivers.infineon import InfineonLive

    with InfineonLive(radar_id=settings.radar_id) as radar:
        _stream_frames(ctx, radar.config, radar.frames(stop=ctx.stop), paced=False)


def _run_file(ctx: ServiceContext, settings: RadarIngestSettings) -> None:
    from activevital.common.errors import ConfigError
    from activevital.services.radar_ingest.drivers.importers import import_source

    if settings.path is None:
        raise ConfigError("radar-ingest --driver file needs --path (a DCA1000 .bin or an Infineon folder)")
    kind: Literal["dca1000", "infineon"] = "dca1000" if settings.path.suffix == ".bin" else "infineon"
    config, frames = import_source(
        kind, settings.path, cfg_path=settings.cfg, device=settings.device, radar_id=settings.radar_id
    )
    _stream_frames(ctx, config, frames, paced=True)
    ctx.stop.wait()


def _run_iq(ctx: ServiceContext, settings: RadarIngestSettings) -> None:
    """Slow-time I/Q blocks: live as they arrive (FIFO, device, stdin), or a file paced at its rate."""
    import time

    import numpy as np

    from activevital.common.errors import ConfigError
    from activevital.common.messages import SlowTimeIQ
    from activevital.services.radar_ingest.drivers import slowtime

    if settings.path is None:
        raise ConfigError("radar-ingest --driver iq needs --path (a FIFO, a device, '-' or a slow-time file)")
    fs = settings.sample_rate_hz
    if fs is None:
        raise ConfigError(
            f"{settings.path}: radar-ingest --driver iq needs --fs HZ (the slow-time sample rate)"
        )
    publisher = ctx.publisher(Stream.RADAR_SLOWTIME, SlowTimeIQ)
    size = max(1, round(settings.block_s * fs))
    live = slowtime.is_live_source(settings.path)
    ctx.detail["source"] = "live" if live else "file"

    def publish(first: int, iq: np.ndarray, model: str) -> None:
        publisher.put(
            SlowTimeIQ(
                header=Header(stamp_ns=round(first * 1e9 / fs), frame_id="radar", seq=first // size),
                radar_id=settings.radar_id,
                model=model,
                carrier_frequency_hz=settings.carrier_frequency_hz,
                sample_rate_hz=fs,
                first_index=first,
                iq=iq,
            )
        )
        ctx.count("blocks")
        ctx.count("samples", iq.size)

    if live:
        if settings.iq_format not in (None, slowtime.LIVE_FORMAT):
            raise ConfigError(f"{settings.path}: a live I/Q stream is cf32 (float32 I, Q pairs)")
        for first, iq in slowtime.stream_cf32(settings.path, size, ctx.stop):
            publish(first, iq, "live cf32 stream")
    else:
        if settings.iq_format == slowtime.LIVE_FORMAT or (
            settings.iq_format is None and settings.path.suffix in (".cf32", ".bin", ".iq")
        ):
            samples = slowtime.read_cf32(settings.path)
        else:
            samples = slowtime.read_slowtime(
                settings.path,
                fmt=settings.iq_format,
                sample_rate_hz=fs,
                carrier_frequency_hz=settings.carrier_frequency_hz,
            ).iq
        wall0 = time.monotonic()
        for first in range(0, samples.size, size):
            delay = wall0 + first / fs - time.monotonic()
            if delay > 0 and ctx.stop.wait(delay):
                return
            publish(first, samples[first : first + size].astype(np.complex64), f"{settings.path.name}")
    ctx.detail["finished"] = "true"
    ctx.stop.wait()
