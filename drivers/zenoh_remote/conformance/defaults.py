"""The robot the kit assumes unless told otherwise: Baxter's right arm limits, the workspace's camera."""

from __future__ import annotations

from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits
from lfp_baxter.drivers.grid_arm.motion.limits import shipped_arm_joint_limits
from lfp_baxter.robots.description import load_robot
from lfp_baxter.robots.workspace import load_workspace


def default_arm_limits() -> JointLimits:
    """Baxter's right arm as the bridges check it: the URDF's position and velocity limits (what
    ``lfp_baxter.drivers.grid_arm.motion.limits.arm_joint_limits`` gives), from the URDF's table shipped with the
    package (neither the URDF's package nor MuJoCo on the robot's workstation); acceleration and
    jerk from robots/baxter/robot.toml."""
    return shipped_arm_joint_limits(load_robot())


def default_frame_size() -> tuple[int, int]:
    """The overhead camera's (height, width) in robots/workspace.toml."""
    camera = load_workspace().camera
    return int(camera.height), int(camera.width)
