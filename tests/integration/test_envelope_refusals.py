"""The conformance kit's envelope refusals (conformance/envelope_refusals.py) over real Zenoh
sessions on loopback: the sim bridge (its default envelope) refuses all three before anything
moves; a bridge served without an envelope accepts them and fails, the kit stopping the arm
within the dwell; the moves the kit builds are slow, within the limits, and break their rule
after the dwell."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.conformance import Settings, run_conformance
from lfp_baxter.drivers.zenoh_remote.conformance.envelope_refusals import (BELOW_TABLE, DEPTH_M, INTO_BODY,
                                                                            OUTSIDE_BOX, breaking_move)
from lfp_baxter.drivers.zenoh_remote.conformance.kit import Failed, Kit
from lfp_baxter.core.driver_spec import ZenohSpec

CHECKS = ["refuse_gripper_below_table", "refuse_gripper_outside_box", "refuse_body_collision"]
FAST = Settings(state_window_s=1.0)


@pytest.fixture(scope="module")
def driver():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as d:
        d.hardware.realtime_factor, d.hardware.check_every_s = 1.0, 0.01  # paced as lfp bridge serves it
        yield d


def _run(driver, **bridge_options):
    port = free_port()
    with Bridge(driver.hardware, robot_id="envelope", port=port, **bridge_options):
        return {r.name: r for r in run_conformance(f"zenoh://127.0.0.1:{port}/envelope", only=CHECKS,
                                                   limits=driver.limits, settings=FAST)}


def test_the_sim_bridge_refuses_every_move_out_of_the_envelope(driver):
    before = driver.arm_positions()
    results = _run(driver)
    for name in CHECKS:
        assert results[name].passed and results[name].measured == 0.0, results[name]
    assert "below the table's plane" in results["refuse_gripper_below_table"].detail
    assert "outside the gripper's box" in results["refuse_gripper_outside_box"].detail
    assert "the robot's body" in results["refuse_body_collision"].detail
    np.testing.assert_allclose(driver.arm_positions(), before, atol=1e-4)


def test_a_bridge_without_an_envelope_fails_them_and_the_kit_stops_the_arm(driver):
    before = driver.arm_positions()
    results = _run(driver, envelope=None)
    for name in CHECKS:
        result = results[name]
        assert not result.passed and "ACCEPTED" in result.detail and "sent stop" in result.detail, result
        assert result.measured is not None and result.measured <= 0.005  # stopped within the dwell
    np.testing.assert_allclose(driver.arm_positions(), before, atol=0.005)


def test_the_kits_moves_are_slow_within_the_limits_and_break_their_rule_late(driver, ws):
    kit = Kit(ZenohSpec("127.0.0.1", 1, "unused"), "unused", Settings(), driver.limits, None)
    limits = driver.limits
    robot = driver.hardware.robot
    for start, posture in (("clear", robot.clear_posture), ("ik", robot.ik_posture)):
        q = np.array(posture)
        for rule in (BELOW_TABLE, OUTSIDE_BOX, INTO_BODY):
            trajectory, violation = breaking_move(kit, rule, q)
            assert violation.rule == rule and violation.t > kit.settings.dwell_s
            assert np.all(trajectory.positions >= limits.lower) and np.all(trajectory.positions <= limits.upper)
            speed = np.abs(np.diff(trajectory.positions, axis=0)) / np.diff(trajectory.times)[:, None]
            assert np.all(speed <= limits.velocity * 0.5 * (1 + 1e-6)), (start, rule)
            np.testing.assert_array_equal(trajectory.positions[0], q)
    assert DEPTH_M >= 0.05 and math.isfinite(DEPTH_M)


def test_the_kit_says_so_when_the_arm_is_already_outside(driver, ws):
    kit = Kit(ZenohSpec("127.0.0.1", 1, "unused"), "unused", Settings(), driver.limits, None)
    below = np.array([0.08, 0.5, 1.19, 1.2, -0.67, 1.03, 0.50])
    with pytest.raises(Failed, match="outside the safety envelope where the kit found it"):
        breaking_move(kit, BELOW_TABLE, below)
