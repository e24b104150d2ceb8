"""Baxter's message types as genpy builds them from drivers/baxter_ros/definitions: their MD5
sums must be the real robot's, or its ROS master refuses the connection."""

import io

import pytest

from lfp_baxter.drivers.baxter_ros.messages import action_definitions, baxter_core_msgs, control_msgs, message_class, \
    own_definitions

# The sums the robot's own packages publish: baxter_core_msgs as generated for the robot's
# SDK (rosserial headers of baxter_core_msgs 1.x), control_msgs 1.5 (ROS Noetic), as other ROS
# client libraries check them in their tests.
PUBLISHED_MD5 = {
    "baxter_core_msgs/JointCommand": "19bfec8434dd568ab3c633d187c36f2e",
    "baxter_core_msgs/AssemblyState": "356d9dd237ce73b2667da9235f541933",
    "baxter_core_msgs/EndEffectorCommand": "c003234e90416f2ca02ac7837c42cbb7",
    "baxter_core_msgs/EndEffectorState": "ade777f069d738595bc19e246b8ec7a0",
    "control_msgs/FollowJointTrajectoryGoal": "69636787b6ecbde4d61d711979bc7ecb",
    "control_msgs/FollowJointTrajectoryActionGoal": "cff5c1d533bf2f82dd0138d57f4304bb",
    "control_msgs/FollowJointTrajectoryResult": "493383b18409bfb604b4e26c676401d2",
    "control_msgs/FollowJointTrajectoryActionResult": "c4fb3b000dc9da4fd99699380efcc5d9",
    "control_msgs/FollowJointTrajectoryFeedback": "10817c60c2486ef6b33e97dcd87f4474",
}


@pytest.mark.parametrize("type_name", sorted(PUBLISHED_MD5))
def test_every_type_has_the_real_robots_md5_sum(type_name):
    assert message_class(type_name)._md5sum == PUBLISHED_MD5[type_name]
    assert message_class(type_name)._type == type_name


def test_every_definition_is_built_and_the_action_is_expanded():
    names = set(own_definitions())
    assert {f"control_msgs/FollowJointTrajectory{part}" for part in
            ("Goal", "Result", "Feedback", "ActionGoal", "ActionResult", "ActionFeedback", "Action")} <= names
    assert set(PUBLISHED_MD5) <= names
    # The Goal inside the ActionGoal is the Goal class itself (one class per type).
    msgs = control_msgs()
    assert type(msgs.FollowJointTrajectoryActionGoal().goal) is msgs.FollowJointTrajectoryGoal


def test_a_joint_command_round_trips_through_its_wire_format():
    msgs = baxter_core_msgs()
    sent = msgs.JointCommand(mode=msgs.JointCommand.POSITION_MODE, command=[0.1, -0.2], names=["right_s0", "right_s1"])
    buffer = io.BytesIO()
    sent.serialize(buffer)
    received = msgs.JointCommand().deserialize(buffer.getvalue())
    assert received.mode == 1 and list(received.command) == [0.1, -0.2] and received.names == ["right_s0", "right_s1"]
    assert msgs.AssemblyState.ESTOP_BUTTON_PRESSED == 1 and msgs.EndEffectorCommand.CMD_GO == "go"


def test_an_action_needs_three_parts():
    with pytest.raises(ValueError, match="3 parts"):
        action_definitions("pkg", "Bad", "int32 a\n---\nint32 b\n")
    with pytest.raises(KeyError, match="not defined"):
        message_class("baxter_core_msgs/NoSuchType")
