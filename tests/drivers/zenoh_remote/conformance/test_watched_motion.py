"""The execution's start on the robot's clock, from the joint states either side of the reply."""

import numpy as np
import pytest

from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed
from lfp_baxter.drivers.zenoh_remote.conformance.watched_motion import execution_start
from tests.drivers.zenoh_remote.conformance.helpers import state

Q = np.zeros(7)


def test_a_running_clock_is_read_at_the_reply():
    # The robot's clock 100 s ahead of this host's; states every 10 ms, 2 ms in transit.
    states = [state(100.0 + t, Q, at=t + 0.002) for t in np.arange(0.0, 1.0, 0.01)]
    assert execution_start(states, accepted=0.5055) == pytest.approx(100.5035, abs=1e-6)


def test_a_clock_that_stands_still_until_the_arm_moves_starts_where_it_stood():
    # A simulation: its clock stands at 7 s until the motion begins at the reply, then runs.
    states = [state(7.0, Q, at=t) for t in (0.0, 0.02, 0.04)]
    states += [state(7.0 + t - 0.05 - 0.004, Q, at=t) for t in (0.06, 0.08, 0.1)]  # 4 ms in transit
    assert execution_start(states, accepted=0.05) == pytest.approx(7.0)


def test_no_state_around_the_reply_says_so():
    with pytest.raises(Failed, match="start on the robot's clock is unknown"):
        execution_start([], accepted=1.0)
