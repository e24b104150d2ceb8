"""The conformance kit against the bridges of the catalogue's other robots, over real Zenoh
sessions on loopback: the Panda's sim bridge (as ``lfp bridge --backend sim --robot panda`` serves
it) and the SO-101's over its servo-bus stand-in (``lfp bridge --backend so101 --stand-in``, in
its own process as a user runs it). The kit learns the robot from the bridge's status (its
limits, the joint it moves, its fingers) and every check passes, the safety envelope's three
included: each bridge holds commands to the robot's own collision model on its own table
(robots/NAME/collision_model.toml), and the kit finds moves that break it."""

from __future__ import annotations

import numpy as np
import pytest

from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.conformance import CHECK_NAMES, Settings, format_table, run_conformance
from lfp_baxter.drivers.zenoh_remote.wire.envelope import load_envelope

ENVELOPE_CHECKS = ("refuse_gripper_below_table", "refuse_gripper_outside_box", "refuse_body_collision")


def _every_check_passed(results) -> dict:
    """The results by name, once every check ran and passed, none skipped, the envelope's three
    refused by the bridge's envelope."""
    print(f"\n{format_table(results)}")
    assert [r.name for r in results] == list(CHECK_NAMES)
    failed = [f"{r.name}: {r.detail}" for r in results if not r.passed]
    assert not failed, failed
    assert not [r.name for r in results if r.skipped]
    checks = {r.name: r for r in results}
    for name in ENVELOPE_CHECKS:
        assert "ok=false" in checks[name].detail, checks[name].detail
    return checks


@pytest.fixture(scope="module")
def panda():
    with MujocoSimDriver(SimConfig(robot="panda", motion="kinematic")) as d:
        # A second of physics holding the arm: the fingers reach the opening their servo holds.
        q, zeros = d.hardware.arm_position(), np.zeros((2, len(d.hardware.arm_joint_names)))
        d.hardware.follow(JointTrajectory(d.hardware.arm_joint_names, np.array([0.0, 1.0]), np.tile(q, (2, 1)),
                                          zeros, zeros))
        yield d


def test_the_panda_bridge_passes_every_check_its_envelope_s_included(panda):
    port = free_port()
    panda.hardware.realtime_factor, panda.hardware.check_every_s = 1.0, 0.01
    with Bridge(panda.hardware, robot_id="panda", port=port, envelope=load_envelope(panda.robot)):
        results = run_conformance(f"zenoh://127.0.0.1:{port}/panda", settings=Settings(state_window_s=1.0))
    checks = _every_check_passed(results)
    assert "panda_link0" in checks["refuse_body_collision"].detail  # the Panda's own parts
    # The Panda's own joints, not Baxter's: its limits, its wrist, its finger.
    assert "panda_joint4" in checks["refuse_position_limit"].detail
    assert "panda_joint7" in checks["trajectory_tracking"].detail
    assert "panda_finger_joint1" in checks["gripper_moves"].detail
    # Its positions are continuous: no state excused below a step, no step allowed in the speeds.
    assert "resolution" not in checks["joint_state_motion"].detail
    assert "step of its positions" not in checks["velocity_measured"].detail


def test_the_so101_stand_ins_bridge_passes_every_check_its_envelope_s_included():
    port = free_port()
    bridge = start_bridge(port, "so101", "--backend", "so101", "--stand-in")  # the lab's envelope
    try:
        results = run_conformance(f"zenoh://127.0.0.1:{port}/so101", settings=Settings(state_window_s=1.0))
    finally:
        stop_bridge(bridge)
    checks = _every_check_passed(results)
    # What failed before the kit knew the SO-101: the wrist's turn unseen at its clear posture, its
    # encoder's steps (states repeating the positions; speeds off by a step), its jaw closing
    # through 0.
    assert "wrist_roll" in checks["trajectory_tracking"].detail and "gripper" in checks["gripper_moves"].detail
    assert "pixels changed by the turn" in checks["camera_latency"].detail
    assert "below the joint states' resolution, 1.53 mrad steps" in checks["joint_state_motion"].detail
    assert "1.53 mrad step of its positions" in checks["velocity_measured"].detail
    assert checks["pick_place_grasp"].figures["close_off_rad"] <= Settings().tracking_tolerance_rad
