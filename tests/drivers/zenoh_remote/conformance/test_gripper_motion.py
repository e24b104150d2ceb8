"""What shows the gripper: the robot's finger joints in the joint states."""

import numpy as np
import pytest

from lfp_baxter.drivers.zenoh_remote.conformance.gripper_motion import fingers
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed
from tests.drivers.zenoh_remote.conformance.helpers import FINGERS, state


def test_fingers_are_read_from_the_joint_states():
    np.testing.assert_allclose(fingers(state(0.0, np.zeros(7), opening=0.015).message, FINGERS), [0.015, -0.015])
    np.testing.assert_allclose(fingers(state(0.0, np.zeros(7), opening=0.015).message, FINGERS[:1]), [0.015])


def test_joint_states_without_fingers_say_the_gripper_cannot_be_seen():
    with pytest.raises(Failed, match="carry no finger joint .*panda_finger_joint1.*cannot be seen"):
        fingers(state(0.0, np.zeros(7), opening=0.015).message, ("panda_finger_joint1",))
