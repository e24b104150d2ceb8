"""The robot the kit assumes unless told otherwise: Baxter's right arm limits, the workspace's camera."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from drivers.motion.joint_planning import JointLimits


def default_arm_limits() -> JointLimits:
    """Baxter's right arm as the bridges check it: the URDF's position and velocity limits (what
    ``drivers.motion.limits.arm_joint_limits`` gives, read from the URDF itself rather than from a
    compiled MuJoCo model, which takes seconds); acceleration and jerk from the workspace."""
    import xml.etree.ElementTree as ET

    from drivers.motion.joint_planning import JointLimits
    from robots.baxter import model as baxter
    from robots.workspace import load_workspace

    joints = baxter.RIGHT_ARM_JOINTS
    found = {}
    for joint in ET.parse(baxter.urdf_path()).getroot().iter("joint"):
        limit = joint.find("limit")
        if joint.get("name") in joints and limit is not None:
            found[joint.get("name")] = tuple(float(limit.get(k)) for k in ("lower", "upper", "velocity"))
    missing = sorted(set(joints) - set(found))
    if missing:
        raise ValueError(f"the Baxter URDF {baxter.urdf_path()} gives no limits for {missing}")
    lower, upper, velocity = (np.array([found[j][i] for j in joints]) for i in range(3))
    robot = load_workspace().robot
    return JointLimits(names=joints, lower=lower, upper=upper, velocity=velocity,
                       acceleration=np.full(len(joints), float(robot["acceleration_rad_s2"])),
                       jerk=np.full(len(joints), float(robot["jerk_rad_s3"])))


def default_frame_size() -> tuple[int, int]:
    """The overhead camera's (height, width) in robots/workspace.toml."""
    from robots.workspace import load_workspace

    camera = load_workspace().camera
    return int(camera.height), int(camera.width)
