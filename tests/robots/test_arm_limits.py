"""Every robot of the catalogue: its shipped arm_limits.toml is exactly what its URDF says (the
table lets a bridge plan without the URDF's package)."""

import pytest

from lfp_baxter.robots import robot_model
from lfp_baxter.robots.description import load_robot, robot_names


@pytest.mark.parametrize("name", robot_names())
def test_the_shipped_arm_limits_are_the_urdfs(name):
    robot = load_robot(name)
    assert robot.shipped_limits() == robot_model.urdf_limits(robot)
    assert tuple(robot.shipped_limits()) == robot.arm_joints


@pytest.mark.parametrize("name", robot_names())
def test_the_postures_lie_inside_the_limits(name):
    robot = load_robot(name)
    limits = robot.shipped_limits()
    for posture in ("ik_posture", "clear_posture"):
        for joint, q in zip(robot.arm_joints, getattr(robot, posture)):
            lower, upper, _ = limits[joint]
            assert lower <= q <= upper, (name, posture, joint, q)
