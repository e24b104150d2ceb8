"""The Zenoh-remote driver against ``lfp bridge --backend sim``: real Zenoh sessions on loopback,
the bridge a separate process (so it can be killed), the client the same driver interface the
learning side uses in-process."""

import signal
import threading
import time

import numpy as np
import pytest
import torch

from lfp_baxter.core.errors import (
    CommandRefusedError,
    DriverError,
    NotConnectedError,
    StaleFrameError,
)
from lfp_baxter.drivers.registry import open_driver
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.zenoh_remote.client.frames import FramesSeen
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port, start_bridge, stop_bridge
from lfp_baxter.lfp.evaluation.evaluate import evaluate
from lfp_baxter.core.grid import Action, Cell
from lfp_baxter.lfp.policy.action_selection import ActionPredictors, LfPPolicy
from lfp_baxter.lfp.prednet import PredNet, PredNetConfig
from lfp_baxter.lfp.tasks.catalogue import get_task
from lfp_baxter.lfp.observation.grid_view import GridView, darkest_cell


@pytest.fixture(scope="module")
def bridge():
    port = free_port()
    proc = start_bridge(port, "remote1", "--realtime-factor", "0")  # as fast as the sim runs
    yield f"zenoh://127.0.0.1:{port}/remote1"
    stop_bridge(proc)


@pytest.fixture(scope="module")
def remote(bridge):
    with open_driver(bridge) as driver:
        yield driver


def test_the_remote_robot_observes_and_acts_like_the_sim(remote):
    remote.reset_puck(Cell(7, 4))
    view = GridView.from_camera(remote.describe()["camera"], 36, 60)
    before = remote.observe()
    assert before.image.shape == (480, 640, 3) and before.raw_image is not None
    assert darkest_cell(view(before.image)) == Cell(7, 4)
    outcome = remote.perform(Action.UP)
    assert outcome.moved and outcome.cell == Cell(7, 5) and remote.puck_cell == Cell(7, 5)
    # one pick_place message per move (protocol v2): the bridge's report comes back in the detail
    move = outcome.detail["attempts"][-1]
    assert move["gripper_closed_on_puck"] is True
    # the bridge's clock: the whole motion, then the puck settles (at most 0.6 s)
    assert move["trajectory_s"] - 1e-9 <= move["hardware_s"] <= move["trajectory_s"] + 0.61
    after = remote.observe()
    assert darkest_cell(view(after.image)) == Cell(7, 5)  # the puck really moved, seen by the camera
    remote.reset_puck(Cell(0, 0))
    blocked = remote.perform(Action.LEFT)  # off the grid: nothing moves, nothing is sent
    assert not blocked.moved and blocked.cell == Cell(0, 0)


def _policies(view):
    torch.manual_seed(0)
    config = PredNetConfig(channels=3, height=36, width=60, stack_sizes=(3, 4, 8), r_stack_sizes=(3, 4, 8))
    actions = ActionPredictors([PredNet(config).eval() for _ in range(4)])
    return LfPPolicy(PredNet(config).eval(), actions, view, mode="sequence")


def test_the_same_trajectories_through_the_bridge_as_in_process(remote):
    """Untrained but seeded networks: arbitrary, deterministic choices that any image difference
    between the two paths would change."""
    task, starts = get_task("movetopos"), [Cell(2, 1), Cell(12, 7), Cell(6, 3)]
    view = GridView.from_camera(remote.describe()["camera"], 36, 60)
    through_bridge = evaluate(remote, _policies(view), task, starts, max_steps=4, progress=False)
    with open_driver("sim") as local:
        in_process = evaluate(local, _policies(view), task, starts, max_steps=4, progress=False)
    assert [r.visited for r in through_bridge] == [r.visited for r in in_process]
    assert any(len(set(r.visited)) > 1 for r in in_process)  # the arm moved the puck


def test_a_bad_trajectory_is_refused_and_the_driver_stays_active(remote):
    q = remote.arm_positions()
    names = remote.hardware.arm_joint_names
    far = JointTrajectory(names, np.array([0.0, 1.0]), np.array([q + 0.3, q + 0.3]), np.zeros((2, 7)), np.zeros((2, 7)))
    with pytest.raises(CommandRefusedError, match="trajectory starts 0.300 rad"):  # the client checks first
        remote.send_joint_trajectory(far)
    assert remote.state.value == "active"
    # past the client's own checks (the hardware directly), the bridge refuses it too
    with pytest.raises(CommandRefusedError, match="refused by the bridge"):
        remote.hardware.follow(far)
    remote.read_joint_state()


def test_no_bridge_is_a_clear_error_not_a_hang():
    start = time.monotonic()
    with pytest.raises(NotConnectedError, match="no bridge for robot 'nobody'"):
        open_driver(f"zenoh://127.0.0.1:{free_port()}/nobody").connect()
    assert time.monotonic() - start < 10


def test_a_killed_bridge_is_noticed_within_a_second_and_a_restarted_one_serves_again():
    port, robot_id = free_port(), "killed1"
    proc = start_bridge(port, robot_id, "--realtime-factor", "1.0")
    try:
        driver = open_driver(f"zenoh://127.0.0.1:{port}/{robot_id}").connect()
        q = driver.arm_positions()
        times = np.linspace(0.0, 4.0, 201)
        swing = q + np.outer(np.sin(np.pi * times / 4.0) ** 2, [-0.3, 0, 0, 0, 0, 0, 0])  # outward: inside the safety envelope
        trajectory = JointTrajectory(driver.hardware.arm_joint_names, times, swing, np.gradient(swing, times, axis=0),
                                     np.zeros_like(swing))
        failure = {}

        def run():
            try:
                driver.send_joint_trajectory(trajectory)
            except DriverError as error:
                failure["error"], failure["at"] = error, time.monotonic()

        runner = threading.Thread(target=run)
        runner.start()
        time.sleep(1.0)
        proc.kill()
        killed = time.monotonic()
        runner.join(10)
        assert "error" in failure, "the client did not notice the bridge dying"
        assert failure["at"] - killed < 1.0, failure["at"] - killed
        assert driver.state.value == "error"
        proc = start_bridge(port, robot_id, "--realtime-factor", "0")
        driver.reconnect(timeout_s=30)
        assert driver.state.value == "active"
        driver.reset_puck(Cell(3, 3))
        assert driver.observe().image.shape == (480, 640, 3)
        driver.close()
    finally:
        stop_bridge(proc)


def test_a_frame_older_than_the_set_age_is_refused(remote, monkeypatch):
    hardware = remote.hardware
    assert hardware.camera_frame(max_age_s=0.5).image.shape == (480, 640, 3)
    bridge_clock = hardware.clock
    # As if the bridge's camera had stopped 2 s ago: its latest frame is 2 s behind the bridge's clock.
    monkeypatch.setattr(hardware, "clock", lambda: bridge_clock() + 2.0)
    with pytest.raises(StaleFrameError, match=r"camera frame is 2\.\d+ s old \(at most 0.5 s"):
        hardware.camera_frame(max_age_s=0.5)
    with pytest.raises(StaleFrameError, match="camera frame is 2"):  # the driver's look refuses it too
        remote.observe()
    monkeypatch.undo()
    remote.recover()


def test_a_frozen_bridge_gives_a_clear_error_not_a_hang():
    port, robot_id = free_port(), "frozen1"
    proc = start_bridge(port, robot_id, "--realtime-factor", "0")
    try:
        driver = open_driver(f"zenoh://127.0.0.1:{port}/{robot_id}").connect()
        proc.send_signal(signal.SIGSTOP)  # alive (its socket open) but answering nothing
        start = time.monotonic()
        with pytest.raises(DriverError, match="no reply from the bridge|no joint state"):
            driver.observe()
        assert time.monotonic() - start < 2.0
        proc.send_signal(signal.SIGCONT)
        driver.reconnect(timeout_s=10)
        assert driver.observe().image.shape == (480, 640, 3)
        driver.close()
    finally:
        proc.send_signal(signal.SIGCONT)
        stop_bridge(proc)


def test_an_observation_reuses_the_cameras_latest_frame_until_something_is_sent(remote):
    remote.reset_puck(Cell(5, 5))
    fetched = []
    hardware = remote.hardware
    real = hardware.query  # counted: the camera queries that go out over the wire
    hardware.query = lambda key, *a, **k: (key == hardware.keys.camera and fetched.append(1)) or real(key, *a, **k)
    try:
        first, second = remote.observe(), remote.observe()  # the robot's clock has not moved: one frame
        assert len(fetched) == 1 and np.array_equal(first.image, second.image)
        second.image[:] = 0  # a caller's copy: the kept observation is not touched
        fetched.clear()
        remote.perform(Action.RIGHT)  # commands: the look after the move fetches a new frame ...
        assert len(fetched) == 1
        after = remote.observe()  # ... which is the camera's latest for the policy's look
        assert len(fetched) == 1 and not np.array_equal(after.image, first.image)
        remote.reset_puck(Cell(5, 5))  # a command again: the next look fetches
        assert np.array_equal(remote.observe().image, first.image) and len(fetched) == 2
    finally:
        hardware.query = real



def test_the_same_image_with_the_arm_where_it_was_is_no_stale_frame():
    # A deterministic simulation renders a puck carried away and put back where it was (the arm
    # at the same retract) to the same bytes: that is the camera's now. The same bytes with the
    # arm elsewhere are an old frame re-stamped.
    from lfp_baxter.core.types import JointState
    from lfp_baxter.robots.description import load_robot

    names = load_robot("baxter").arm_joints  # what a Baxter bridge's client checks against
    frames = FramesSeen(names)  # what ZenohHardware checks each frame it fetches against
    image = np.zeros((4, 4, 3), dtype=np.uint8)
    here = JointState(names, np.zeros(len(names)), np.zeros(len(names)), 0.0)
    frames.check_new(image, 1.0, here)
    frames.check_new(image, 2.0, here)  # carried away and back: no error
    moved = JointState(names, np.full(len(names), 0.05), np.zeros(len(names)), 0.0)
    frames.check_new(image, 2.0, moved)  # the very frame again: the state read with it may lag
    with pytest.raises(StaleFrameError, match="re-stamped"):
        frames.check_new(image, 3.0, moved)
    with pytest.raises(StaleFrameError, match="went backwards"):
        frames.check_new(np.ones((4, 4, 3), dtype=np.uint8), 0.5, here)
