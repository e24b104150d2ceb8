"""A robot's arm limits as every backend plans with them: the URDF's positions and velocities,
the robot description's acceleration and jerk (the URDF gives none)."""

from __future__ import annotations

import numpy as np

from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits
from lfp_baxter.robots.description import RobotDescription


def shipped_arm_joint_limits(robot: RobotDescription) -> JointLimits:
    """The same limits as :func:`arm_joint_limits`, from the URDF's table shipped with the
    robot's folder (``robots/<name>/arm_limits.toml``): what a bridge on the robot's workstation
    plans with, with neither the URDF's package nor MuJoCo installed."""
    table = robot.shipped_limits()
    joints = robot.arm_joints
    n = len(joints)
    return JointLimits(
        names=tuple(joints),
        lower=np.array([table[j][0] for j in joints]),
        upper=np.array([table[j][1] for j in joints]),
        velocity=np.array([table[j][2] for j in joints]),
        acceleration=np.full(n, robot.acceleration_rad_s2),
        jerk=np.full(n, robot.jerk_rad_s3),
    )


def arm_joint_limits(robot: RobotDescription, model) -> JointLimits:
    """``model``: a MuJoCo model of the robot's arm (``lfp_baxter.robots.robot_model.load_arm_model``)."""
    from lfp_baxter.robots.robot_model import urdf_limits  # the URDF: not on a bridge's workstation

    joints = robot.arm_joints
    velocity = {j: limits[2] for j, limits in urdf_limits(robot, joints).items()}
    n = len(joints)
    return JointLimits(
        names=tuple(joints),
        lower=np.array([model.joint(j).range[0] for j in joints]),
        upper=np.array([model.joint(j).range[1] for j in joints]),
        velocity=np.array([velocity[j] for j in joints]),
        acceleration=np.full(n, robot.acceleration_rad_s2),
        jerk=np.full(n, robot.jerk_rad_s3),
    )
