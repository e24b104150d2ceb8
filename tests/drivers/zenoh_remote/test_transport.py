"""BridgeLink (drivers/zenoh_remote/client/transport.py) over real Zenoh sessions on loopback, and
the conformance kit's ProbeLink over it (what a listener sees: every state, status and result).

Against the simulation bridge (``Bridge`` over a kinematic ``MujocoSimDriver``'s hardware, paced at real
time): the token, the streams, heartbeats switched on and off, results by request id, typed
query errors. Against a bridge that goes away while a result is awaited: closed, its token
withdrawn, or (a stand-in bridge in a child process) killed; every wait returns or raises
within about a second of it.
"""

from __future__ import annotations

import itertools
import json
import signal
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh

from lfp_baxter.core.errors import BridgeLostError, DriverTimeoutError, NotConnectedError, NotServedError
from lfp_baxter.core.types import JointTrajectory
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink, ZenohErrorReply
from lfp_baxter.drivers.zenoh_remote.conformance.probe import ProbeLink

ROOT = Path(__file__).resolve().parents[3]
ARM = ("right_s0", "right_s1", "right_e0", "right_e1", "right_w0", "right_w1", "right_w2")
_ids = itertools.count()


@pytest.fixture(scope="module")
def sim():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as driver:
        yield driver


@contextmanager
def serving(sim):
    port, robot_id = free_port(), f"link{next(_ids)}"
    sim.hardware.realtime_factor = 1.0
    with Bridge(sim.hardware, robot_id=robot_id, port=port) as bridge:
        yield bridge, f"zenoh://127.0.0.1:{port}/{robot_id}"


@pytest.fixture(scope="module")
def served(sim):
    with serving(sim) as pair:
        yield pair


def probe(url: str, **options) -> ProbeLink:
    """A ProbeLink (a BridgeLink that keeps what arrives) to the bridge at ``url``."""
    options.setdefault("history", 1000)
    return ProbeLink(ZenohLink.from_spec(url).zenoh_config(), ZenohLink.from_spec(url).robot_id, where=url, **options)


@pytest.fixture
def link(served):
    with probe(served[1]) as link:
        assert link.wait_alive(5.0) is not None
        yield link


def hold(q: np.ndarray, duration_s: float = 0.3) -> JointTrajectory:
    times = np.linspace(0.0, duration_s, 4)
    zeros = np.zeros((len(times), len(q)))
    return JointTrajectory(ARM, times, np.tile(q, (len(times), 1)), zeros, zeros)


def slow_move(q: np.ndarray, rad: float = 0.02, duration_s: float = 3.0) -> JointTrajectory:
    """The wrist roll turned ``rad`` and back over ``duration_s``: something to be waiting on."""
    times = np.linspace(0.0, duration_s, 301)
    positions = np.tile(q, (len(times), 1))
    positions[:, 6] += rad * np.sin(np.pi * times / duration_s) ** 2
    velocities = np.gradient(positions, times, axis=0)
    velocities[0] = velocities[-1] = 0.0
    return JointTrajectory(ARM, times, positions, velocities, np.zeros_like(positions))


def send(link: BridgeLink, trajectory: JointTrajectory) -> tuple[str, wire.TrajectoryReply]:
    request_id = wire.new_request_id()
    data = link.query(link.keys.trajectory, wire.encode_trajectory(request_id, trajectory), 1.0)
    return request_id, wire.decode_trajectory_answer(data)


def arm_now(link: BridgeLink) -> np.ndarray:
    return link.next_state(1.0).message.select(ARM)


# -- a working bridge ----------------------------------------------------------------------------


def test_the_link_sees_the_token_and_the_streams(link):
    assert link.alive and link.seen.lost_at is None and link.seen.first_alive >= link.opened
    first = link.next_state(1.0)
    assert first.at >= link.opened and set(ARM) <= set(first.message.names)
    start = time.monotonic()
    time.sleep(0.5)
    window = link.states_since(start, time.monotonic())
    assert len(window) >= 15  # 50 Hz
    assert all(b.at >= a.at and b.message.stamp >= a.message.stamp for a, b in zip(window, window[1:]))
    assert abs(link.bridge_now() - link.latest_state().message.stamp) < 0.1
    assert link.fresh_state(0.5) is not None and link.fresh_state(0.0) is None
    assert link.wait_until(link.latest_status, 2.0).message.state in wire.STATES
    assert link.statuses_since(link.opened)
    frame = wire.decode_frame_answer(link.query(link.keys.camera, wire.encode_frame_request(), 1.0))
    assert isinstance(frame, wire.Frame) and frame.image.shape[2] == 3
    assert link.malformed("joint_states") is None and link.malformed("status") is None


def test_heartbeats_switch_on_and_off_and_results_come_by_id(link):
    link.heartbeats.on()
    assert link.heartbeats.beating
    time.sleep(0.2)
    request_id, reply = send(link, hold(arm_now(link)))
    assert reply.ok and reply.id == request_id, reply
    result = link.wait_for_result(request_id, 3.0)
    assert result.message.outcome == "succeeded" and result.message.id == request_id
    assert [r.message for r in link.results_for(request_id)] == [result.message]

    last = link.heartbeats.off()
    assert last is not None and not link.heartbeats.beating
    time.sleep(0.5)  # past the bridge's 0.3 s watchdog
    assert link.heartbeats.last_sent == last  # none sent since
    request_id, reply = send(link, hold(arm_now(link)))
    assert not reply.ok and "heartbeat" in reply.error, reply

    link.heartbeats.on()
    time.sleep(0.2)
    request_id, reply = send(link, hold(arm_now(link)))
    assert reply.ok, reply
    assert link.wait_for_result(request_id, 3.0).message.outcome == "succeeded"
    link.forget_result(request_id)  # the link's own record goes; the probe's listener keeps its
    with pytest.raises(DriverTimeoutError):
        link.wait_for_result(request_id, 0.1)
    assert len(link.results_for(request_id)) == 1


def test_a_recording_keeps_states_at_most_one_per_period(link):
    link.heartbeats.on()
    time.sleep(0.2)
    recording = link.record_states(period_s=0.05)
    request_id, reply = send(link, hold(arm_now(link), 0.8))  # the sim's clock runs while it executes
    assert reply.ok, reply
    link.wait_for_result(request_id, 3.0)
    states = recording.stop()
    stamps = np.array([s.stamp for s in states])
    assert len(states) >= 8, len(states)
    assert np.all(np.diff(stamps) >= 0.05 - 1e-9)
    time.sleep(0.1)
    assert len(recording.stop()) == len(states)  # nothing kept after stop


def test_query_errors_are_typed(link):
    with pytest.raises(NotServedError, match="does not serve"):
        link.query(f"{link.keys.prefix}/nothing/here", b"", 2.0)
    with pytest.raises(DriverTimeoutError, match="no result"):
        link.wait_for_result(wire.new_request_id(), 0.1)
    with pytest.raises(DriverTimeoutError, match="no joint state"):
        link.next_state(0.5, after=time.monotonic() + 10.0)


def test_no_bridge_at_all():
    with probe(f"zenoh://127.0.0.1:{free_port()}/nobody") as link:
        t0 = time.monotonic()
        assert link.wait_alive(0.3) is None and not link.alive
        with pytest.raises(BridgeLostError, match="no bridge for robot 'nobody'"):
            link.query(link.keys.camera, wire.encode_frame_request(), 1.0)
        with pytest.raises(BridgeLostError):
            link.wait_for_result(wire.new_request_id(), 5.0)  # at once: no token to wait on
        with pytest.raises(DriverTimeoutError):
            link.wait_for_result(wire.new_request_id(), 0.2, abort_if_lost=False)
        with pytest.raises(NotServedError):
            link.query(link.keys.camera, wire.encode_frame_request(), 1.0, require_alive=False)
        with pytest.raises(DriverTimeoutError):
            link.next_state(0.2)
        assert link.latest_state() is None and link.bridge_now() is None
        assert time.monotonic() - t0 < 3.0


def test_a_query_held_times_out_and_an_error_reply_is_told_apart():
    """A token and two queryables, raw Zenoh: one holds its queries, one answers reply_err."""
    port, robot_id = free_port(), "held"
    keys = Keys(robot_id)
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(zenoh_config("bridge", port))))
    held = []
    try:
        queryables = [session.declare_queryable(keys.camera, held.append),
                      session.declare_queryable(keys.stop, lambda query: query.reply_err(b"broken on purpose"))]
        token = session.liveliness().declare_token(keys.alive)
        with probe(f"zenoh://127.0.0.1:{port}/{robot_id}") as link:
            assert link.wait_alive(5.0) is not None
            t0 = time.monotonic()
            with pytest.raises(DriverTimeoutError, match="no reply from the bridge within 0.6 s"):
                link.query(keys.camera, wire.encode_frame_request(), 0.6)
            assert 0.5 <= time.monotonic() - t0 < 2.0
            with pytest.raises(ZenohErrorReply, match="broken on purpose") as error:
                link.query(keys.stop, wire.encode_stop(), 1.0)
            assert error.value.text == "broken on purpose"
    finally:
        held.clear()
        session.close()
    del queryables, token


def test_a_closed_link_refuses_and_close_never_raises(served):
    link = probe(served[1], heartbeats_on=True)
    assert link.wait_alive(5.0) is not None and link.heartbeats.beating
    link.close()
    link.close()
    assert link.closed and not link.heartbeats.beating
    with pytest.raises(NotConnectedError):
        link.query(link.keys.camera, wire.encode_frame_request(), 1.0)
    with pytest.raises(NotConnectedError):
        link.wait_for_result(wire.new_request_id(), 1.0)
    assert link.wait_until(lambda: False, 5.0) is None  # at once
    link.heartbeats.on()
    assert not link.heartbeats.beating


def test_a_spec_that_is_not_a_zenoh_bridge_is_a_value_error():
    with pytest.raises(ValueError, match="not a Zenoh bridge"):
        ZenohLink.from_spec("sim")
    with pytest.raises(ValueError, match="port"):
        ZenohLink.from_spec("zenoh://127.0.0.1:99999/baxter")


# -- a bridge that goes away mid-wait --------------------------------------------------------------


def _waiting(link: BridgeLink, request_id: str) -> tuple[threading.Thread, dict]:
    """``wait_for_result`` in a thread, with a generous timeout: what it returned or raised, and when."""
    got = {}

    def wait():
        try:
            got["result"] = link.wait_for_result(request_id, 30.0)
        except Exception as error:  # noqa: BLE001 - the test looks at which
            got["error"] = error
        got["at"] = time.monotonic()

    thread = threading.Thread(target=wait, daemon=True)
    thread.start()
    return thread, got


def test_a_token_withdrawn_mid_wait_raises_bridge_lost_at_once(sim):
    with serving(sim) as (bridge, url), probe(url, heartbeats_on=True) as link:
        assert link.wait_alive(5.0) is not None
        time.sleep(0.2)
        request_id, reply = send(link, slow_move(arm_now(link)))
        assert reply.ok, reply
        thread, got = _waiting(link, request_id)
        time.sleep(0.5)
        bridge._token.undeclare()  # the bridge keeps executing; only its token goes
        withdrawn = time.monotonic()
        thread.join(5.0)
        assert isinstance(got.get("error"), BridgeLostError), got
        assert got["at"] - withdrawn < 1.0, got["at"] - withdrawn
        assert not link.alive and link.seen.lost_at >= withdrawn - 0.05
        with pytest.raises(BridgeLostError, match="withdrawn"):
            link.query(link.keys.camera, wire.encode_frame_request(), 1.0)
        link.query(link.keys.stop, wire.encode_stop("test over"), 1.0, require_alive=False)


def test_a_bridge_closed_mid_wait_ends_the_wait(sim):
    with serving(sim) as (bridge, url), probe(url, heartbeats_on=True) as link:
        assert link.wait_alive(5.0) is not None
        time.sleep(0.2)
        request_id, reply = send(link, slow_move(arm_now(link)))
        assert reply.ok, reply
        thread, got = _waiting(link, request_id)
        time.sleep(0.5)
        closing = time.monotonic()
        bridge.close()
        thread.join(5.0)
        # The token goes first, then the stopped command's result: either ends the wait.
        assert isinstance(got.get("error"), BridgeLostError) or got["result"].message.outcome == "stopped", got
        assert got["at"] - closing < 1.5, got["at"] - closing
        assert link.wait_until(lambda: link.seen.lost_at, 2.0) is not None
    link.close()  # closed again, after the bridge went: no error


# A stand-in bridge in its own process, so that it can be killed: a token, joint states at 50 Hz,
# trajectories accepted and never finished.
STAND_IN = """
import json, sys, time
import numpy as np, zenoh
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config
port, robot_id = int(sys.argv[1]), sys.argv[2]
keys = Keys(robot_id)
session = zenoh.open(zenoh.Config.from_json5(json.dumps(zenoh_config("bridge", port))))
def accept(query):
    command = wire.decode_trajectory(query.payload.to_bytes())
    query.reply(keys.trajectory, wire.encode_trajectory_reply(command.id, True))
queryable = session.declare_queryable(keys.trajectory, accept)
states = session.declare_publisher(keys.joint_states)
token = session.liveliness().declare_token(keys.alive)
print("serving", flush=True)
names = tuple(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
while True:
    states.put(wire.encode_joint_state(wire.JointState(names, np.zeros(7), np.zeros(7), time.time())))
    time.sleep(0.02)
"""


def test_a_bridge_killed_mid_wait_raises_bridge_lost_within_a_second():
    port, robot_id = free_port(), "killed"
    proc = subprocess.Popen([sys.executable, "-c", STAND_IN, str(port), robot_id], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        assert proc.stdout.readline().strip() == "serving", proc.stdout.read()
        with probe(f"zenoh://127.0.0.1:{port}/{robot_id}", heartbeats_on=True) as link:
            assert link.wait_alive(10.0) is not None
            request_id, reply = send(link, hold(np.zeros(7)))
            assert reply.ok, reply
            thread, got = _waiting(link, request_id)
            time.sleep(0.3)
            proc.send_signal(signal.SIGKILL)
            killed = time.monotonic()
            thread.join(5.0)
            assert isinstance(got.get("error"), BridgeLostError), got
            assert got["at"] - killed < 1.0, got["at"] - killed
            with pytest.raises(BridgeLostError):
                link.query(link.keys.trajectory, b"", 1.0)
    finally:
        proc.kill()
        proc.wait()
