"""Baxter's names that its own code (the ROS backend, the collision model's build) speaks: its two
arms. Everything else of Baxter is data, ``robots/baxter/robot.toml``, read like every robot's
(``lfp_baxter.robots.description``, ``lfp_baxter.robots.robot_model``)."""

from __future__ import annotations

from lfp_baxter.robots.description import RobotDescription, load_robot

__all__ = ["GRIPPER_FRAMES", "LEFT_ARM_JOINTS", "RIGHT_ARM_JOINTS", "baxter"]

RIGHT_ARM_JOINTS: tuple[str, ...] = tuple(
    f"right_{name}" for name in ("s0", "s1", "e0", "e1", "w0", "w1", "w2")
)
LEFT_ARM_JOINTS: tuple[str, ...] = tuple(name.replace("right_", "left_") for name in RIGHT_ARM_JOINTS)
GRIPPER_FRAMES = ("right_gripper", "left_gripper")


def baxter() -> RobotDescription:
    """Baxter's description (robots/baxter/robot.toml): its arm is ``RIGHT_ARM_JOINTS``."""
    robot = load_robot("baxter")
    if robot.arm_joints != RIGHT_ARM_JOINTS:
        raise ValueError(f"{robot.robot_file}: Baxter's arm must be {RIGHT_ARM_JOINTS}, got {robot.arm_joints}")
    return robot
