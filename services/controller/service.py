"""``activevital controller``: chest anchors in, arm commands and alignment status out.

Wires :class:`~activevital.services.controller.core.Controller` to the bus. A control step runs for
every chest anchor (at the anchor's stamp) and, between anchors, at ``tick_hz`` of arm-state sensor
time, so that a stale anchor stops the arm even when vision has gone quiet.
"""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings
from activevital.common.keys import Stream
from activevital.common.messages import ArmCommand, ArmState, CameraInfo, ChestAnchor, ControllerStatus
from activevital.common.service import ServiceContext, run_service
from activevital.services.controller.core import Controller, ControllerSettings


class ControllerServiceSettings(BaseModel):
    """Settings of the controller service."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    control: ControllerSettings = Field(default_factory=ControllerSettings)
    tick_hz: float = Field(
        default=10.0, gt=0, description="[Hz] steps between anchors, in arm-state sensor time"
    )


def main(settings: ControllerServiceSettings) -> int:
    """Run the controller until SIGINT/SIGTERM."""

    def body(ctx: ServiceContext) -> None:
        controller = Controller(settings.control)
        commands = ctx.publisher(Stream.ARM_COMMAND, ArmCommand)
        statuses = ctx.publisher(Stream.CONTROLLER_STATUS, ControllerStatus)
        ctx.subscribe(Stream.CAMERA_INFO, CameraInfo)
        ctx.subscribe(Stream.VISION_CHEST, ChestAnchor)
        ctx.subscribe(Stream.ARM_STATE, ArmState)
        ctx.detail["paradigm"] = settings.control.paradigm
        tick_ns = int(1e9 / settings.tick_hz)
        last_step_ns = -tick_ns
        seq = 0

        def step(now_ns: int) -> None:
            nonlocal last_step_ns, seq
            command, status = controller.step(now_ns)
            if command is not None:
                commands.put(
                    command.model_copy(update={"header": command.header.model_copy(update={"seq": seq})})
                )
                ctx.count("commands")
            statuses.put(status.model_copy(update={"header": status.header.model_copy(update={"seq": seq})}))
            seq += 1
            last_step_ns = now_ns
            ctx.detail["state"] = status.state.value

        while not ctx.stop.is_set():
            for tag, _, message in ctx.poll(0.05):
                if tag == Stream.VISION_CHEST.value:
                    controller.on_anchor(message)  # type: ignore[arg-type]
                    step(message.header.stamp_ns)
                elif tag == Stream.ARM_STATE.value:
                    controller.on_arm_state(message)  # type: ignore[arg-type]
                    if message.header.stamp_ns - last_step_ns >= tick_ns:
                        step(message.header.stamp_ns)
                elif tag == Stream.CAMERA_INFO.value:
                    controller.set_camera_info(message)  # type: ignore[arg-type]

    return run_service("controller", settings.bus, body)
