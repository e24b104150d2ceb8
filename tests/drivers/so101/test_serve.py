"""The SO-101's bridge over the sim-backed stand-in: the real ``Bridge`` on a real Zenoh loopback
session serving ``so101_hardware(stand_in=True)`` (the vendor's SDK on the stand-in's pty), driven
by the real client (``ZenohHardware``) and a subset of the conformance kit."""

from __future__ import annotations

import time

import numpy as np
import pytest

from lfp_baxter.drivers.grid_arm.motion.joint_planning import plan_through_waypoints
from lfp_baxter.drivers.so101.serve import so101_hardware
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.conformance import Settings, run_conformance

ROBOT = "so101test"
#: A few of the kit's checks on this module's bridge; the whole kit against the stand-in's bridge,
#: in its own process: tests/integration/test_bridge_conformance_robots.py.
KIT_SUBSET = ["bridge_alive", "status_stream", "camera_frame"]


@pytest.fixture(scope="module")
def served():
    hardware = so101_hardware(None, None, None, stand_in=True)
    port = free_port()
    try:
        with Bridge(hardware, robot_id=ROBOT, port=port, envelope=None) as bridge:
            client = ZenohHardware(ZenohLink(robot_id=ROBOT, endpoint=f"tcp/127.0.0.1:{port}",
                                             transient_timeout_s=5.0, operator_timeout_s=2.0))
            client.open()
            try:
                yield hardware, bridge, client, port
            finally:
                client.close()
    finally:
        hardware.close()


def test_the_kit_subset_passes(served):
    _, _, _, port = served
    results = run_conformance(f"zenoh://127.0.0.1:{port}/{ROBOT}", only=KIT_SUBSET,
                              settings=Settings(state_window_s=1.0))
    assert [r.name for r in results if not r.passed] == [], [r.to_dict() for r in results]


def test_the_client_sees_the_so101_and_moves_it_through_the_servo_bus(served):
    hardware, _, client, _ = served
    assert client.robot.name == "so101" and client.arm_joint_names == hardware.robot.arm_joints
    start = client.arm_position()
    goal = start + np.array([0.0, 0.0, 0.0, 0.0, 0.1])
    trajectory = plan_through_waypoints([start, goal], client.limits).trajectory
    assert client.follow(trajectory)
    np.testing.assert_allclose(hardware.arm_position(), goal, atol=0.015)
    assert not hardware.serves("nothing") and client.serves("reset_puck")  # the stand-in's extras


def test_a_silent_servo_shows_as_a_transient_fault_and_passes(served):
    hardware, bridge, client, _ = served
    hardware.stand_in.bus.silence(5)
    deadline = time.monotonic() + 3.0
    while bridge.state != "fault" and time.monotonic() < deadline:
        time.sleep(0.02)
    assert bridge.state == "fault" and hardware.fault().kind == "transient"
    hardware.stand_in.bus.heal(5)
    client.recover()  # waits for it to pass by itself
    assert bridge.state in ("idle", "holding")


def test_bad_arguments_name_the_option():
    with pytest.raises(ValueError, match="--serial"):
        so101_hardware(None, None, None)
    with pytest.raises(ValueError, match="--calibration"):
        so101_hardware("/dev/null", None, None)
    with pytest.raises(ValueError, match="no such port"):
        so101_hardware("/dev/ttyNOPE", "x.json", None)
    with pytest.raises(ValueError, match="no --serial"):
        so101_hardware("/dev/null", None, None, stand_in=True)
