"""What real robots do, and the robot side recovering by itself: a real ``Bridge`` on a real Zenoh
loopback session, serving the simulation through ``tests.support.transient_faults.FaultyHardware``
(joint states that go stale, a camera that stops, an e-stop), driven by the real client
(``ZenohHardware``) and watched by a second link that keeps every status and result.

A fault whose cause is gone clears by itself, and the client's ``recover`` waits for it; only a
fault that needs a person latches, and says what to do. The same through the ROS chain:
test_transient_faults_through_ros.py. Measured figures are printed: run with -s.
"""

from __future__ import annotations

import threading
import time

import pytest

from lfp_baxter.core.errors import DriverError, DriverTimeoutError, RobotFaultError, StaleFrameError
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.drivers.zenoh_remote.bridge.commands import FINAL_STATE_WAIT_S
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.wire import messages
from tests.support.bridge_watch import BACK_WITHIN_S, back_after, figure, no_nan, pick_place_from, smooth_move, watch
from tests.support.transient_faults import FaultyHardware

ROBOT = "transient"

@pytest.fixture(scope="module")
def robot():
    """The simulation in real time behind FaultyHardware, a bridge serving it, the client and a watcher."""
    with MujocoSimDriver() as sim:
        sim.hardware.realtime_factor = 1.0  # a robot's motions take their time
        faulty = FaultyHardware(sim.hardware)
        port = free_port()
        with Bridge(faulty, robot_id=ROBOT, port=port) as bridge:
            client = ZenohHardware(ZenohLink(robot_id=ROBOT, endpoint=f"tcp/127.0.0.1:{port}",
                                             transient_timeout_s=20.0, operator_timeout_s=2.0))
            client.open()
            watcher, everything = watch(port, ROBOT)
            try:
                yield faulty, bridge, client, everything
            finally:
                watcher.close()
                client.close()


@pytest.fixture
def healthy(robot):
    """Every test starts with the robot out of fault, its faults off."""
    faulty, bridge, client, everything = robot
    faulty.release_estop()
    deadline = time.monotonic() + 10.0
    while bridge.state == "fault" and time.monotonic() < deadline:
        time.sleep(0.05)
    assert bridge.state in ("idle", "holding"), bridge.state
    return robot


def test_a_stale_state_mid_pick_place_passes_and_the_next_command_succeeds(healthy):
    faulty, bridge, client, everything = healthy
    started = time.monotonic()
    faulty.stale_states_during_next("pick_place", after_s=1.0, for_s=3.0)
    with pytest.raises(StaleFrameError, match="passes by itself"):  # the client sees no state: right
        client.pick_place(pick_place_from(client.arm_position()))
    client.recover()  # waits for the state to come back; nothing to do for anyone
    recovered = time.monotonic()
    _, window_end = faulty.stale_windows[-1]
    # one result, well formed: where the arm ended could not be measured, and it says so
    results = everything.results_since(started)
    assert len(results) == 1 and isinstance(results[0], messages.PickPlaceResult), results
    result = results[0]
    assert no_nan(result) and result.outcome == "stopped", result
    assert result.final_position is None and "could not be measured" in result.error, result
    assert not everything.malformed
    # the status: fault that passes by itself, then out of fault by itself, soon after the cause went
    faults = [s for _, s in everything.statuses_since(started) if s.state == "fault"]
    assert faults and all(s.fault_kind == "transient" for s in faults), faults
    back = back_after(everything, window_end - 0.1)
    assert back is not None and back[1].state in ("idle", "holding") and back[0] - window_end <= BACK_WITHIN_S, back
    assert recovered - window_end <= BACK_WITHIN_S + 0.5
    figure("status out of fault after the state came back (s)", f"{back[0] - window_end:.2f}")
    figure("recover() returned after the state came back (s)", f"{recovered - window_end:.2f}")
    # and the robot goes on: the next command succeeds
    q = client.arm_position()
    assert client.follow(smooth_move(q, q + [-0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.8))
    assert bridge.state == "idle"


def test_a_stale_state_mid_trajectory_leaves_a_succeeded_result_and_idle(healthy):
    """Nobody stops the motion (a client that does not mind a gap in the states): the robot runs
    it to the end; the state is back before it ends, so the result is measured and the bridge idle."""
    faulty, bridge, client, everything = healthy
    watcher, seen = watch(int(bridge.zenoh_config["listen"]["endpoints"][0].rsplit(":", 1)[1]), ROBOT)
    try:
        watcher.heartbeats.on()
        time.sleep(0.2)
        q = client.arm_position()
        request_id = messages.new_request_id()
        faulty.stale_states_during_next("follow", after_s=0.5, for_s=1.5)
        answer = messages.decode_trajectory_answer(watcher.query(
            watcher.keys.trajectory, messages.encode_trajectory(request_id, smooth_move(q, q + [-0.2, 0, 0, 0, 0, 0, 0],
                                                                                       3.5)), 2.0))
        assert answer.ok, answer
        arrived = watcher.wait_for_result(request_id, 10.0)
        _, window_end = faulty.stale_windows[-1]
        result = arrived.message
        assert result.outcome == "succeeded" and result.final_position is not None and no_nan(result), result
        faults = [s for _, s in seen.statuses_since(arrived.at - 4.0) if s.state == "fault"]
        assert faults and faults[0].fault_kind == "transient" and "not publishing" in faults[0].detail, faults
        back = back_after(seen, window_end - 0.1)
        assert back is not None and back[0] - window_end <= BACK_WITHIN_S, back
        assert watcher.wait_until(lambda: watcher.latest_status().message.state == "idle", 2.0)
    finally:
        watcher.close()


def test_a_result_that_cannot_be_measured_says_so_and_never_carries_nan(healthy):
    faulty, bridge, client, everything = healthy
    started = time.monotonic()
    faulty.stale_states_during_next("follow", after_s=0.6, for_s=FINAL_STATE_WAIT_S + 2.5)
    with pytest.raises(StaleFrameError):  # a robot fault (an evaluation hands the start back), not the motion's
        client.follow(smooth_move(client.arm_position(), client.arm_position() + [-0.1, 0, 0, 0, 0, 0, 0], 1.0))
    deadline = time.monotonic() + 5.0
    while not everything.results_since(started) and time.monotonic() < deadline:
        time.sleep(0.05)
    (result,) = everything.results_since(started)
    assert result.final_position is None and f"within {FINAL_STATE_WAIT_S:g} s" in result.error, result
    client.recover()
    assert bridge.state == "holding"


def test_an_estop_latches_until_the_operator_releases_it_and_recover_says_what_to_do(healthy):
    faulty, bridge, client, everything = healthy
    faulty.press_estop()
    started = time.monotonic()
    with pytest.raises(DriverTimeoutError, match=r"still in fault after 2 s: e-stop pressed \(release it") as error:
        client.recover()  # the operator's bound is 2 s here
    assert "the operator clears it at the robot" in str(error.value)
    assert time.monotonic() - started < 2.0 + 1.5  # bounded
    time.sleep(0.5)
    assert bridge.state == "fault" and bridge.current_fault.kind == "operator"  # nothing clears it by itself
    status = everything.statuses[-1][1]
    assert status.state == "fault" and status.fault_kind == "operator" and "release it" in status.detail
    # Commands are refused, saying why, as a fault of the robot (the driver recovers), not of the command.
    with pytest.raises(RobotFaultError, match="refused by the bridge: bridge in fault: e-stop pressed"):
        client.follow(smooth_move(client.arm_position(), client.arm_position(), 0.5))
    threading.Timer(1.0, faulty.release_estop).start()  # the operator, at the robot
    client.recover()
    assert bridge.state in ("idle", "holding")


def test_a_transient_that_does_not_pass_ends_recover_within_its_bound_naming_it(robot, healthy):
    faulty, bridge, client, everything = healthy
    impatient = ZenohHardware(ZenohLink(robot_id=ROBOT, endpoint=client.link.endpoint, transient_timeout_s=1.5))
    impatient.open()
    try:
        faulty.stale_states(for_s=4.0)
        started = time.monotonic()
        with pytest.raises(DriverTimeoutError, match=r"did not pass within 1.5 s: .*not publishing"):
            impatient.recover()
        assert time.monotonic() - started < 1.5 + 1.5
        time.sleep(max(0.0, faulty.stale_windows[-1][1] - time.monotonic()))
        impatient.recover()  # once it has passed, recover goes on
    finally:
        impatient.close()


def test_recover_opens_a_gripper_that_answers_again(healthy):
    faulty, bridge, client, everything = healthy
    faulty.stop_gripper(for_s=1.5)
    started = time.monotonic()
    client.recover()  # the bridge is not in fault: the gripper does not answer, then it does
    assert 1.5 <= time.monotonic() - started < 1.5 + 2.0


def test_a_camera_that_stops_serves_frames_again_by_itself(healthy):
    faulty, bridge, client, everything = healthy
    faulty.stop_camera(for_s=1.5)
    with pytest.raises(DriverError, match="the camera stopped"):
        client.camera_frame()
    assert bridge.state != "fault"  # nothing latched: the frame was refused, that is all
    time.sleep(1.6)
    frame = client.camera_frame()
    assert frame.image.ndim == 3


def test_a_bridge_that_restarts_is_found_again(healthy):
    faulty, bridge, client, everything = healthy
    bridge.close()
    restart = threading.Timer(1.0, bridge.start)  # the bridge's process, started again
    restart.start()
    try:
        client.recover()
    finally:
        restart.join()
    q = client.arm_position()  # and commands it at once (its heartbeats reach the new bridge meanwhile)
    assert client.follow(smooth_move(q, q + [-0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5))
