"""The ROS 2 bridge arm driver as a real process, against a fake arm stack that speaks CDR on the bus."""

from __future__ import annotations

import math
from pathlib import Path

from activevital.common import messages as m
from activevital.common.bus import BusSettings, Publisher, session, subscribe
from activevital.services.controller.arms.ros2_bridge import (
    ARM_POSE_STREAM,
    TARGET_POSE_STREAM,
    PoseStamped,
    pose_stamped_from_cdr,
    pose_stamped_to_cdr,
    quaternion_from_yaw_pitch,
    yaw_pitch_from_quaternion,
)

from .conftest import cli_env, start_cli, stop_process, wait_for


def test_commands_become_cdr_target_poses_and_cdr_poses_become_arm_state(
    router_endpoint: str, tmp_path: Path
) -> None:
    robot = "ros2arm"
    bus = BusSettings(robot_id=robot, connect=[router_endpoint])
    proc = start_cli(["arm", "--driver", "ros2"], cli_env(router_endpoint, robot), tmp_path / "arm.log")
    targets: list[PoseStamped] = []
    states: list[m.ArmState] = []
    try:
        with session(bus) as s:
            target_sub = s.declare_subscriber(
                bus.key(TARGET_POSE_STREAM),
                lambda sample: targets.append(pose_stamped_from_cdr(sample.payload.to_bytes())),
            )
            state_sub = subscribe(s, bus.key("arm/state"), m.ArmState, lambda k, msg: states.append(msg))
            commands = Publisher(s, bus.key("arm/command"), m.ArmCommand)
            pose_pub = s.declare_publisher(bus.key(ARM_POSE_STREAM))
            stamp = [1_000_000_000]

            def arm_stack_reports() -> bool:
                stamp[0] += 20_000_000
                pose = PoseStamped(stamp[0], "base", (0.1, 0.2, 0.9), quaternion_from_yaw_pitch(0.3, 0.0))
                pose_pub.put(pose_stamped_to_cdr(pose))
                return bool(states)

            wait_for(arm_stack_reports, 60.0, "arm/state from the CDR pose", interval_s=0.1)
            assert states[-1].position_m == (0.1, 0.2, 0.9) and math.isclose(
                states[-1].yaw_rad, 0.3, abs_tol=1e-9
            )

            def command_reaches_the_arm_stack() -> bool:
                arm_stack_reports()
                commands.put(
                    m.ArmCommand(
                        header=m.Header(stamp_ns=stamp[0], seq=stamp[0] // 1000),
                        position_m=(0.3, -0.1, 1.0),
                        yaw_rad=-0.2,
                    )
                )
                return bool(targets)

            wait_for(command_reaches_the_arm_stack, 20.0, "a CDR target pose", interval_s=0.1)
            target = targets[-1]
            assert target.position_m == (0.3, -0.1, 1.0)
            yaw, pitch = yaw_pitch_from_quaternion(target.orientation_xyzw)
            assert math.isclose(yaw, -0.2, abs_tol=1e-9) and math.isclose(pitch, 0.0, abs_tol=1e-9)
            stale = len(targets)
            commands.put(m.ArmCommand(header=m.Header(stamp_ns=1, seq=10**12), position_m=(9.0, 9.0, 9.0)))
            s.put(bus.key(ARM_POSE_STREAM), b"\x00\x01 not cdr")
            arm_stack_reports()
            # The driver reports its refusals with the next arm state, so keep the arm stack reporting.
            wait_for(
                lambda: arm_stack_reports() and states[-1].rejected_commands >= 1,
                20.0,
                "the stale command refused",
            )
            assert all(t.position_m != (9.0, 9.0, 9.0) for t in targets[stale:])
            target_sub.undeclare()
            state_sub.undeclare()
        assert stop_process(proc) < 2.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0
