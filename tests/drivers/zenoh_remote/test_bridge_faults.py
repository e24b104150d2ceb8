"""The bridge's own faults (``bridge.faults``) and the fault its status reports: unit tests of
``BridgeFaults``, then a real Bridge on loopback over a small arm whose state turns not finite
(a sensor's glitch) or whose ``fault()`` is a plain string (a hardware that does not say its kind)."""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import zenoh

from lfp_baxter.core.types import JointState, JointTrajectory
from lfp_baxter.drivers.hardware import CameraFrame, Fault, Hardware
from lfp_baxter.drivers.zenoh_remote.bridge import faults as bridge_faults
from lfp_baxter.drivers.zenoh_remote.bridge.commands import FINAL_STATE_WAIT_S
from lfp_baxter.drivers.zenoh_remote.bridge.faults import BridgeFaults
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.wire.keys import zenoh_config
from tests.support.arm_limits import LIMITS, NAMES

HOME = np.array([0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50])  # untucked: inside the safety envelope


# -- BridgeFaults --------------------------------------------------------------------------------


def test_a_fault_that_needs_the_operator_comes_before_one_that_passes():
    faults = BridgeFaults()
    assert faults.current(None) is None
    faults.state_read("the robot is not publishing")
    assert faults.current(None).kind == "transient" and "not publishing" in faults.current(None)
    hardware_says = Fault.operator("e-stop pressed (release it)")
    assert faults.current(hardware_says) is hardware_says
    assert faults.current("disabled").kind == "operator"  # a plain string: the operator's
    faults.state_read(None)  # a state went out again: that fault is gone
    assert faults.current(None) is None
    faults.latch("bridge error: boom (check the arm, then restart the bridge)")
    faults.state_read("again")
    assert faults.current(Fault.transient("stale")).startswith("bridge error: boom")
    faults.state_read(None)
    assert faults.current(None).kind == "operator"  # latched: nothing clears it


def test_a_result_that_could_not_be_published_is_retried_until_it_goes_out(monkeypatch):
    faults, sent, failing = BridgeFaults(), [], [True]

    def publish(key, payload):
        if failing[0]:
            raise RuntimeError("session closed")
        sent.append((key, payload))

    faults.unpublished("k", b"result", "pick_place abc", RuntimeError("session closed"))
    faults.retry(publish)
    assert faults.current(None).kind == "transient" and "pick_place abc" in faults.current(None)
    failing[0] = False
    faults.retry(publish)
    assert sent == [("k", b"result")] and faults.current(None) is None
    faults.retry(publish)
    assert len(sent) == 1  # once

    monkeypatch.setattr(bridge_faults, "RESULT_RETRY_S", 0.05)  # one that never goes out: given up
    failing[0] = True
    faults.unpublished("k", b"result", "trajectory def", RuntimeError("session closed"))
    time.sleep(0.1)
    faults.retry(publish)
    assert faults.current(None) is None


# -- a real bridge ---------------------------------------------------------------------------------


class GlitchyArm(Hardware):
    """An arm exactly where it is told; its state cannot be read while ``glitch`` is set (its
    position is NaN, which a JointState refuses: a driver's bug, not a DriverError), and
    ``fault()`` is whatever ``says`` holds (a plain string, as a hardware that does not say its kind)."""

    start_tolerance_rad = 0.02

    def __init__(self) -> None:
        self.q = HOME.copy()
        self.glitch = threading.Event()
        self.glitch_after_follow = False
        self.says: str | None = None
        self._t0 = time.monotonic()

    arm_joint_names = property(lambda self: NAMES)
    limits = property(lambda self: LIMITS)

    def clock(self) -> float:
        return time.monotonic() - self._t0

    def joint_state(self):
        q = self.q * np.nan if self.glitch.is_set() else self.q.copy()
        return JointState(NAMES, q, np.zeros(7), self.clock())

    def camera_frame(self):
        return CameraFrame(np.zeros((2, 2, 3), np.uint8), self.clock(), self.joint_state())

    def fault(self):
        return self.says

    def follow(self, trajectory, keep_going=None) -> bool:
        time.sleep(trajectory.duration)
        self.q = trajectory.positions[-1].copy()
        if self.glitch_after_follow:
            self.glitch.set()
        return True

    def gripper(self, command) -> bool:
        return False

    def stop(self) -> None:
        pass


def _move(q0, q1, duration: float = 0.3) -> JointTrajectory:
    t = np.linspace(0.0, duration, 31)
    s = (1 - np.cos(np.pi * t / duration)) / 2
    ds = np.pi / (2 * duration) * np.sin(np.pi * t / duration)
    ds[-1] = 0.0
    dds = (np.pi / duration) ** 2 / 2 * np.cos(np.pi * t / duration)
    return JointTrajectory(NAMES, t, q0 + np.outer(s, q1 - q0), np.outer(ds, q1 - q0), np.outer(dds, q1 - q0))


@pytest.fixture
def served():
    arm, port = GlitchyArm(), free_port()
    with Bridge(arm, robot_id="glitchy", port=port) as bridge:
        link = BridgeLink(zenoh.Config.from_json5(json.dumps(zenoh_config("client", port))), "glitchy",
                          heartbeats_on=True, heartbeat_period_s=0.05)
        try:
            assert link.wait_until(lambda: link.alive and link.latest_state() is not None, 10.0)
            yield arm, bridge, link
        finally:
            link.close()


def _status(link: BridgeLink, predicate, timeout: float = 3.0) -> messages.Status | None:
    return link.wait_until(lambda: (s := link.latest_status()) is not None and predicate(s.message) and s.message,
                           timeout)


def test_an_unmeasurable_end_gives_a_result_with_null_never_nan_and_the_fault_passes(served):
    arm, bridge, link = served
    arm.glitch_after_follow = True
    request_id = messages.new_request_id()
    answer = messages.decode_trajectory_answer(link.query(
        link.keys.trajectory, messages.encode_trajectory(request_id, _move(HOME, HOME + 0.05)), 2.0))
    assert answer.ok, answer
    result = link.wait_for_result(request_id, 5.0).message  # it was published: no latch for want of a number
    assert result.outcome == "aborted" and result.final_position is None, result
    assert f"could not be measured within {FINAL_STATE_WAIT_S:g} s: ValueError: position contains NaN" in result.error
    fault = _status(link, lambda s: s.state == "fault")
    assert fault is not None and fault.fault_kind == "transient" and "no joint state from the robot: ValueError" in fault.detail
    arm.glitch.clear()  # the sensor is back
    assert _status(link, lambda s: s.state == "holding", 2.0) is not None


def test_a_hardware_that_does_not_say_its_faults_kind_reads_as_the_operators(served):
    arm, bridge, link = served
    arm.says = "the robot is disabled (enable it)"
    fault = _status(link, lambda s: s.state == "fault")
    assert fault is not None and fault.fault_kind == "operator" and fault.detail == arm.says
    arm.says = Fault.transient("no /robot/state from the robot")
    assert _status(link, lambda s: s.fault_kind == "transient") is not None
    arm.says = None
    assert _status(link, lambda s: s.state == "idle") is not None
