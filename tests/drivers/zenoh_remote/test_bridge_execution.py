"""The bridge's executor hands a hardware's answer to the wire as plain values."""

import numpy as np

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.hardware import PickPlaceReport
from lfp_baxter.drivers.zenoh_remote.bridge.execution import Execution, result_message, run_on
from lfp_baxter.drivers.zenoh_remote.wire import messages

JOINTS = ("a", "b")


def _segment(start: float, end: float) -> JointTrajectory:
    return JointTrajectory(joint_names=JOINTS, times=np.array([0.0, 0.5]),
                           positions=np.array([[start, 0.0], [end, 0.0]]),
                           velocities=np.zeros((2, 2)), accelerations=np.zeros((2, 2)))


class AnswersInNumpy:
    """Only what run_on asks of a hardware: a pick_place whose report carries numpy's types."""

    def pick_place(self, motion, keep_going):
        return PickPlaceReport(completed=True, segment=np.int64(3), closed_on_object=np.bool_(True), duration_s=1.5)


def test_a_pick_place_answered_in_numpy_types_is_encoded_as_its_result():
    segments = (_segment(0.0, 0.1), _segment(0.1, 0.2), _segment(0.2, 0.3))
    execution = Execution("pick_place", "r1", segments)
    assert run_on(AnswersInNumpy(), execution, lambda: True)
    result = messages.decode_pick_place_result(result_message(execution, "succeeded", None, np.zeros(2), 2.0))
    assert result.closed_on_object is True and result.segment == 3
