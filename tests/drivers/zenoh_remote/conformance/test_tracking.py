"""The tracking module's arithmetic: the commanded positions over time, the measured series, the
fit of a pick_place segment's start. (Against real bridges: tests/integration/test_bridge_conformance.py.)"""

import numpy as np
import pytest

from lfp_baxter.core.types import JointState, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived
from lfp_baxter.drivers.zenoh_remote.conformance import Settings, default_arm_limits
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit
from lfp_baxter.drivers.zenoh_remote.conformance.address import parse_bridge_url
from lfp_baxter.drivers.zenoh_remote.conformance.tracking import arm_series, commanded, fit_start
from tests.drivers.zenoh_remote.conformance.helpers import ARM, state

URL = "zenoh://127.0.0.1:7447/baxter"


@pytest.fixture(scope="module")
def kit():
    return Kit(parse_bridge_url(URL), URL, Settings(), default_arm_limits(), None)


def ramp(duration=1.0, rad=0.1):
    """right_w2 from 0 to ``rad`` at constant speed, the other joints still."""
    times = np.linspace(0.0, duration, 11)
    positions = np.zeros((11, 7))
    positions[:, 6] = rad * times / duration
    velocities = np.zeros((11, 7))
    velocities[:, 6] = rad / duration
    return JointTrajectory(ARM, times, positions, velocities, np.zeros((11, 7)))


def test_commanded_is_the_trajectory_between_its_points_and_held_at_its_ends():
    q = commanded(ramp(), np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 3.0]))
    np.testing.assert_allclose(q[:, 6], [0.0, 0.0, 0.025, 0.05, 0.1, 0.1])
    assert np.all(q[:, :6] == 0)


def test_arm_series_keeps_each_stamp_once_in_the_arms_order(kit):
    states = [state(0.0, np.arange(7)), state(0.0, np.arange(7) + 1), state(0.02, np.arange(7) + 2, opening=0.01)]
    stamps, positions = arm_series(kit, states)
    np.testing.assert_array_equal(stamps, [0.0, 0.02])
    np.testing.assert_array_equal(positions[:, 0], [0.0, 2.0])  # the first state of a repeated stamp


def test_arm_series_says_which_joints_are_missing(kit):
    short = Arrived(0.0, JointState(ARM[:6], np.zeros(6), np.zeros(6), 0.0))
    with pytest.raises(Failed, match="lack arm joints"):
        arm_series(kit, [short])


def test_fit_start_finds_where_a_segment_began(kit):
    segment = ramp()
    stamps = np.arange(0.0, 4.0, 0.01)
    began = 1.37
    positions = commanded(segment, stamps - began)
    assert fit_start(kit, stamps, positions, segment, 0.5, 3.0) == pytest.approx(began, abs=0.011)
    # Never before the earliest allowed: the segment before it must have ended.
    assert fit_start(kit, stamps, positions, segment, 1.6, 3.0) == pytest.approx(1.6, abs=1e-9)

