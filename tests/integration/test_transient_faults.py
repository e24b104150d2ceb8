"""What real robots do, and the robot side recovering by itself: a real ``Bridge`` on a real Zenoh
loopback session, serving the simulation through ``tests.support.transient_faults.FaultyHardware``
(joint states that go stale, a camera that stops, an e-stop), driven by the real client
(``ZenohHardware``) and watched by a second link that keeps every status and result.

A fault whose cause is gone clears by itself, and the client's ``recover`` waits for it; only a
fault that needs a person latches, and says what to do. The last test does the same through the
ROS chain (rosmaster, the Baxter stand-in, ``lfp bridge --backend baxter``).
Measured figures are printed: run with -s.
"""

from __future__ import annotations

import json
import threading
import time

import numpy as np
import pytest
import zenoh

from lfp_baxter.core.errors import DriverError, DriverTimeoutError, StaleFrameError
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.hardware import PickPlaceMotion
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.drivers.zenoh_remote.bridge.commands import FINAL_STATE_WAIT_S
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink, LinkListener
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.wire.keys import zenoh_config
from tests.support.transient_faults import FaultyHardware

ROBOT = "transient"
BACK_WITHIN_S = 2.0  # a fault whose cause is gone is gone this soon


def figure(name: str, value) -> None:
    print(f"\nFIGURE {name}: {value}")


class Everything(LinkListener):
    """Every status and result that arrives, with when."""

    def __init__(self) -> None:
        self.statuses: list[tuple[float, messages.Status]] = []
        self.results: list[tuple[float, object]] = []
        self.malformed: list[str] = []

    def on_status(self, arrived) -> None:
        self.statuses.append((arrived.at, arrived.message))

    def on_result(self, arrived) -> None:
        self.results.append((arrived.at, arrived.message))

    def on_malformed(self, stream: str, error: str) -> None:
        self.malformed.append(f"{stream}: {error}")

    def results_since(self, since: float) -> list:
        return [result for at, result in list(self.results) if at >= since]

    def statuses_since(self, since: float) -> list[tuple[float, messages.Status]]:
        return [(at, status) for at, status in list(self.statuses) if at >= since]


def watch(port: int, robot_id: str) -> tuple[BridgeLink, Everything]:
    everything = Everything()
    config = zenoh.Config.from_json5(json.dumps(zenoh_config("client", port)))
    return BridgeLink(config, robot_id, listeners=(everything,)), everything


def smooth_move(q0, q1, duration: float, dt: float = 0.01) -> JointTrajectory:
    """A rest-to-rest cosine move from q0 to q1 lasting ``duration``, exactly at rest at its end."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    phase, d = np.pi * t / duration, q1 - q0
    velocities = np.outer(np.sin(phase) * np.pi / (2 * duration), d)
    velocities[-1] = 0.0
    return JointTrajectory(ARM_NAMES, t, q0 + np.outer((1 - np.cos(phase)) / 2, d), velocities,
                           np.outer(np.cos(phase) * (np.pi / duration) ** 2 / 2, d))


ARM_NAMES = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")


def pick_place_from(q, seconds: float = 1.5) -> PickPlaceMotion:
    """Three moves of ``seconds`` each from ``q`` and back (the gripper acts between them)."""
    a, b = q + [0.15, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0], q + [-0.15, 0.05, 0.0, 0.0, 0.0, 0.0, 0.0]
    return PickPlaceMotion.from_segments((smooth_move(q, a, seconds), smooth_move(a, b, seconds),
                                          smooth_move(b, q, seconds)))


def no_nan(result) -> bool:
    return result.final_position is None or bool(np.all(np.isfinite(result.final_position)))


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


def _back_after(everything: Everything, since: float) -> tuple[float, messages.Status] | None:
    """The first status out of fault that arrived after ``since``."""
    return next(((at, s) for at, s in everything.statuses_since(since) if s.state != "fault"), None)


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
    back = _back_after(everything, window_end - 0.1)
    assert back is not None and back[1].state in ("idle", "holding") and back[0] - window_end <= BACK_WITHIN_S, back
    assert recovered - window_end <= BACK_WITHIN_S + 0.5
    figure("status out of fault after the state came back (s)", f"{back[0] - window_end:.2f}")
    figure("recover() returned after the state came back (s)", f"{recovered - window_end:.2f}")
    # and the robot goes on: the next command succeeds
    q = client.arm_position()
    assert client.follow(smooth_move(q, q + [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.8))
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
            watcher.keys.trajectory, messages.encode_trajectory(request_id, smooth_move(q, q + [0.2, 0, 0, 0, 0, 0, 0],
                                                                                       3.5)), 2.0))
        assert answer.ok, answer
        arrived = watcher.wait_for_result(request_id, 10.0)
        _, window_end = faulty.stale_windows[-1]
        result = arrived.message
        assert result.outcome == "succeeded" and result.final_position is not None and no_nan(result), result
        faults = [s for _, s in seen.statuses_since(arrived.at - 4.0) if s.state == "fault"]
        assert faults and faults[0].fault_kind == "transient" and "not publishing" in faults[0].detail, faults
        back = _back_after(seen, window_end - 0.1)
        assert back is not None and back[0] - window_end <= BACK_WITHIN_S, back
        assert watcher.wait_until(lambda: watcher.latest_status().message.state == "idle", 2.0)
    finally:
        watcher.close()


def test_a_result_that_cannot_be_measured_says_so_and_never_carries_nan(healthy):
    faulty, bridge, client, everything = healthy
    started = time.monotonic()
    faulty.stale_states_during_next("follow", after_s=0.6, for_s=FINAL_STATE_WAIT_S + 2.5)
    with pytest.raises(StaleFrameError):  # a robot fault (an evaluation hands the start back), not the motion's
        client.follow(smooth_move(client.arm_position(), client.arm_position() + [0.1, 0, 0, 0, 0, 0, 0], 1.0))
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
    assert bridge.state == "fault" and bridge.fault.kind == "operator"  # nothing clears it by itself
    status = everything.statuses[-1][1]
    assert status.state == "fault" and status.fault_kind == "operator" and "release it" in status.detail
    with pytest.raises(DriverError, match="e-stop pressed"):  # commands are refused, saying why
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
    assert client.follow(smooth_move(q, q + [0.05, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 0.5))


# -- through the ROS chain -----------------------------------------------------------------------


@pytest.fixture
def ros_chain(tmp_path):
    """rosmaster, the Baxter stand-in in real time and ``lfp bridge --backend baxter`` (as
    tests/integration/test_baxter_chain.py starts them); yields the stand-in, the client and a watcher."""
    from lfp_baxter.drivers.baxter_ros.processes import ros_environment, rosmaster, start_stand_in, stop_process
    from lfp_baxter.drivers.zenoh_remote.bridge.process import start_bridge, stop_bridge

    with rosmaster() as master, open(tmp_path / "stand_in.log", "w") as log:
        stand_in = start_stand_in(master, "--realtime-factor", "1", log=log)
        port, bridge = free_port(), None
        try:
            bridge = start_bridge(port, "rostransient", "--backend", "baxter", env=ros_environment(master))
            client = ZenohHardware(ZenohLink(robot_id="rostransient", endpoint=f"tcp/127.0.0.1:{port}",
                                             connect_timeout_s=30.0, transient_timeout_s=30.0))
            client.open()
            watcher, everything = watch(port, "rostransient")
            try:
                yield stand_in, client, everything, watcher, f"zenoh://127.0.0.1:{port}/rostransient"
            finally:
                watcher.close()
                client.close()
        finally:
            if bridge is not None:
                stop_bridge(bridge)
            stop_process(stand_in)


@pytest.mark.slow
def test_joint_states_dropped_mid_carry_through_ros_and_the_chain_recovers_by_itself(ros_chain):
    from lfp_baxter.drivers.baxter_ros.processes import tell

    stand_in, client, everything, _, _ = ros_chain
    seconds, dropped_for = 1.5, 3.0
    dropped = {}

    def robot_side():
        """Once the pick_place executes: its carry begins after segment 1 and the gripper's close."""
        deadline = time.monotonic() + 30.0
        while time.monotonic() < deadline and not any(s.state == "executing" for _, s in everything.statuses_since(started)):
            time.sleep(0.01)
        time.sleep(seconds + 1.0)  # into the carry
        tell(stand_in, "drop:joint_states")
        dropped["at"] = time.monotonic()
        time.sleep(dropped_for)
        tell(stand_in, "restore:joint_states")
        dropped["back"] = time.monotonic()

    helper = threading.Thread(target=robot_side, daemon=True)
    started = time.monotonic()
    helper.start()
    with pytest.raises(DriverError) as failure:  # no state mid-carry: this pick_place fails, saying why
        client.pick_place(pick_place_from(client.arm_position(), seconds))
    figure("ROS chain: the client's error", f"{type(failure.value).__name__}: {failure.value}")
    client.recover()  # no restart, nobody at the robot
    recovered = time.monotonic()
    helper.join(timeout=10)
    assert "back" in dropped
    results = everything.results_since(started)
    assert len(results) == 1 and no_nan(results[0]) and results[0].outcome != "succeeded", results
    figure("ROS chain: the pick_place's result", f"{results[0].outcome}: {results[0].error}")
    assert not everything.malformed
    faults = [s for _, s in everything.statuses_since(started) if s.state == "fault"]
    assert faults and all(s.fault_kind == "transient" for s in faults), faults
    back = _back_after(everything, dropped["back"])
    assert back is not None and back[0] - dropped["back"] <= BACK_WITHIN_S, back
    figure("ROS chain: status out of fault after restore:joint_states (s)", f"{back[0] - dropped['back']:.2f}")
    figure("ROS chain: recover() returned after restore:joint_states (s)", f"{recovered - dropped['back']:.2f}")
    q = client.arm_position()
    assert client.follow(smooth_move(q, q + [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0))


class CarryWatch(LinkListener):
    """Calls ``then`` (once, on its own thread) when a carry begins: within one execution, the arm
    moved, came to rest (the grasp: the gripper closes) and moves again."""

    def __init__(self, then) -> None:
        self.then, self.fired, self._phase, self._rest_since = then, False, 0, None
        self._executing = False

    def on_status(self, arrived) -> None:
        executing = arrived.message.state == "executing"
        if executing != self._executing:
            self._executing, self._phase = executing, 0

    def on_joint_state(self, arrived) -> None:
        if self.fired or not self._executing:
            return
        state = arrived.message
        velocity = state.velocity[[state.names.index(name) for name in ARM_NAMES]]
        moving = float(np.abs(velocity).max()) > 0.05
        if self._phase == 0 and moving:
            self._phase = 1
        elif self._phase == 1 and not moving:
            self._phase, self._rest_since = 2, arrived.at
        elif self._phase == 2 and moving:
            if arrived.at - self._rest_since >= 0.2:  # the gripper's close, not a slow turn
                self.fired = True
                threading.Thread(target=self.then, daemon=True).start()
            else:
                self._phase = 1


@pytest.mark.slow
def test_an_evaluation_through_ros_runs_every_start_though_joint_states_drop_mid_carry(ros_chain):
    """What the independent check saw, end to end: joint states gone for 3 s in a carry; the
    evaluation goes on through every start, nobody restarting anything."""
    from pathlib import Path

    import torch

    from lfp_baxter.drivers.baxter_ros.processes import tell
    from lfp_baxter.drivers.registry import open_driver
    from lfp_baxter.lfp.evaluation.evaluate import evaluate
    from lfp_baxter.lfp.policy.config import PolicyConfig
    from lfp_baxter.lfp.runtime.fleet import CheckpointPolicy
    from lfp_baxter.lfp.tasks.catalogue import get_task

    stand_in, _, everything, watcher, url = ros_chain
    task = get_task("pushpull")
    starts = task.starts[:2]
    policy = CheckpointPolicy(Path(__file__).resolve().parents[2] / "docs" / "results" / "models", "single",
                              PolicyConfig(recovery="none"))
    dropped = {}

    def drop_for_3_s():
        time.sleep(0.3)
        tell(stand_in, "drop:joint_states")
        dropped["at"] = time.monotonic()
        time.sleep(3.0)
        tell(stand_in, "restore:joint_states")
        dropped["back"] = time.monotonic()

    carry = CarryWatch(drop_for_3_s)
    watcher.add_listener(carry)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with open_driver(url) as driver:
            results = evaluate(driver, policy(driver, task), task, starts, 50, progress=False)
        watcher.remove_listener(carry)
        with open_driver("sim") as driver:
            direct = evaluate(driver, policy(driver, task), task, starts[1:], 50, progress=False)
    finally:
        torch.set_num_threads(threads)
    assert "back" in dropped, "no carry seen"
    assert len(results) == len(starts), results  # every start run: the robot side recovered by itself
    first = results[0]  # failed as a robot fault, or handed back and run again (lfp.evaluation.evaluate)
    assert first.error is None or first.error.startswith("StaleFrameError"), first.error
    assert results[1].error is None and (results[1].success, results[1].visited) == (direct[0].success,
                                                                                       direct[0].visited)
    faults = [s for at, s in list(everything.statuses) if s.state == "fault" and at >= dropped["at"]]
    assert faults and all(s.fault_kind == "transient" for s in faults), faults
