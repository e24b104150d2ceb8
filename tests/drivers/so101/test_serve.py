"""The SO-101's bridge over the sim-backed stand-in: the real ``Bridge`` on a real Zenoh loopback
session serving ``so101_hardware(stand_in=True)`` (the vendor's SDK on the stand-in's pty), driven
by the real client (``ZenohHardware``) and the whole conformance kit (``lfp bridge-check``)."""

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
from lfp_baxter.drivers.zenoh_remote.conformance import CHECK_NAMES, Settings, format_table, run_conformance

ROBOT = "so101test"
ENVELOPE_CHECKS = ("refuse_gripper_below_table", "refuse_gripper_outside_box", "refuse_body_collision")


@pytest.fixture(scope="module")
def served():
    hardware = so101_hardware(None, None, None, stand_in=True)
    port = free_port()
    # The lab's envelope once the SO-101 has a collision model; until then none (--no-envelope).
    envelope = {} if hardware.robot.collision_model_file is not None else {"envelope": None}
    try:
        with Bridge(hardware, robot_id=ROBOT, port=port, **envelope) as bridge:
            yield hardware, bridge, port
    finally:
        hardware.close()


@pytest.fixture(scope="module")
def client(served):
    """The real client on the bridge; opened after the kit's test (its heartbeats, which any
    client's keep the bridge's watchdog fed, would spoil the kit's watchdog checks)."""
    _, _, port = served
    opened = ZenohHardware(ZenohLink(robot_id=ROBOT, endpoint=f"tcp/127.0.0.1:{port}",
                                     transient_timeout_s=5.0, operator_timeout_s=2.0))
    opened.open()
    try:
        yield opened
    finally:
        opened.close()


def test_the_bridge_passes_every_check_of_the_kit_that_applies(served):
    hardware, _, port = served
    results = run_conformance(f"zenoh://127.0.0.1:{port}/{ROBOT}", settings=Settings(state_window_s=1.0))
    print(f"\n{format_table(results)}")
    assert [r.name for r in results] == list(CHECK_NAMES)
    failed = [f"{r.name}: {r.detail}" for r in results if not r.passed]
    assert not failed, failed
    checks = {r.name: r for r in results}
    no_envelope = hardware.robot.collision_model_file is None
    assert [r.name for r in results if r.skipped] == (list(ENVELOPE_CHECKS) if no_envelope else [])
    # The SO-101's own joints: its limits, its wrist, its jaw; what failed before the kit knew
    # them: the wrist's turn seen by the camera at the clear posture, the encoder's steps, the jaw
    # closing through 0.
    assert "wrist_roll" in checks["trajectory_tracking"].detail
    assert "gripper" in checks["gripper_moves"].detail
    assert "pixels changed by the turn" in checks["camera_latency"].detail
    assert "below the joint states' resolution" in checks["joint_state_motion"].detail
    assert "1.53 mrad step of its positions" in checks["velocity_measured"].detail
    assert checks["pick_place_grasp"].figures["close_off_rad"] <= Settings().tracking_tolerance_rad


def test_the_client_sees_the_so101_and_moves_it_through_the_servo_bus(served, client):
    hardware, _, _ = served
    assert client.robot.name == "so101" and client.arm_joint_names == hardware.robot.arm_joints
    start = client.arm_position()
    goal = start + np.array([0.0, 0.0, 0.0, 0.0, 0.1])
    trajectory = plan_through_waypoints([start, goal], client.limits).trajectory
    assert client.follow(trajectory)
    np.testing.assert_allclose(hardware.arm_position(), goal, atol=0.015)
    assert not hardware.serves("nothing") and client.serves("reset_puck")  # the stand-in's extras


def test_a_silent_servo_shows_as_a_transient_fault_and_passes(served, client):
    hardware, bridge, _ = served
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
