"""What shows the gripper: the robot's finger joints in the joint states, and how far open they are."""

import numpy as np
import pytest

from lfp_baxter.core.types import JointState
from lfp_baxter.drivers.zenoh_remote.conformance.gripper_motion import fingers, opening
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed
from lfp_baxter.robots.description import load_robot
from tests.drivers.zenoh_remote.conformance.helpers import FINGERS, state


def test_fingers_are_read_from_the_joint_states():
    np.testing.assert_allclose(fingers(state(0.0, np.zeros(7), opening=0.015).message, FINGERS), [0.015, -0.015])
    np.testing.assert_allclose(fingers(state(0.0, np.zeros(7), opening=0.015).message, FINGERS[:1]), [0.015])


def test_joint_states_without_fingers_say_the_gripper_cannot_be_seen():
    with pytest.raises(Failed, match="carry no finger joint .*panda_finger_joint1.*cannot be seen"):
        fingers(state(0.0, np.zeros(7), opening=0.015).message, ("panda_finger_joint1",))


def test_opening_is_the_share_from_the_robots_closed_to_its_open():
    baxter, so101 = load_robot("baxter"), load_robot("so101")
    assert opening(state(0.0, np.zeros(7), opening=0.020833).message, baxter) == pytest.approx(1.0)
    assert opening(state(0.0, np.zeros(7), opening=0.0).message, baxter) == pytest.approx(0.0)

    def jaw(angle):
        return JointState(("wrist_roll", "gripper"), np.array([0.0, angle]), np.zeros(2), 0.0)

    # The SO-101's jaw closes through 0 (open 0.3 rad, closed -0.02): closing, its share only falls.
    shares = [opening(jaw(a), so101) for a in (0.3, 0.1, 0.0, -0.02)]
    assert shares[0] == pytest.approx(1.0) and shares[-1] == pytest.approx(0.0)
    assert np.all(np.diff(shares) < 0), shares
