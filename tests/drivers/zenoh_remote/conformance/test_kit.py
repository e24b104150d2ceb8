"""The kit: the robot it checks (given, or the one the bridge's status names), its limits, the
joint it moves and the fingers it reads."""

from lfp_baxter.drivers.zenoh_remote.conformance import Settings, default_arm_limits, parse_bridge_url
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Kit

URL = "zenoh://127.0.0.1:1/robot"

def test_the_kit_moves_and_reads_the_robot_it_is_given():
    from lfp_baxter.robots.description import load_robot

    panda = Kit(parse_bridge_url(URL), URL, Settings(), None, None, robot=load_robot("panda"))
    assert panda.motion_joint == "panda_joint7" and panda.arm == load_robot("panda").arm_joints
    assert panda.gripper_joints == ("panda_finger_joint1",)
    assert panda.limits.upper[3] == load_robot("panda").shipped_limits()["panda_joint4"][1]
    baxter = Kit(parse_bridge_url(URL), URL, Settings(), default_arm_limits(), None)
    assert baxter.motion_joint == "right_w2" and baxter.robot.name == "baxter"
    learnt = Kit(parse_bridge_url(URL), URL, Settings(), None, None)  # the bridge's status will say
    assert learnt.robot is None and learnt.limits is None
