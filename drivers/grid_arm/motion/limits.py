"""Baxter's arm limits as every backend plans with them: the URDF's positions and velocities,
the workspace config's acceleration and jerk (the URDF gives none)."""

from __future__ import annotations

import numpy as np

from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits
from lfp_baxter.robots.baxter import model as baxter


def shipped_arm_joint_limits(workspace, joints=baxter.RIGHT_ARM_JOINTS) -> JointLimits:
    """The same limits as :func:`arm_joint_limits`, from the URDF's table shipped with the package
    (``robots/baxter/arm_limits.toml``): what a bridge on the robot's workstation plans with,
    with neither the URDF's package nor MuJoCo installed."""
    table = baxter.shipped_arm_limits(tuple(joints))
    n = len(joints)
    return JointLimits(
        names=tuple(joints),
        lower=np.array([table[j][0] for j in joints]),
        upper=np.array([table[j][1] for j in joints]),
        velocity=np.array([table[j][2] for j in joints]),
        acceleration=np.full(n, float(workspace.robot["acceleration_rad_s2"])),
        jerk=np.full(n, float(workspace.robot["jerk_rad_s3"])),
    )


def arm_joint_limits(workspace, model, joints=baxter.RIGHT_ARM_JOINTS) -> JointLimits:
    """``model``: a MuJoCo model of the arm (``lfp_baxter.robots.baxter.model.load_arm_model``)."""
    velocity = baxter.urdf_velocity_limits(joints)
    n = len(joints)
    return JointLimits(
        names=tuple(joints),
        lower=np.array([model.joint(j).range[0] for j in joints]),
        upper=np.array([model.joint(j).range[1] for j in joints]),
        velocity=np.array([velocity[j] for j in joints]),
        acceleration=np.full(n, float(workspace.robot["acceleration_rad_s2"])),
        jerk=np.full(n, float(workspace.robot["jerk_rad_s3"])),
    )
