"""``activevital arm --driver ros2``: the robot's own arm stack, reached through a ROS 2 <-> Zenoh bridge.

Wires :class:`~activevital.services.controller.arms.ros2_bridge.Ros2BridgeArm` to the bus: ``arm/command``
and ``arm/estop`` in; the target pose out as a CDR ``geometry_msgs/PoseStamped`` on
``ros2/arm/target_pose``; the arm stack's measured ``PoseStamped`` (and optional ``TwistStamped``) in on
``ros2/arm/pose`` / ``ros2/arm/twist``, republished as ``arm/state``. ``deploy/ros2.md`` maps these keys
to ROS 2 topics for ``zenoh-bridge-ros2dds`` and ``rmw_zenoh``.
"""

from __future__ import annotations

from collections import deque

from pydantic import BaseModel, ConfigDict, Field

from activevital.common.bus import BusSettings, Publisher
from activevital.common.errors import DecodeError
from activevital.common.keys import Stream
from activevital.common.messages import ArmCommand, ArmState, EStop
from activevital.common.service import ServiceContext, run_service
from activevital.services.controller.arms.ros2_bridge import (
    ARM_POSE_STREAM,
    ARM_TWIST_STREAM,
    TARGET_POSE_STREAM,
    Ros2BridgeArm,
)


class Ros2ArmSettings(BaseModel):
    """Settings of the ROS 2 bridge arm driver."""

    model_config = ConfigDict(extra="forbid")

    bus: BusSettings = Field(default_factory=BusSettings)
    driver: str = Field(default="ros2", description="[enum] ros2")
    frame_id: str = Field(default="base", description="[-] frame of the published target pose")
    max_command_age_s: float = Field(
        default=0.25, gt=0, description="[s] commands older than this are refused"
    )


def main(settings: Ros2ArmSettings) -> int:
    """Run the ROS 2 bridge arm driver until SIGINT/SIGTERM."""

    def body(ctx: ServiceContext) -> None:
        target = ctx.session.declare_publisher(ctx.bus.key(TARGET_POSE_STREAM))
        ctx.track(target)
        arm = Ros2BridgeArm(
            target.put, command_max_age_s=settings.max_command_age_s, frame_id=settings.frame_id
        )
        states: Publisher = ctx.publisher(Stream.ARM_STATE, ArmState)
        ctx.subscribe(Stream.ARM_COMMAND, ArmCommand)
        ctx.subscribe(Stream.ARM_ESTOP, EStop)
        raw: deque[tuple[str, bytes]] = deque()

        def on_raw(sample) -> None:
            raw.append((str(sample.key_expr), sample.payload.to_bytes()))

        for stream in (ARM_POSE_STREAM, ARM_TWIST_STREAM):
            ctx.track(ctx.session.declare_subscriber(ctx.bus.key(stream), on_raw))
        pose_key = ctx.bus.key(ARM_POSE_STREAM)
        ctx.detail["target_key"] = ctx.bus.key(TARGET_POSE_STREAM)
        while not ctx.stop.is_set():
            for tag, _, message in ctx.poll(0.02):
                if tag == Stream.ARM_ESTOP.value:
                    arm.on_estop(message)  # type: ignore[arg-type]
                elif arm.on_command(message):  # type: ignore[arg-type]
                    ctx.count("commands")
            while raw:
                sample_key, payload = raw.popleft()
                try:
                    if sample_key == pose_key:
                        states.put(arm.on_pose_payload(payload))
                    else:
                        arm.on_twist_payload(payload)
                except DecodeError as exc:
                    ctx.rejects.reject(sample_key, exc)
            ctx.counters["rejected_commands"] = arm.rejected_commands

    return run_service("arm", settings.bus, body)
