"""The simulation bridge over real Zenoh sessions on loopback, driven by a raw Zenoh client.

The client here is the stack's one Zenoh client, ``BridgeLink`` (as the conformance kit's
``ProbeLink``, which keeps all that arrives), sending messages built with the protocol's modules
(``lfp_baxter.drivers.zenoh_remote.wire.messages`` and its neighbours), not the Zenoh driver, so
what is tested is the wire. What no client sends (malformed heartbeats, the fuzzer's batches of
queries, each counted for exactly one reply) goes out on a raw Zenoh session.
Measured figures (joint-state rate, fuzz throughput, watchdog reaction) are printed: run with -s.
"""

from __future__ import annotations

import json
import math
import os
import signal
import struct
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
import zenoh

from lfp_baxter.drivers.driver_interface import Lifecycle
from lfp_baxter.drivers.hardware import CameraFrame, Hardware
from lfp_baxter.core.errors import DriverError, NotConnectedError, NotServedError
from lfp_baxter.drivers.grid_arm.motion.joint_planning import plan_through_waypoints
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver
from lfp_baxter.core.types import GripperCommand, JointTrajectory
from lfp_baxter.drivers.zenoh_remote.wire import framing, messages
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.client.hardware import ZenohHardware
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import STREAMS
from lfp_baxter.drivers.zenoh_remote.conformance.probe import ProbeLink
from lfp_baxter.drivers.zenoh_remote.wire.safety import check_trajectory_command
from lfp_baxter.core.grid import Cell

ROOT = Path(__file__).resolve().parents[3]
ROBOT = "baxter"
OTHER = "baxter_b"
STATE_HISTORY = 100_000  # joint states a Peer keeps: the whole module at 50 Hz
ARM = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")


def figure(name: str, value) -> None:
    print(f"\nFIGURE {name}: {value}")


def client_config(*ports: int) -> dict:
    config = zenoh_config("client", ports[0])
    config["connect"]["endpoints"] = [f"tcp/127.0.0.1:{port}" for port in ports]
    return config


class Peer:
    """One robot as a client sees it, through the one Zenoh client: a ``BridgeLink`` (as the
    conformance kit's ``ProbeLink``, which keeps every state, status and result that arrives),
    with the tests' shorthands. Heartbeats every 50 ms while on (the driver's are every 100 ms;
    faster is allowed)."""

    def __init__(self, ports: tuple[int, ...], robot_id: str) -> None:
        config = zenoh.Config.from_json5(json.dumps(client_config(*ports)))
        self.link = ProbeLink(config, robot_id, heartbeat_period_s=0.05, history=STATE_HISTORY)
        self.keys = self.link.keys

    def close(self) -> None:
        self.link.close()

    def heartbeats(self, on: bool) -> None:
        self.link.heartbeats.on() if on else self.link.heartbeats.off()

    def malformed(self) -> list[str]:
        """The publications that did not decode (the first of each stream)."""
        return [error for stream in STREAMS if (error := self.link.malformed(stream))]

    # queries
    def query(self, name: str, payload: bytes | None, timeout: float = 2.0) -> bytes:
        return self.link.query(getattr(self.keys, name), payload, timeout, require_alive=False)

    def ask(self, name: str, payload: bytes | None, decoder=messages.decode_reply, timeout: float = 2.0):
        return decoder(self.query(name, payload, timeout))

    def send(self, trajectory: JointTrajectory, request_id: str | None = None):
        request_id = request_id or messages.new_request_id()
        return request_id, self.ask("trajectory", messages.encode_trajectory(request_id, trajectory),
                                    messages.decode_trajectory_answer)

    def wait_result(self, request_id: str, timeout: float = 10.0):
        """(arrival, result) of the first result for ``request_id``."""
        return self.link.wait_for_result(request_id, timeout)

    def wait_status(self, state: str, timeout: float = 3.0) -> messages.Status:
        def reached():
            latest = self.link.latest_status()
            return latest.message if latest is not None and latest.message.state == state else None

        status = self.link.wait_until(reached, timeout)
        assert status is not None, f"status {self.latest_status()}, not {state}"
        return status

    def latest_status(self) -> messages.Status | None:
        latest = self.link.latest_status()
        return None if latest is None else latest.message

    def states_between(self, start: float, end: float):
        return self.link.states_since(start, end)

    def alive(self) -> bool:
        return self.link.alive

    def wait_alive(self, timeout: float = 10.0) -> None:
        up = self.link.wait_until(lambda: self.link.alive and self.link.latest_state(), timeout)
        assert up, f"bridge {self.keys.robot_id} not up"

    def wait_gone(self, timeout: float = 2.0) -> bool:
        """Has the token gone within ``timeout``?"""
        return bool(self.link.wait_until(lambda: not self.link.alive, timeout))


# -- fixtures ----------------------------------------------------------------------------------


def serve(driver, realtime_factor: float = 0.0, **options) -> Bridge:
    """A bridge over a connected sim driver's own hardware: the test keeps the driver for the
    sim's truth and hooks while the bridge serves the physics and the camera."""
    driver.hardware.realtime_factor = realtime_factor
    return Bridge(driver.hardware, **options)


@pytest.fixture(scope="module")
def driver():
    with MujocoSimDriver() as d:
        yield d


@pytest.fixture(scope="module")
def bridge(driver):
    with serve(driver, robot_id=ROBOT, port=free_port(), realtime_factor=1.0) as b:
        yield b


@pytest.fixture(scope="module")
def session(bridge):
    """A raw Zenoh session to the bridge: for what no client sends (malformed heartbeats, the fuzzer)."""
    s = zenoh.open(zenoh.Config.from_json5(json.dumps(client_config(_port(bridge)))))
    yield s
    s.close()


@pytest.fixture(scope="module")
def raw_heartbeats(session):
    publisher = session.declare_publisher(Keys(ROBOT).heartbeat)
    yield publisher
    publisher.undeclare()


@pytest.fixture(scope="module")
def robot(bridge):
    peer = Peer((_port(bridge),), ROBOT)
    peer.wait_alive()
    yield peer
    peer.close()


@pytest.fixture
def beating(robot, bridge):
    """Heartbeats on, the bridge idle or holding (not executing) at the start of the test."""
    robot.heartbeats(True)
    time.sleep(0.12)
    assert bridge.state in ("idle", "holding"), bridge.state
    yield robot
    robot.heartbeats(True)


def _port(bridge: Bridge) -> int:
    return int(bridge.zenoh_config["listen"]["endpoints"][0].rsplit(":", 1)[1])


# -- trajectories ------------------------------------------------------------------------------


def planned_move(driver, delta) -> JointTrajectory:
    """A ruckig move (the client's kind) from where the arm is, by ``delta`` rad."""
    q0 = driver.arm_positions()
    return plan_through_waypoints([q0, q0 + np.asarray(delta, dtype=float)], driver.limits).trajectory


def smooth_move(q0, q1, duration: float, dt: float = 0.01) -> JointTrajectory:
    """A rest-to-rest cosine move from q0 to q1 lasting ``duration``."""
    q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
    t = np.linspace(0.0, duration, int(round(duration / dt)) + 1)
    phase = np.pi * t / duration
    d = q1 - q0
    return JointTrajectory(
        joint_names=ARM,
        times=t,
        positions=q0 + np.outer((1 - np.cos(phase)) / 2, d),
        velocities=np.outer(np.sin(phase) * np.pi / (2 * duration), d),
        accelerations=np.outer(np.cos(phase) * (np.pi / duration) ** 2 / 2, d),
    )


DELTA = np.array([-0.25, -0.1, 0.0, 0.0, 0.0, 0.0, 0.0])  # outward and up: clear of the table and the body (the safety envelope)


# -- presence and streams ----------------------------------------------------------------------


def test_liveliness_token_is_visible(robot, session):
    assert robot.alive() and robot.link.seen.first_alive is not None
    seen = []  # and on a raw session: the token is on the robot's alive key, and only there
    sub = session.liveliness().declare_subscriber(robot.keys.alive, lambda s: seen.append(str(s.key_expr)),
                                                  history=True)
    deadline = time.monotonic() + 2.0
    while not seen and time.monotonic() < deadline:
        time.sleep(0.01)
    sub.undeclare()
    assert seen == [robot.keys.alive]


def test_joint_states_stream_and_decode(robot, driver):
    start = time.monotonic()
    time.sleep(1.0)
    states = robot.states_between(start, start + 1.0)
    rate = len(states) / 1.0
    figure("joint_state rate (Hz, 1 s window, idle)", f"{rate:.1f}")
    assert rate >= 20
    assert not robot.malformed()
    _, last = states[-1]
    assert set(driver.scene.arm_joints) <= set(last.names)
    np.testing.assert_allclose(last.select(driver.scene.arm_joints), driver.arm_positions(), atol=1e-9)
    gaps = np.diff([t for t, _ in states])
    figure("joint_state largest gap (ms)", f"{gaps.max() * 1000:.1f}")


def test_status_is_published_at_least_every_second(robot):
    start = time.monotonic()
    time.sleep(1.2)
    recent = [s for _, s in robot.link.statuses_since(start)]
    assert len(recent) >= 2
    assert recent[-1].state in ("idle", "holding")


def test_a_client_learns_the_bridges_robot_from_its_status(robot, bridge):
    """A Baxter bridge's status says nothing of its robot (as before the field): the client
    reads Baxter, and plans with Baxter's arm."""
    start = time.monotonic()
    time.sleep(0.6)
    assert {s.robot for _, s in robot.link.statuses_since(start)} == {"baxter"}
    client = ZenohHardware(ZenohLink(robot_id=ROBOT, endpoint=f"tcp/127.0.0.1:{_port(bridge)}"))
    with pytest.raises(NotConnectedError, match="says which robot it serves"):
        client.arm_joint_names
    client.open()
    try:
        assert client.robot.name == "baxter" and client.arm_joint_names == bridge.hardware.arm_joint_names
    finally:
        client.close()


def test_a_bridge_says_its_robot_and_a_client_without_it_is_told_so(driver, tmp_path):
    from tests.support.faulty_robots import Delegating
    from tests.support.moved_robot import moved_baxter

    elsewhere = moved_baxter(tmp_path, (0.1, 0.0, 0.0), name="baxter_elsewhere")

    class Elsewhere(Delegating):  # the sim's Baxter, said to be a robot of another catalogue
        robot = property(lambda self: elsewhere)

    port = free_port()
    with Bridge(Elsewhere(driver.hardware), robot_id="elsewhere", port=port, envelope=None) as served:
        assert served.robot_name == "baxter_elsewhere"
        peer = Peer((port,), "elsewhere")
        try:
            peer.wait_alive()
            start = time.monotonic()
            time.sleep(0.6)
            assert {s.robot for _, s in peer.link.statuses_since(start)} == {"baxter_elsewhere"}
        finally:
            peer.close()
        client = ZenohHardware(ZenohLink(robot_id="elsewhere", endpoint=f"tcp/127.0.0.1:{port}"))
        try:
            with pytest.raises(DriverError, match="serves the robot 'baxter_elsewhere', which this client's catalogue "
                                                  "\\(robots/\\) lacks \\(it holds: .*baxter"):
                client.open()
        finally:
            client.close()


def test_camera_frame_is_the_raw_camera_image(robot, bridge, driver):
    frame = robot.ask("camera", messages.encode_frame_request(), messages.decode_frame_answer)
    assert isinstance(frame, messages.Frame), frame
    cam = driver.workspace.camera
    assert frame.image.shape == (cam.height, cam.width, 3) and frame.image.dtype == np.uint8
    assert frame.stamp == pytest.approx(float(driver.data.time))
    # The camera's frame, arm and all (arm removal is the client's job).
    raw = driver.render("camera")
    np.testing.assert_array_equal(frame.image, raw)


def test_simulation_queries(robot, driver, beating):
    scene = robot.ask("sim_empty_scene", messages.encode_empty_scene_request(), messages.decode_empty_scene_answer, 10.0)
    cam = driver.workspace.camera
    assert scene.grid_image.shape == scene.background.shape == (cam.height, cam.width, 3)
    rest = driver.planner.retract_pose(Cell(3, 4))  # where the client's planner puts the arm
    reply = robot.ask("sim_reset_puck", messages.encode_reset_puck(Cell(3, 4), rest), timeout=10.0)
    assert reply.ok and reply.error is None
    assert driver.true_puck_cell()[0] == Cell(3, 4)
    np.testing.assert_allclose(driver.arm_positions(), rest, atol=1e-9)
    past = rest + [5.0, 0, 0, 0, 0, 0, 0]
    refused = robot.ask("sim_reset_puck", messages.encode_reset_puck(Cell(3, 4), past), timeout=10.0)
    assert not refused.ok and "right_s0" in refused.error
    off = robot.ask("sim_reset_puck", messages.encode_reset_puck(Cell(15, 4)), timeout=10.0)
    assert not off.ok and "15" in off.error
    assert robot.ask("gripper", messages.encode_gripper(GripperCommand(1.0))).ok


# -- trajectories ------------------------------------------------------------------------------


def test_follow_paces_to_the_wall_clock_and_stops_when_asked(driver, bridge):
    """MujocoHardware.follow with keep_going, as the bridge's executor runs it."""
    hardware = bridge.hardware
    assert hardware.realtime_factor == 1.0 and hardware.check_every_s == 0.02
    q = driver.arm_positions()
    there = smooth_move(q, q + [0.1, 0, 0, 0.05, 0, 0, 0], 0.4)
    calls = []
    wall = time.monotonic()
    assert hardware.follow(there, lambda: calls.append(driver.data.time) or True)
    wall = time.monotonic() - wall
    assert 0.38 <= wall < 1.5  # simulated time ran no faster than wall time
    steps = math.ceil(0.4 / driver.scene.model.opt.timestep) + 1
    assert len(calls) == math.ceil(steps / 5)  # every 0.02 s of simulated time (5 steps)
    np.testing.assert_allclose(np.diff(calls), 0.02, atol=1e-9)
    np.testing.assert_allclose(driver.arm_positions(), there.positions[-1], atol=0.02)

    back = smooth_move(driver.arm_positions(), q, 0.4)
    answers = iter([True] * 5 + [False])
    start = driver.data.time
    assert not hardware.follow(back, lambda: next(answers))
    assert driver.data.time - start >= 5 * 0.02 - 1e-9
    assert np.abs(driver.data.qvel[driver.scene.arm_dof_adr]).max() < 1e-2  # held, at rest
    assert not np.allclose(driver.arm_positions(), q, atol=0.01)  # stopped on the way back
    # back where the other tests expect the arm: at rest, where it started
    assert hardware.follow(smooth_move(driver.arm_positions(), q, 0.3), lambda: True)


def test_valid_trajectory_succeeds_and_ends_at_its_last_point(robot, driver, beating):
    trajectory = planned_move(driver, DELTA)
    sent = time.monotonic()
    request_id, reply = robot.send(trajectory)
    latency = time.monotonic() - sent
    assert reply == messages.TrajectoryReply(request_id, True, None)
    figure("trajectory reply latency (ms)", f"{latency * 1000:.1f}")
    assert latency < 0.1
    assert robot.wait_status("executing").detail == request_id
    arrived, result = robot.wait_result(request_id, trajectory.duration + 5)
    assert result.outcome == "succeeded" and result.error is None
    assert result.joint_names == driver.scene.arm_joints
    np.testing.assert_allclose(result.final_position, trajectory.positions[-1], atol=0.02)
    np.testing.assert_allclose(driver.arm_positions(), trajectory.positions[-1], atol=0.02)
    assert robot.wait_status("idle").state == "idle"
    # with realtime_factor 1 the execution took about its duration in wall time
    assert arrived - sent == pytest.approx(trajectory.duration, abs=0.5)


def _body_offset(n: int, j: int, array: str, i: int, joint: int) -> int:
    """Byte offset, in the message body, of value [i, joint] of one of the arrays (§5)."""
    base = {"positions": n, "velocities": n + n * j, "accelerations": n + 2 * n * j}[array]
    return 8 * (base + i * j + joint)


def _with_value(message: bytes, n: int, j: int, array: str, i: int, joint: int, value: float) -> bytes:
    (header_length,) = struct.unpack(">I", message[4:8])
    offset = 8 + header_length + _body_offset(n, j, array, i, joint)
    return message[:offset] + struct.pack("<d", value) + message[offset + 8:]


def _raw(header: dict, body: bytes = b"") -> bytes:
    text = json.dumps(header, separators=(",", ":")).encode()
    return framing.MAGIC + struct.pack(">I", len(text)) + text + body


def test_refusals_say_why_and_move_nothing(robot, driver, bridge, beating, raw_heartbeats):
    q = driver.arm_positions()
    good = planned_move(driver, DELTA)
    n, j = len(good.times), len(good.joint_names)
    good_bytes = messages.encode_trajectory("refusal-test", good)
    limits = driver.limits
    beyond = q.copy()
    beyond[3] = limits.upper[3] + 0.05
    too_fast = smooth_move(q, q + [0.5, 0, 0, 0, 0, 0, 0], 0.1)
    jumped = smooth_move(q + [0.1, 0, 0, 0, 0, 0, 0], q + [0.3, 0, 0, 0, 0, 0, 0], 1.0)
    wrong_joints = JointTrajectory(tuple(reversed(good.joint_names)), good.times, good.positions,
                                   good.velocities, good.accelerations)
    cases = {
        # name: (payload, expected answer kind, words the error must contain)
        "malformed bytes": (b"\x00\x01garbage", messages.Reply, ["magic"]),
        "no payload": (None, messages.Reply, ["truncated"]),
        "wrong version": (_raw({"v": 3, "kind": "trajectory", "id": "x", "joint_names": ["a"], "points": 1}),
                          messages.Reply, ["version 3", "version 2"]),
        "wrong kind": (messages.encode_gripper(GripperCommand(1.0)), messages.Reply, ["expected a 'trajectory'"]),
        "NaN position": (_with_value(good_bytes, n, j, "positions", n // 2, 1, math.nan),
                         messages.TrajectoryReply, ["positions", "not a finite number"]),
        "oversized": (good_bytes + bytes(framing.max_message_bytes("trajectory")), messages.Reply, ["over the limit"]),
        "body length": (good_bytes[:-8], messages.TrajectoryReply, ["body is"]),
        "wrong joints": (messages.encode_trajectory("x", wrong_joints), messages.TrajectoryReply, ["not the arm's joints"]),
        "out of joint limits": (messages.encode_trajectory("x", smooth_move(q, beyond, 3.0)), messages.TrajectoryReply,
                                ["right_e1", "outside its limits"]),
        "too fast": (messages.encode_trajectory("x", too_fast), messages.TrajectoryReply, ["velocity", "right_s0", "allowed"]),
        "discontinuous first point": (messages.encode_trajectory("x", jumped), messages.TrajectoryReply,
                                      ["discontinuous", "right_s0"]),
    }
    for name, (payload, kind, words) in cases.items():
        answer = robot.ask("trajectory", payload, messages.decode_trajectory_answer, timeout=5.0)
        assert isinstance(answer, kind) and not answer.ok, (name, answer)
        for word in words:
            assert word in answer.error, (name, answer.error)
        if kind is messages.TrajectoryReply and name not in ("NaN position", "body length"):
            assert answer.id == "x"
    np.testing.assert_array_equal(driver.arm_positions(), q)  # nothing moved

    robot.heartbeats(False)
    time.sleep(bridge.watchdog_s + 0.1)
    answer = robot.ask("trajectory", good_bytes, messages.decode_trajectory_answer)
    assert not answer.ok and "heartbeat" in answer.error and answer.id == "refusal-test"
    # malformed heartbeats do not feed the watchdog
    for bad in (_raw({"v": 1, "kind": "heartbeat", "client_id": "c", "seq": -1, "stamp": 0.0}),
                _raw({"v": 1, "kind": "heartbeat", "client_id": "c", "seq": 1, "stamp": 0.0}),
                _raw({"v": 3, "kind": "heartbeat", "client_id": "c", "seq": 1, "stamp": 0.0}), b"beat"):
        raw_heartbeats.put(bad)
    time.sleep(0.05)
    answer = robot.ask("trajectory", good_bytes, messages.decode_trajectory_answer)
    assert not answer.ok and "heartbeat" in answer.error
    robot.heartbeats(True)
    time.sleep(0.05)
    # still serving: the same trajectory is accepted now
    request_id, reply = robot.send(good)
    assert reply.ok
    assert robot.wait_result(request_id)[1].outcome == "succeeded"


def test_busy_then_stop_then_a_new_trajectory(robot, driver, beating):
    q = driver.arm_positions()
    long = smooth_move(q, q + DELTA, 2.0)
    first, reply = robot.send(long)
    assert reply.ok
    time.sleep(0.2)
    _, busy = robot.send(planned_move(driver, DELTA))
    assert not busy.ok and busy.error == f"busy: executing trajectory {first}"
    assert not robot.ask("sim_reset_puck", messages.encode_reset_puck(Cell(3, 4))).ok  # the arm is moving
    assert robot.ask("gripper", messages.encode_gripper(GripperCommand(1.0))).ok  # in every state but fault
    sent = time.monotonic()
    assert robot.ask("stop", messages.encode_stop("operator"), timeout=0.5) == messages.Reply(True, None)
    figure("stop reply time while executing (ms)", f"{(time.monotonic() - sent) * 1000:.1f}")
    _, result = robot.wait_result(first)
    assert result.outcome == "stopped" and result.error == "stop requested: operator"
    status = robot.wait_status("holding")
    assert first in status.detail
    stopped_at = driver.arm_positions()
    assert not np.allclose(stopped_at, long.positions[-1], atol=0.02)  # stopped on the way
    np.testing.assert_allclose(result.final_position, stopped_at, atol=1e-9)
    # from holding, a trajectory from where the arm is
    second, reply = robot.send(planned_move(driver, -DELTA / 2))
    assert reply.ok
    assert robot.wait_result(second)[1].outcome == "succeeded"
    robot.wait_status("idle")
    # stopping an idle arm is not an error; a malformed stop still stops, and says what was wrong
    assert robot.ask("stop", messages.encode_stop(""), timeout=0.5).ok
    bad = robot.ask("stop", b"stop!", timeout=0.5)
    assert not bad.ok and "magic" in bad.error and "stopped anyway" in bad.error


def test_watchdog_stops_and_holds_the_arm(robot, driver, bridge, beating):
    assert bridge.hardware.realtime_factor == 1.0
    q = driver.arm_positions()
    trajectory = smooth_move(q, q + [-0.6, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0], 3.0)  # outward: inside the safety envelope
    sent = time.monotonic()
    request_id, reply = robot.send(trajectory)
    assert reply.ok
    time.sleep(1.0)
    moving = robot.states_between(sent, time.monotonic())
    figure("joint_state rate while executing (Hz)", f"{len(moving) / (time.monotonic() - sent):.1f}")
    last_heartbeat = robot.link.heartbeats.off()  # the last one: none is sent after this
    arrived, result = robot.wait_result(request_id, 3.0)
    assert result.outcome == "stopped"
    assert "client heartbeat lost" in result.error
    deadline = last_heartbeat + bridge.watchdog_s
    reaction = arrived - deadline
    figure("watchdog: result after last heartbeat + watchdog (ms)", f"{reaction * 1000:.1f}")
    assert reaction < 0.5
    assert robot.wait_status("holding").detail.startswith(f"trajectory {request_id} stopped")
    time.sleep(0.4)
    # positions stop changing: the first joint state at the held position, and none moves after
    states = robot.states_between(last_heartbeat, time.monotonic())
    positions = np.array([s.select(driver.scene.arm_joints) for _, s in states])
    times = np.array([t for t, _ in states])
    moving = np.flatnonzero(np.abs(np.diff(positions, axis=0)).max(axis=1) > 1e-6)
    still_from = times[moving[-1] + 1] if len(moving) else times[0]
    figure("watchdog: arm still after last heartbeat + watchdog (ms)", f"{(still_from - deadline) * 1000:.1f}")
    assert still_from - deadline < 0.5
    assert times[-1] - still_from > 0.3  # and stays still
    np.testing.assert_allclose(positions[-1], result.final_position, atol=1e-9)
    assert not np.allclose(positions[-1], trajectory.positions[-1], atol=0.05)  # stopped on the way
    # the held arm is at rest: velocities reported near zero
    last = states[-1][1]
    arm_velocity = last.velocity[[last.names.index(name) for name in ARM]]
    assert np.abs(arm_velocity).max() < 0.02


# -- pick_place (protocol v2: one message per action) ------------------------------------------


def plan_pick_place(bridge, driver, target: Cell):
    """A PickPlacePlan from where the puck is to ``target``, made while nothing else uses the sim."""
    with bridge.hardware.lock:
        return driver.planner.plan(driver.arm_positions(), driver.true_puck_cell()[0], target)


def reset_puck(robot, cell: Cell, driver) -> None:
    """The puck into ``cell``, the arm at its retract point (as the client's planner chose it)."""
    rest = driver.planner.retract_pose(cell)
    assert robot.ask("sim_reset_puck", messages.encode_reset_puck(cell, rest), timeout=10.0).ok


def send_pick_place(robot, segments, request_id: str | None = None):
    request_id = request_id or messages.new_request_id()
    return request_id, robot.ask("pick_place", messages.encode_pick_place(request_id, segments),
                                 messages.decode_pick_place_answer)


def wait_pick_place_result(robot, request_id: str, timeout: float = 15.0) -> messages.PickPlaceResult:
    result = robot.wait_result(request_id, timeout).message
    assert isinstance(result, messages.PickPlaceResult), result
    return result


def test_one_pick_place_message_moves_the_puck_and_gets_one_result(robot, driver, bridge, beating):
    reset_puck(robot, Cell(3, 4), driver)
    plan = plan_pick_place(bridge, driver, Cell(4, 4))
    bridge.hardware.realtime_factor = 0.0  # not paced: the point is the outcome, not the timing
    try:
        clock_before = bridge.hardware.clock()
        request_id, reply = send_pick_place(robot, plan.segments())
        assert reply == messages.PickPlaceReply(request_id, True, None)
        result = wait_pick_place_result(robot, request_id)
    finally:
        bridge.hardware.realtime_factor = 1.0
    assert result.outcome == "succeeded" and result.error is None and result.segment == 3
    assert result.closed_on_object is True
    assert result.started == pytest.approx(clock_before, abs=1e-9)
    # the whole motion at once, the gripper acting inside its dwells; then the puck settles
    assert plan.duration - 1e-9 <= result.duration <= plan.duration + bridge.hardware.max_settle_s + 0.01
    np.testing.assert_allclose(result.final_position, plan.segments()[2].positions[-1], atol=0.02)
    time.sleep(0.1)  # a second result would have come by now
    # exactly one result, and it is a pick_place_result (no trajectory_result)
    assert [type(r) for _, r in robot.link.results_for(request_id)] == [messages.PickPlaceResult]
    cell, error = driver.true_puck_cell()
    assert cell == Cell(4, 4) and error < 0.005  # the puck really moved
    assert not driver.holding_puck()
    assert robot.wait_status("idle").state == "idle"


def test_bad_pick_places_are_refused_before_anything_moves(robot, driver, bridge, beating):
    reset_puck(robot, Cell(3, 4), driver)
    to_grasp, carry, retract = plan_pick_place(bridge, driver, Cell(3, 5)).segments()
    q, puck = driver.arm_positions(), driver.puck_position()
    shifted = JointTrajectory(carry.joint_names, carry.times, carry.positions + [0.0, 0.0, 0.05, 0, 0, 0, 0],
                              carry.velocities, carry.accelerations)
    beyond = retract.positions.copy()
    beyond[len(beyond) // 2, 3] = driver.limits.upper[3] + 0.05
    out_of_limits = JointTrajectory(retract.joint_names, retract.times, beyond, retract.velocities,
                                    retract.accelerations)
    cases = {
        "discontinuous": ((to_grasp, shifted, retract), ["segment 2 (carry) starts 0.05 rad", "right_e0"]),
        "out of limits": ((to_grasp, carry, out_of_limits), ["segment 3 (retract)", "right_e1", "outside its limits"]),
        "not from here": ((carry, retract, retract), ["segment 1 (to the grasp)", "discontinuous command"]),
    }
    for name, (segments, words) in cases.items():
        request_id, answer = send_pick_place(robot, segments)
        assert isinstance(answer, messages.PickPlaceReply) and not answer.ok and answer.id == request_id, name
        for word in words:
            assert word in answer.error, (name, answer.error)
    bad_body = messages.encode_pick_place("bad-body", (to_grasp, carry, retract))[:-8]
    answer = robot.ask("pick_place", bad_body, messages.decode_pick_place_answer)
    assert answer.id == "bad-body" and "pick_place body is" in answer.error
    time.sleep(0.1)
    np.testing.assert_array_equal(driver.arm_positions(), q)  # nothing moved
    np.testing.assert_array_equal(driver.puck_position(), puck)
    assert bridge.state in ("idle", "holding")


def _v1(header: dict) -> bytes:
    return _raw({"v": 1, **header})


def test_a_version_1_client_is_refused_in_version_1_saying_why(robot, driver, bridge, beating):
    """§9: every v1 query gets a v1 reply (ok false) naming both versions; nothing moves (a stop still stops)."""
    q = driver.arm_positions()
    trajectory = planned_move(driver, DELTA)
    n = len(trajectory.times)
    v1_trajectory = _v1({"kind": "trajectory", "id": "old-client", "joint_names": list(ARM), "points": n})
    v1_trajectory += body_of(messages.encode_trajectory("x", trajectory))
    for name, payload in (("trajectory", v1_trajectory), ("gripper", _v1({"kind": "gripper", "position": 0.0})),
                          ("camera", _v1({"kind": "frame_request"})), ("stop", _v1({"kind": "stop", "reason": "old"}))):
        answer = robot.query(name, payload)
        header = json.loads(answer[8:8 + struct.unpack(">I", answer[4:8])[0]])
        assert answer[:4] == framing.MAGIC and header["v"] == 1 and header["kind"] == "reply", (name, header)
        assert header["ok"] is False and set(header) == {"v", "kind", "ok", "error"}
        assert header["error"].startswith("protocol version 1 received; this side speaks version 2: version 1 "
                                          "is not supported any more"), header["error"]
        assert name != "stop" or header["error"].endswith("(the arm was stopped anyway)")
    np.testing.assert_array_equal(driver.arm_positions(), q)


def body_of(data: bytes) -> bytes:
    return data[8 + struct.unpack(">I", data[4:8])[0]:]


def test_stop_and_watchdog_interrupt_a_pick_place_naming_the_segment(robot, driver, bridge, beating):
    assert bridge.hardware.realtime_factor == 1.0  # paced: there is time to stop it on the way
    reset_puck(robot, Cell(3, 4), driver)
    plan = plan_pick_place(bridge, driver, Cell(4, 4))
    to_grasp, carry, _ = plan.segments()
    request_id, reply = send_pick_place(robot, plan.segments())
    assert reply.ok
    time.sleep(to_grasp.duration + 0.3 * carry.duration)  # into the carry
    assert robot.ask("stop", messages.encode_stop("operator"), timeout=0.5).ok
    result = wait_pick_place_result(robot, request_id)
    assert (result.outcome, result.segment, result.closed_on_object) == ("stopped", 2, True)
    assert result.error == "stop requested: operator (in segment 2, carry)"
    assert robot.wait_status("holding").detail.startswith(f"pick_place {request_id} stopped")
    assert not np.allclose(result.final_position, carry.positions[-1], atol=0.02)  # stopped on the way

    reset_puck(robot, Cell(3, 4), driver)
    plan = plan_pick_place(bridge, driver, Cell(3, 5))
    request_id, reply = send_pick_place(robot, plan.segments())
    assert reply.ok
    robot.heartbeats(False)  # the watchdog stops it 0.3 s after the last heartbeat, on the way to the grasp
    result = wait_pick_place_result(robot, request_id)
    assert (result.outcome, result.segment, result.closed_on_object) == ("stopped", 1, None)
    assert result.error.startswith("client heartbeat lost") and result.error.endswith("(in segment 1, to the grasp)")
    robot.heartbeats(True)
    reset_puck(robot, Cell(3, 4), driver)


# -- fuzz --------------------------------------------------------------------------------------

JSON_VALUES = [None, True, False, 0, -1, 1.5, 2**70, "", "x" * 5000, [], {}, [1, 2], "1", 1e300]
LITERALS = [b"NaN", b"Infinity", b"-Infinity", b"1e999", b"1" * 40, b"1.0", b'"1"', b"true", b"null"]


def _mutate(rng: np.random.Generator, seed: bytes) -> bytes | None:
    """One mutant of a valid message: bytes, framing, header fields or the trajectory body."""
    data = bytearray(seed)
    op = rng.integers(12)
    if op == 0:  # flip bits
        for _ in range(rng.integers(1, 9)):
            i = rng.integers(len(data))
            data[i] ^= 1 << rng.integers(8)
    elif op == 1:  # overwrite bytes
        for _ in range(rng.integers(1, 9)):
            data[rng.integers(len(data))] = rng.integers(256)
    elif op == 2:  # truncate
        data = data[: rng.integers(len(data))]
    elif op == 3:  # append or insert junk
        junk = rng.bytes(int(rng.integers(1, 64)))
        i = rng.integers(len(data) + 1)
        data[i:i] = junk
    elif op == 4:  # header length field
        data[4:8] = struct.pack(">I", int(rng.choice([0, 1, 7, len(data), len(data) + 1, 2**20 + 1, 2**32 - 1])))
    elif op == 5:  # plain random bytes
        return rng.bytes(int(rng.integers(0, 200)))
    elif op == 6:  # a random magic-prefixed blob
        body = rng.bytes(int(rng.integers(0, 100)))
        return framing.MAGIC + struct.pack(">I", len(body)) + body
    else:  # header-level mutations
        (h,) = struct.unpack(">I", seed[4:8])
        header, body = json.loads(seed[8 : 8 + h]), seed[8 + h :]
        keys = list(header)
        key = keys[rng.integers(len(keys))]
        if op == 7:  # a field's value of the wrong type or out of range
            header[key] = JSON_VALUES[rng.integers(len(JSON_VALUES))]
        elif op == 8:  # missing or unknown field
            if rng.random() < 0.5:
                del header[key]
            else:
                header["extra"] = 1
        elif op == 9:  # a non-finite or overlong literal, a duplicate field, text junk
            text = json.dumps(header).encode()
            choice = rng.integers(3)
            literal = LITERALS[rng.integers(len(LITERALS))]
            if choice == 0:
                text = text.replace(b'"v": 1', b'"v": ' + literal, 1) if rng.random() < 0.3 else \
                    text[:-1] + b', "' + key.encode() + b'": ' + literal + b"}"
            elif choice == 1:
                text = text[:-1] + b', "' + key.encode() + b'": 0}'
            else:
                i = rng.integers(len(text))
                text = text[:i] + rng.bytes(int(rng.integers(1, 4))) + text[i:]
            return framing.MAGIC + struct.pack(">I", len(text)) + text + body
        elif op == 10:  # another kind
            header["kind"] = framing.KINDS[rng.integers(len(framing.KINDS))]
        elif op == 11 and body:  # trajectory body: one value replaced
            values = bytearray(body)
            i = 8 * rng.integers(len(body) // 8)
            values[i:i + 8] = struct.pack("<d", float(rng.choice([math.nan, math.inf, -math.inf, 1e308, -3.5, 0.0,
                                                                  rng.normal() * 4])))
            body = bytes(values)
        return _raw(header, body)
    return bytes(data)


def test_fuzz_leaves_the_bridge_up_and_consistent(robot, driver, bridge, beating, session, raw_heartbeats):
    rng = np.random.default_rng(20240605)
    q = driver.arm_positions()
    trajectory = planned_move(driver, DELTA)
    short = smooth_move(q, q + [0.02, 0, 0, 0, 0, 0, 0], 0.05, 0.01)
    seeds = {
        "trajectory": [messages.encode_trajectory("fuzz-1", trajectory), messages.encode_trajectory("fuzz-2", short)],
        "stop": [messages.encode_stop("fuzz")],
        "gripper": [messages.encode_gripper(GripperCommand(1.0)), messages.encode_gripper(GripperCommand(0.75))],
        "camera": [messages.encode_frame_request()],
        "sim_reset_puck": [messages.encode_reset_puck(Cell(3, 4))],
        "sim_empty_scene": [messages.encode_empty_scene_request()],
    }
    names = list(seeds)
    weights = np.array([0.4, 0.1, 0.15, 0.1, 0.15, 0.1])
    every_kind = [messages.encode_heartbeat(messages.Heartbeat("c", 1, 1.0)), messages.encode_reply(True),
                  messages.encode_status(messages.Status("idle", "", 1.0)), messages.encode_trajectory_reply("x", True)]

    corpus, skipped = [], 0
    total = 10_000
    while len(corpus) < total:
        name = names[rng.choice(len(names), p=weights)]
        pool = seeds[name]
        roll = rng.random()
        if roll < 0.03:
            message = None  # no payload
        elif roll < 0.06:
            message = every_kind[rng.integers(len(every_kind))]  # a valid message of the wrong kind
        else:
            message = _mutate(rng, pool[rng.integers(len(pool))])
        # Keep what must be refused; valid commands (but stops) are tested elsewhere and would
        # move the arm.
        expect_ok = False
        if message is not None:
            try:
                decoded = messages.parse(message)
                valid = framing.decode(message).kind == {"trajectory": "trajectory", "stop": "stop",
                                                   "gripper": "gripper", "camera": "frame_request",
                                                   "sim_reset_puck": "reset_puck",
                                                   "sim_empty_scene": "empty_scene_request"}[name]
            except ProtocolError:
                valid = False
            if valid and name == "trajectory":
                try:
                    check_trajectory_command(decoded.trajectory, driver.limits, q, bridge.start_tolerance_rad)
                except CommandRefused:
                    valid = False  # well formed but unsafe: the bridge must refuse it
            if valid and name == "stop":
                expect_ok = True
            elif valid:
                skipped += 1
                continue
        corpus.append((name, message, expect_ok))

    bad_heartbeats = [_mutate(rng, messages.encode_heartbeat(messages.Heartbeat("fuzzer", 7, 1.0))) for _ in range(1000)]
    start = time.monotonic()
    answered = refused_ok = 0
    batch = 200
    for first in range(0, total, batch):
        pending = [(name, message, ok, session.get(getattr(robot.keys, name), payload=message, timeout=10.0))
                   for name, message, ok in corpus[first:first + batch]]
        for message in bad_heartbeats[first // batch * 20:(first // batch + 1) * 20]:
            raw_heartbeats.put(message)
        for name, message, expect_ok, replies in pending:
            answers = [r.ok.payload.to_bytes() for r in replies]
            assert len(answers) == 1, (name, message)
            if name == "trajectory":
                answer = messages.decode_trajectory_answer(answers[0])
            elif name == "camera":
                answer = messages.decode_frame_answer(answers[0])
            elif name == "sim_empty_scene":
                answer = messages.decode_empty_scene_answer(answers[0])
            else:
                answer = messages.decode_reply(answers[0])
            assert answer.ok == expect_ok, (name, message, answer)
            assert expect_ok or answer.error, (name, message)
            answered += 1
            refused_ok += not answer.ok
    elapsed = time.monotonic() - start
    figure("fuzz", f"{answered} queries ({refused_ok} refused, {skipped} valid mutants skipped) "
                   f"+ 1000 bad heartbeats in {elapsed:.2f} s = {answered / elapsed:.0f} queries/s")
    assert answered == total

    # up and consistent: not in fault, streaming, the driver active, a valid trajectory accepted
    time.sleep(0.1)
    assert bridge.state in ("idle", "holding") and driver.state is Lifecycle.ACTIVE
    assert robot.latest_status().state in ("idle", "holding")
    start = time.monotonic()
    time.sleep(0.5)
    assert len(robot.states_between(start, start + 0.5)) >= 10
    assert not robot.malformed()
    request_id, reply = robot.send(planned_move(driver, -DELTA / 2))
    assert reply.ok, reply
    assert robot.wait_result(request_id)[1].outcome == "succeeded"


# -- two robots, and a fault -------------------------------------------------------------------


@pytest.fixture(scope="module")
def other_driver():
    with MujocoSimDriver() as d:
        yield d


@pytest.fixture(scope="module")
def two(bridge, other_driver):
    """Bridges ROBOT and OTHER on two ports; a client of each, both connected to both ports."""
    other = serve(other_driver, robot_id=OTHER, port=free_port(), realtime_factor=1.0).start()
    a, b = Peer((_port(bridge), _port(other)), ROBOT), Peer((_port(bridge), _port(other)), OTHER)
    a.wait_alive()
    b.wait_alive()
    yield a, b, other
    a.heartbeats(False)
    other.close()
    a.close()
    b.close()


def test_two_bridges_do_not_see_each_others_commands(two, driver, other_driver, robot):
    a, b, _ = two
    robot.heartbeats(False)  # only this session's heartbeats, and only to a
    a.heartbeats(True)
    time.sleep(0.15)
    qa, qb = driver.arm_positions(), other_driver.arm_positions()
    # b gets no heartbeat from a's: refused
    _, refused = b.send(planned_move(other_driver, DELTA))
    assert not refused.ok and "heartbeat" in refused.error
    request_id, reply = a.send(smooth_move(qa, qa + DELTA, 1.0))
    assert reply.ok
    time.sleep(0.2)
    assert b.ask("stop", messages.encode_stop("b only"), timeout=0.5).ok  # stops b, not a
    _, result = a.wait_result(request_id)
    assert result.outcome == "succeeded"
    assert b.link.results_for(request_id) == []
    np.testing.assert_array_equal(other_driver.arm_positions(), qb)
    assert not np.allclose(driver.arm_positions(), qa, atol=0.05)
    assert a.alive() and b.alive()
    # each stream carries its own robot: b's joint states are b's
    _, last_b = b.link.latest_state()
    np.testing.assert_allclose(last_b.select(other_driver.scene.arm_joints), qb, atol=1e-9)


def test_a_sim_fault_turns_the_status_to_fault_and_the_bridge_keeps_serving(two, other_driver):
    a, b, other = two
    b.heartbeats(True)
    time.sleep(0.1)
    # Closing the gripper on nothing (the arm is retracted from the puck) is no fault, as on a real gripper.
    assert b.ask("gripper", messages.encode_gripper(GripperCommand(0.0))).ok
    assert other.hardware.fault() is None and not other_driver.holding_puck()
    assert b.ask("gripper", messages.encode_gripper(GripperCommand(1.0))).ok
    # An arm that cannot follow its motion is: a 1.5 rad jump in 40 ms, past the bridge's own
    # checks (sent to the hardware directly, as a faulty controller would).
    q = other_driver.arm_positions()
    jump = JointTrajectory(other_driver.scene.arm_joints, [0.0, 0.04], [q, q + [1.5, 0, 0, 0, 0, 0, 0]],
                           np.zeros((2, 7)), np.zeros((2, 7)))
    with pytest.raises(DriverError, match="did not follow"):
        other.hardware.follow(jump)
    status = b.wait_status("fault")
    assert "did not follow its trajectory" in status.detail
    _, refused = b.send(JointTrajectory(other_driver.scene.arm_joints, [0.0, 1.0], [other_driver.arm_positions()] * 2,
                                        np.zeros((2, 7)), np.zeros((2, 7))))
    assert not refused.ok and refused.error.startswith("bridge in fault")
    assert not b.ask("gripper", messages.encode_gripper(GripperCommand(1.0))).ok
    assert b.ask("stop", messages.encode_stop("after fault"), timeout=0.5).ok  # stopping is always allowed
    assert b.alive()
    assert a.latest_status().state in ("idle", "holding")  # the other robot is not affected
    other.hardware.recover(q)  # what an operator does: the arm back at rest
    assert b.wait_status("idle").state == "idle" or b.latest_status().state == "holding"
    # closing the bridge withdraws its token; the other stays
    b.heartbeats(False)
    other.close()
    assert b.wait_gone() and a.alive()


def test_serve_forever_as_a_program_stops_on_sigterm():
    """``python -m lfp_baxter.drivers.zenoh_remote.bridge.serve_sim``: serve_forever in the main thread, SIGTERM ends it."""
    port = free_port()
    process = subprocess.Popen(
        [sys.executable, "-m", "lfp_baxter.drivers.zenoh_remote.bridge.serve_sim", "--robot-id", "program", "--port", str(port)],
        cwd=ROOT, env={**os.environ, "MUJOCO_GL": "egl"}, stderr=subprocess.PIPE, text=True)
    lines: list[str] = []
    reader = threading.Thread(target=lambda: lines.extend(process.stderr), daemon=True)
    reader.start()
    peer = None
    try:
        deadline = time.monotonic() + 60
        while not any("serving on" in line for line in lines):
            assert process.poll() is None and time.monotonic() < deadline, "".join(lines)
            time.sleep(0.05)
        peer = Peer((port,), "program")
        peer.wait_alive()
        assert peer.wait_status("idle").state == "idle"
        process.send_signal(signal.SIGTERM)
        assert process.wait(timeout=20) == 0, "".join(lines)
        reader.join(timeout=5)
        assert any("closed" in line for line in lines), "".join(lines)
        assert peer.wait_gone()
    finally:
        if process.poll() is None:
            process.kill()
        if peer is not None:
            peer.close()


# -- the generic bridge over hardware that is not the simulation ------------------------------


class KinematicArm(Hardware):
    """A test double below the bridge: an arm that is exactly where it is told, on a wall clock.

    It is what a robot's hardware implements (the Hardware methods and nothing else), so the bridge
    serving it shows that the protocol, safety check and watchdog come with ``Bridge`` itself.
    """

    start_tolerance_rad = 0.01

    def __init__(self, limits) -> None:
        self._limits = limits
        self.q = np.array([0.08, -1.0, 1.19, 1.94, -0.67, 1.03, 0.50])  # untucked: inside the safety envelope
        self.fingers = 1.0
        self.events: list[tuple[str, object]] = []  # what the bridge asked, in order
        self.holding_after_close = True
        self._t0 = time.monotonic()
        self._guard = threading.Lock()

    arm_joint_names = property(lambda self: ARM)
    limits = property(lambda self: self._limits)

    def clock(self) -> float:
        return 1000.0 + time.monotonic() - self._t0  # not the client's clock: the protocol never compares them

    def joint_state(self):
        from lfp_baxter.core.types import JointState
        with self._guard:
            return JointState(ARM, self.q.copy(), np.zeros(7), self.clock())

    def camera_frame(self):
        return CameraFrame(np.full((4, 6, 3), 7, dtype=np.uint8), self.clock(), self.joint_state())

    def follow(self, trajectory, keep_going=None) -> bool:
        keep_going = keep_going or (lambda: True)
        self.events.append(("follow", len(trajectory.times)))
        start = time.monotonic()
        while (t := time.monotonic() - start) < trajectory.duration:
            if not keep_going():
                self.events.append(("stopped", t))
                return False
            with self._guard:
                self.q = trajectory.sample(t)
            time.sleep(0.01)
        with self._guard:
            self.q = trajectory.positions[-1].copy()
        return True

    def gripper(self, command) -> bool:
        self.events.append(("gripper", command.position))
        self.fingers = command.position
        return command.closed and self.holding_after_close

    def stop(self) -> None:
        self.events.append(("stop", None))

    def fault(self):
        return None


@pytest.fixture(scope="module")
def kinematic(driver):
    arm = KinematicArm(driver.limits)  # Baxter's arm limits; no simulation behind them
    with Bridge(arm, robot_id="kinematic", port=free_port()) as served:
        peer = Peer((_port(served),), "kinematic")
        peer.wait_alive()
        yield arm, served, peer
        peer.heartbeats(False)
        peer.close()


def short_move(q0, q1, duration: float = 0.2) -> JointTrajectory:
    trajectory = smooth_move(q0, q1, duration)
    velocities = trajectory.velocities.copy()
    velocities[-1] = 0.0  # exactly at rest at the end: the gripper acts there
    return JointTrajectory(ARM, trajectory.times, trajectory.positions, velocities, trajectory.accelerations)


def test_a_robot_side_is_all_a_hardware_bridge_needs(kinematic):
    arm, served, peer = kinematic
    peer.heartbeats(True)
    time.sleep(0.12)
    # streams: joint states and status on the hardware's clock
    state = peer.link.latest_state().message
    np.testing.assert_allclose(state.position, arm.q, atol=1e-12)
    assert state.stamp >= 1000.0 and peer.wait_status("idle").stamp >= 1000.0
    frame = peer.ask("camera", messages.encode_frame_request(), messages.decode_frame_answer)
    assert frame.image.shape == (4, 6, 3) and int(frame.image[0, 0, 0]) == 7
    # no simulation queries on hardware without them: nothing answers there
    with pytest.raises(NotServedError):
        peer.query("sim_reset_puck", messages.encode_reset_puck(Cell(1, 1)), timeout=0.5)
    with pytest.raises(NotServedError):
        peer.query("sim_empty_scene", messages.encode_empty_scene_request(), timeout=0.5)
    # the safety check against the robot side's limits and start tolerance (0.01 rad here)
    q = arm.q.copy()
    _, refused = peer.send(short_move(q + [0.015, 0, 0, 0, 0, 0, 0], q))
    assert not refused.ok and "at most 0.01 rad allowed" in refused.error
    # one pick_place: three follows, close after the first, open after the second, one result
    a, b = q + [0.1, 0, 0, 0.05, 0, 0, 0], q + [-0.1, 0.05, 0, 0, 0, 0, 0]
    arm.events.clear()
    request_id, reply = send_pick_place(peer, (short_move(q, a), short_move(a, b), short_move(b, q)))
    assert reply.ok
    result = wait_pick_place_result(peer, request_id, 5.0)
    assert (result.outcome, result.segment, result.closed_on_object) == ("succeeded", 3, True)
    assert [e[0] for e in arm.events] == ["follow", "gripper", "follow", "gripper", "follow"]
    assert [e[1] for e in arm.events if e[0] == "gripper"] == [0.0, 1.0]
    assert result.duration >= 0.6
    np.testing.assert_allclose(result.final_position, q, atol=1e-12)
    # the watchdog is the bridge's: heartbeats stop, the robot side is told to stop, the result says so
    arm.events.clear()
    request_id, reply = send_pick_place(peer, (short_move(q, a, 1.0), short_move(a, b), short_move(b, q)))
    assert reply.ok
    peer.heartbeats(False)
    result = wait_pick_place_result(peer, request_id, 5.0)
    assert (result.outcome, result.segment) == ("stopped", 1) and "heartbeat lost" in result.error
    assert [e[0] for e in arm.events] == ["follow", "stopped"]
    assert peer.wait_status("holding").state == "holding"
