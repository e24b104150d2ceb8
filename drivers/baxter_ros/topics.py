"""Baxter's ROS interface as this stack uses it: topic names, rates and the robot's own rules.

One place for both sides: the bridge's hardware (``lfp_baxter.drivers.baxter_ros.hardware``) and the
stand-in that plays the robot on a real ROS master (``lfp_baxter.drivers.baxter_ros.stand_in.node``). The
names are the Baxter SDK's (baxter_interface); the camera is an external overhead camera's driver.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["BaxterTopics", "COMMAND_TIMEOUT_S", "JOINT_STATE_RATE_HZ", "SimTopics"]

#: Baxter holds its position when no joint command has come for this long (its dead-man).
COMMAND_TIMEOUT_S = 0.2
#: How often the robot publishes ``/robot/joint_states``.
JOINT_STATE_RATE_HZ = 100.0


@dataclass(frozen=True)
class BaxterTopics:
    """The robot's topics for one limb (``right``: the one the grid's layout serves)."""

    limb: str = "right"
    camera: str = "/overhead_camera/image_raw"  # sensor_msgs/Image of the external camera's driver

    joint_states: str = "/robot/joint_states"  # sensor_msgs/JointState
    robot_state: str = "/robot/state"  # baxter_core_msgs/AssemblyState
    set_super_enable: str = "/robot/set_super_enable"  # std_msgs/Bool (the operator's)
    set_super_reset: str = "/robot/set_super_reset"  # std_msgs/Empty (the operator's, after an e-stop)

    @property
    def joint_command(self) -> str:  # baxter_core_msgs/JointCommand
        return f"/robot/limb/{self.limb}/joint_command"

    @property
    def trajectory_action(self) -> str:  # control_msgs/FollowJointTrajectoryAction
        return f"/robot/limb/{self.limb}/follow_joint_trajectory"

    @property
    def gripper_command(self) -> str:  # baxter_core_msgs/EndEffectorCommand
        return f"/robot/end_effector/{self.limb}_gripper/command"

    @property
    def gripper_state(self) -> str:  # baxter_core_msgs/EndEffectorState
        return f"/robot/end_effector/{self.limb}_gripper/state"


@dataclass(frozen=True)
class SimTopics:
    """What only the stand-in has (a real Baxter has none of these): the simulation's puck reset
    and empty table, and faults on demand for the tests. Requests are std_msgs/String JSON with an
    ``id``; every request gets one reply on ``reply`` with that id (``ok``, ``error``)."""

    prefix: str = "/baxter_stand_in"

    @property
    def request(self) -> str:  # std_msgs/String JSON {"id", "op": reset_puck | empty_scene | inject, ...}
        return f"{self.prefix}/request"

    @property
    def reply(self) -> str:  # std_msgs/String JSON {"id", "ok", "error"}
        return f"{self.prefix}/reply"

    @property
    def images(self) -> str:  # sensor_msgs/Image: empty_scene's two images, frame_id "<id>/grid" | "<id>/background"
        return f"{self.prefix}/images"
