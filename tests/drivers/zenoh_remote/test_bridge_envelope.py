"""The safety envelope on the bridge's side, over a real Zenoh session on loopback: the sim's
bridge refuses trajectories and pick_places through the table or into the body before anything
moves, and the client (ZenohHardware, what a driver uses) is told why; one inside the envelope
runs. The bridge is the sim's, as ``lfp bridge`` serves it (its default envelope)."""

import time

import numpy as np
import pytest

from bench.envelope_cases import bad_configurations, cosine_trajectory
from lfp_baxter.core.errors import CommandRefusedError
from lfp_baxter.drivers.hardware import PickPlaceMotion
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.robots.description import load_robot


@pytest.fixture(scope="module")
def served():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as sim:
        sim.hardware.realtime_factor = 0.0  # as fast as the sim runs: only the refusals are timed here
        port = free_port()
        with Bridge(sim.hardware, robot_id="envelope", port=port) as bridge:
            client = ZenohHardware(ZenohLink(robot_id="envelope", endpoint=f"tcp/127.0.0.1:{port}"))
            client.open()
            try:
                yield sim, bridge, client
            finally:
                client.close()


def _still(sim, before, watch_s=0.3):
    time.sleep(watch_s)
    return float(np.abs(sim.hardware.arm_position() - before).max())


def test_trajectories_through_the_table_or_the_body_are_refused_and_nothing_moves(served):
    sim, bridge, client = served
    assert bridge.envelope is not None  # the bridge's default: robots/safety_envelope.toml
    cases = bad_configurations(8, seed=3)
    for label, target in cases:
        before = client.joint_state().select(client.arm_joint_names)
        trajectory = cosine_trajectory([before, target])
        t0 = time.monotonic()
        with pytest.raises(CommandRefusedError, match="trajectory refused by the bridge: .*trajectory point") as refused:
            client.follow(trajectory)
        took = time.monotonic() - t0
        assert took < 1.0, (label, took)  # the reply, not a timeout
        said = str(refused.value)  # the first rule the path breaks (on the way to the table it may pass the body)
        assert any(rule in said for rule in ("the table's", "the gripper's box", "the robot's body", "self-collision")), said
        assert _still(sim, sim.hardware.arm_position()) < 1e-4, label


def test_a_pick_place_is_refused_naming_the_segment_and_a_safe_one_runs(served, ws):
    sim, _, client = served
    q = client.joint_state().select(client.arm_joint_names)
    untucked = np.array(load_robot().ik_posture)
    _, below = next((label, c) for label, c in bad_configurations(8, seed=3) if label.startswith("table"))
    there, back = cosine_trajectory([q, untucked]), cosine_trajectory([untucked, q])
    plunge = cosine_trajectory([untucked, below])
    motion = PickPlaceMotion.from_segments((there, plunge, cosine_trajectory([below, q])))
    with pytest.raises(CommandRefusedError, match=r"segment 2 \(carry\)"):
        client.pick_place(motion)
    assert _still(sim, q) < 1e-4
    assert client.follow(there) and client.follow(back)  # inside the envelope: executed
    np.testing.assert_allclose(sim.hardware.arm_position(), q, atol=0.01)

