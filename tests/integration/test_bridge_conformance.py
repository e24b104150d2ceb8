"""The conformance kit (drivers/zenoh_remote/conformance/, ``lfp bridge-check``) over real Zenoh
sessions on loopback: the simulation bridge passes every check, and bridges with a fault planted
in them (test doubles: a disabled watchdog, position limits checked against the wrong values,
queries never answered, a pick_place check that looks at the first segment only, version 1
answered in version 2's framing, every pick_place_result published twice) fail the check that
covers it, and so do robots with a fault behind the real bridge (tests/support/faulty_robots.py:
an arm that stops short and says succeeded, one that runs trajectories too fast, a buffering
camera, a late camera, a gripper that never moves); every check fails at least one of them (the table in docs/hardware.md, "What
bridge-check does to the arm"). The sim runs in kinematic mode (the bridge's trajectory execution
is MuJoCo physics either way) and paces trajectories at real time, as a robot would, looking at
stop and the watchdog every 10 ms as ``lfp bridge`` does.

Every faulty bridge is the real ``Bridge`` with one of its documented extension points
(``answer``, ``publish``, ``limits``, ``check_command``, ``execute``, ``announce``, its
``heartbeat_watch``) overridden, never a private method.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import os
import struct
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import zenoh

from lfp_baxter.drivers.driver_interface import Lifecycle
from lfp_baxter.drivers.mujoco_sim import MujocoSimDriver, SimConfig
from lfp_baxter.drivers.zenoh_remote.wire import framing, messages, protocol
from lfp_baxter.drivers.zenoh_remote.bridge.server import Bridge
from lfp_baxter.drivers.zenoh_remote.bridge.heartbeats import HeartbeatWatch
from lfp_baxter.drivers.zenoh_remote.conformance import (
    CHECK_NAMES,
    CHECKS,
    GRIPPER_CHECKS,
    MOTION_CHECKS,
    Settings,
    default_arm_limits,
    format_table,
    parse_bridge_url,
    run_conformance,
)
from lfp_baxter.drivers.zenoh_remote.bridge.process import free_port
from lfp_baxter.lfp.app import cli
from lfp_baxter.core.types import JointTrajectory
from tests.support.faulty_robots import DeadGripper, LaggingCamera, RunsFast, StopsShort

ROOT = Path(__file__).resolve().parents[2]
FAST = Settings(state_window_s=1.0)  # half the default observation window: the rest as a user gets it
_ids = itertools.count()


@pytest.fixture(scope="module")
def driver():
    with MujocoSimDriver(SimConfig(motion="kinematic")) as d:
        # A second of physics holding the arm: the fingers reach the opening their servo holds
        # (a fresh simulation's are closed), so that only the kit's motions change the frames.
        q, zeros = d.hardware.arm_position(), np.zeros((2, len(d.hardware.arm_joint_names)))
        d.hardware.follow(JointTrajectory(d.hardware.arm_joint_names, np.array([0.0, 1.0]), np.tile(q, (2, 1)),
                                          zeros, zeros))
        yield d


@contextmanager
def serving(driver, bridge_class=Bridge, realtime_factor=1.0, hardware=None, **options):
    """A bridge of ``bridge_class`` over ``hardware`` (by default ``driver``'s hardware; else a
    faulty robot wrapping it) on a free port, paced to the wall clock (``realtime_factor``) and
    looking at stop every 10 ms of simulated time, as ``lfp bridge`` serves it
    (``serve_sim.sim_bridge``); yields it and its URL."""
    port, robot_id = free_port(), f"conformance{next(_ids)}"
    driver.hardware.realtime_factor, driver.hardware.check_every_s = realtime_factor, 0.01
    try:
        with bridge_class(hardware or driver.hardware, robot_id=robot_id, port=port, **options) as bridge:
            yield bridge, f"zenoh://127.0.0.1:{port}/{robot_id}"
    finally:
        driver.hardware.realtime_factor = 1.0


def by_name(results):
    return {r.name: r for r in results}


def fingers_open(driver) -> bool:
    """Is the sim's gripper commanded open (what a closed gripper the kit left behind would show)?"""
    return bool(np.all(driver.data.ctrl[driver.scene.gripper_actuators] == driver.scene.robot.gripper_open))


class ChecksWidenedLimits(Bridge):
    """Test double of a bridge with a wrong limit check: it checks commands against position
    limits 1 rad wider than the robot's own, so a trajectory beyond a true limit passes."""

    @property
    def limits(self):
        true = self.hardware.limits
        return dataclasses.replace(true, lower=true.lower - 1.0, upper=true.upper + 1.0)


# -- the simulation bridge conforms -------------------------------------------------------------


def test_the_sim_bridge_passes_every_check(driver):
    start = driver.arm_positions()
    with serving(driver) as (_, url):
        t0 = time.monotonic()
        results = run_conformance(url, limits=driver.limits, settings=FAST)
        took = time.monotonic() - t0
    print(f"\n{format_table(results)}\nkit: {took:.1f} s")
    assert [r.name for r in results] == list(CHECK_NAMES)
    failed = [f"{r.name}: {r.detail}" for r in results if not r.passed]
    assert not failed, failed
    checks = by_name(results)
    assert checks["joint_state_rate"].measured >= 45  # a figure measured, not a constant
    assert checks["joint_state_motion"].measured >= 45 and "0 a new stamp with the positions unchanged" in \
        checks["joint_state_motion"].detail
    assert 0.85 <= checks["clock_realtime"].measured <= 1.15  # paced at the wall clock
    assert "% of pixels changed" in checks["camera_fresh"].detail  # the arm is in the frames
    assert 0.3 <= checks["watchdog_stop"].measured <= 0.4  # the result came the watchdog's 0.3 s after the last beat
    assert 0 <= checks["reply_time"].measured <= 0.1 and "median trajectory" in checks["reply_time"].detail
    assert "heartbeat" in checks["watchdog_stop"].detail  # the bridge's reason, quoted
    assert "stop requested" in checks["stop_command"].detail
    assert all(checks[n].measured == 0.0 for n in CHECK_NAMES if n.startswith("refuse_"))  # nothing moved
    # pick_place: refused naming the segment; version 1 told why in its own framing
    assert "segment 2 (carry)" in checks["refuse_pick_place_gap"].detail
    assert "pick_place_reply ok=false" in checks["refuse_pick_place_gap"].detail
    assert "segment 3 (retract)" in checks["refuse_pick_place_limit"].detail
    assert "version 1 is not supported any more" in checks["refuse_version_1"].detail
    assert "one pick_place_result, succeeded, segment 3" in checks["pick_place_succeeds"].detail
    assert checks["pick_place_succeeds"].measured <= 0.01  # ended at its last point
    assert "segment 2 named" in checks["pick_place_stop"].detail and "stop requested" in checks["pick_place_stop"].detail
    assert 0 <= checks["pick_place_stop"].measured <= 0.5
    # What the robot did, measured: the sim tracks, keeps time, and its camera shows the arm when stamped.
    tracking, timing = checks["trajectory_tracking"], checks["trajectory_timing"]
    assert tracking.figures["max_rad"] <= 0.002 and tracking.figures["end_rad"] <= 0.002, tracking
    assert 0.95 <= timing.figures["robot_s"] / timing.figures["planned_s"] <= 1.05, timing
    assert abs(checks["camera_latency"].measured) <= 0.1 and checks["camera_latency"].figures["frames"] >= 20
    assert checks["frame_age_moving"].measured <= 0.2
    assert checks["velocity_measured"].measured <= 1.1 * checks["velocity_measured"].figures["commanded_peak_rad_s"]
    assert checks["gripper_moves"].figures["close_m"] >= 0.003 and checks["gripper_moves"].figures["open_m"] >= 0.003
    assert checks["pick_place_tracking"].figures["max_rad"] <= 0.002
    assert abs(checks["pick_place_grasp"].figures["close_after_grasp_time_s"]) <= 0.2
    # The motion checks moved the wrist roll a few hundredths of a radian; the kit put it back,
    # and opened the gripper the stopped pick_place had closed.
    assert driver.state is Lifecycle.ACTIVE and fingers_open(driver)
    np.testing.assert_allclose(driver.arm_positions(), start, atol=2e-3)


# -- bridges with a fault planted in them fail ---------------------------------------------------


def test_a_bridge_without_a_working_watchdog_fails(driver):
    with serving(driver, watchdog_s=1000.0) as (bridge, url):
        results = by_name(run_conformance(url, only=["refuse_without_heartbeat", "watchdog_stop"],
                                          limits=driver.limits, settings=FAST))
        time.sleep(0.1)
        state_after = bridge.state
    watchdog = results["watchdog_stop"]
    assert not watchdog.passed and "not stopped" in watchdog.detail, watchdog
    refusal = results["refuse_without_heartbeat"]
    assert not refusal.passed and "ACCEPTED" in refusal.detail, refusal
    # The kit stopped what the bridge let run: the arm is held, not executing any more.
    assert state_after == "holding" and driver.state is Lifecycle.ACTIVE


def test_a_bridge_that_accepts_a_trajectory_beyond_a_limit_fails(driver):
    before = driver.arm_positions()
    with serving(driver, ChecksWidenedLimits, envelope=None) as (bridge, url):  # the envelope would refuse it too
        assert not np.array_equal(bridge.limits.upper, driver.limits.upper)
        results = by_name(run_conformance(url, only=["refuse_position_limit", "refuse_velocity_limit"],
                                          limits=driver.limits, settings=FAST))
    position = results["refuse_position_limit"]
    assert not position.passed and "ACCEPTED" in position.detail and "sent stop" in position.detail, position
    # The bad trajectory starts by holding still; the kit's stop came within that hold.
    assert position.measured is not None and position.measured <= 0.005
    np.testing.assert_allclose(driver.arm_positions(), before, atol=0.005)
    assert results["refuse_velocity_limit"].passed  # the rest of its safety check still works


class ChecksTheFirstSegmentOnly(Bridge):
    """Test double: the bridge's pick_place check replaced by one that checks segment 1 as a
    trajectory and nothing else (no continuity between segments, no limits after the first)."""

    def check_command(self, kind, command, current):
        if kind != "pick_place":
            return super().check_command(kind, command, current)
        protocol.check_trajectory_command(command.segments[0], self.limits, current, self.start_tolerance_rad)


def test_a_bridge_that_checks_only_the_first_segment_of_a_pick_place_fails(driver):
    before = driver.arm_positions()
    with serving(driver, ChecksTheFirstSegmentOnly) as (bridge, url):
        results = by_name(run_conformance(url, only=["refuse_pick_place_gap", "refuse_pick_place_limit",
                                                     "refuse_start_away"], limits=driver.limits, settings=FAST))
        time.sleep(0.1)
        state_after = bridge.state
    for name in ("refuse_pick_place_gap", "refuse_pick_place_limit"):
        check = results[name]
        assert not check.passed and "ACCEPTED a pick_place" in check.detail and "sent stop" in check.detail, check
        # Segment 1 holds the arm still for a second: the kit's stop came before anything moved.
        assert check.measured is not None and check.measured <= 0.005, check
    assert results["refuse_start_away"].passed  # segment 1 is still checked from the measured position
    np.testing.assert_allclose(driver.arm_positions(), before, atol=0.005)
    assert state_after == "holding" and fingers_open(driver)  # stopped before the gripper closed


class ForgetsVersion1(Bridge):
    """Test double: the bridge no longer knows version 1 (§9), so it refuses a version 1 message
    in version 2's framing, which a version 1 client cannot read."""

    def answer(self, key, payload):
        version = framing.peek_version(payload)
        if version in framing.SUPERSEDED:
            return messages.encode_reply(False, f"protocol version {version} received; this side speaks "
                                                f"version {framing.PROTOCOL_VERSION}")
        return super().answer(key, payload)


def test_a_bridge_that_answers_version_1_in_version_2_fails(driver):
    with serving(driver, ForgetsVersion1) as (_, url):
        results = by_name(run_conformance(url, only=["refuse_version_1", "refuse_wrong_version"],
                                          limits=driver.limits, settings=FAST))
    check = results["refuse_version_1"]
    assert not check.passed and "version 2's framing" in check.detail and "cannot read it" in check.detail, check
    assert results["refuse_wrong_version"].passed


class RepeatsPickPlaceResults(Bridge):
    """Test double: a bridge that publishes every pick_place_result twice."""

    def publish(self, key, payload):
        super().publish(key, payload)
        if key == self.keys.pick_place_result:
            super().publish(key, payload)


def test_a_bridge_that_publishes_two_pick_place_results_fails(driver):
    start = driver.arm_positions()
    quick = dataclasses.replace(FAST, pick_place_segment_s=0.3)  # the fault does not depend on the pace
    with serving(driver, RepeatsPickPlaceResults) as (_, url):
        results = by_name(run_conformance(url, only=["pick_place_succeeds", "pick_place_stop", "reconnection"],
                                          limits=driver.limits, settings=quick))
    for name in ("pick_place_succeeds", "pick_place_stop"):
        check = results[name]
        assert not check.passed and check.detail.startswith("2 pick_place_results for one pick_place"), check
    # The stop worked, the kit opened the gripper and put the arm back where it found it.
    assert results["reconnection"].passed and fingers_open(driver)
    np.testing.assert_allclose(driver.arm_positions(), start, atol=2e-3)


def _is_command(bridge: Bridge, key: str) -> bool:
    return key in (bridge.keys.trajectory, bridge.keys.pick_place)


class RefusesButMoves(Bridge):
    """Test double: a bridge that answers every trajectory and pick_place it refuses with ok
    false, as it must, and then executes it anyway."""

    def answer(self, key, payload):
        reply = super().answer(key, payload)
        if not _is_command(self, key):
            return reply
        trajectory = key == self.keys.trajectory
        decode, decode_answer = ((messages.decode_trajectory, messages.decode_trajectory_answer) if trajectory
                                 else (messages.decode_pick_place, messages.decode_pick_place_answer))
        try:
            command = decode(payload)
        except protocol.ProtocolError:
            return reply
        if not decode_answer(reply).ok:  # refused: run it all the same
            self.execute("trajectory" if trajectory else "pick_place", command)
        return reply


class RepublishesStates(Bridge):
    """Test double: every other joint state is a copy of the one before, with the same stamp or
    (``fresh``) a new one: states at 50 Hz, new ones at 25 Hz."""

    fresh = False

    def publish(self, key, payload):
        if key != self.keys.joint_states:
            return super().publish(key, payload)
        self._count = getattr(self, "_count", 0) + 1
        last = getattr(self, "_last", None)
        if self._count % 2 == 0 and last is not None:
            state = messages.decode_joint_state(last)
            copy = protocol.JointState(state.names, state.position, state.velocity,
                                       self.hardware.clock() if self.fresh else state.stamp)
            return super().publish(key, messages.encode_joint_state(copy))
        self._last = payload
        super().publish(key, payload)


class RepublishesStatesRestamped(RepublishesStates):
    fresh = True


class RestampsFrames(Bridge):
    """Test double: the first camera frame, served ever after with the bridge's clock as its stamp."""

    def answer(self, key, payload):
        if key != self.keys.camera:
            return super().answer(key, payload)
        if not hasattr(self, "_kept"):
            self._kept = messages.decode_frame_answer(super().answer(key, payload))
        return messages.encode_frame(self._kept.image, self.hardware.clock())


class RepliesLate(Bridge):
    """Test double: every trajectory and pick_place answered 150 ms after it came."""

    def answer(self, key, payload):
        if _is_command(self, key):
            time.sleep(0.15)
        return super().answer(key, payload)


class WithoutToken(Bridge):
    """Test double: serves and publishes everything but never declares its liveliness token."""

    def announce(self):
        pass


class LaxFraming(Bridge):
    """Test double: reads a trajectory whatever its magic and its protocol version (but 1, which
    it still answers in version 1's framing)."""

    def answer(self, key, payload):
        if not _is_command(self, key):
            return super().answer(key, payload)
        data = framing.MAGIC + bytes(payload[4:])
        (length,) = struct.unpack(">I", data[4:8])
        header = json.loads(data[8:8 + length])
        if header.get("v") in framing.SUPERSEDED:
            return super().answer(key, data)
        header["v"] = protocol.PROTOCOL_VERSION
        text = json.dumps(header, separators=(",", ":")).encode()
        return super().answer(key, data[:4] + struct.pack(">I", len(text)) + text + data[8 + length:])


class FirstClientOnly(HeartbeatWatch):
    """A watchdog fed by the heartbeats of the first client it heard only."""

    def on_sample(self, sample):
        try:
            heartbeat = messages.decode_heartbeat(sample.payload.to_bytes())
        except protocol.ProtocolError:
            return super().on_sample(sample)
        if self.last is None or heartbeat.client_id == self.last.client_id:
            super().on_sample(sample)


class ServesItsFirstClientOnly(Bridge):
    """Test double: its watchdog is fed by the heartbeats of the first client it heard only, so a
    client that reconnects (a new session, a new client id) has every command refused."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, heartbeat_watch=FirstClientOnly(), **kwargs)


# Each faulty bridge: its class and options, the checks run on it, the checks it must fail (and a
# phrase of each one's detail), the checks among those run that it must pass.
FAULTS = {
    "refuses but moves": (RefusesButMoves, {}, FAST, {
        **{n: "refused, but the arm moved" for n in ("refuse_position_limit", "refuse_velocity_limit",
                                                      "refuse_point_jump", "refuse_start_away",
                                                      "refuse_pick_place_gap", "refuse_pick_place_limit")}},
        ()),
    "40 Hz states, no periodic status": (Bridge, {"state_rate_hz": 40.0, "status_period_s": 1000.0}, Settings(), {
        "joint_state_rate": "Hz)", "status_stream": "no status on"}, ()),
    "every other state a copy": (RepublishesStates, {}, FAST, {
        "joint_state_motion": "repeated a stamp"}, ("joint_state_rate", "clock_realtime")),
    "every other state a copy, re-stamped": (RepublishesStatesRestamped, {}, FAST, {
        "joint_state_motion": "a new stamp with the positions unchanged"}, ("clock_realtime",)),
    "a 0.45 s watchdog": (Bridge, {"watchdog_s": 0.45}, FAST, {
        "watchdog_stop": "later than the protocol's 0.3 s allows"}, ()),
    "a stale frame re-stamped": (RestampsFrames, {}, FAST, {
        "camera_fresh": "a stale frame re-stamped"}, ("camera_frame",)),
    "replies after 150 ms": (RepliesLate, {}, FAST, {
        "reply_time": "replies later than 100 ms"}, ("refuse_bad_magic",)),
    "no liveliness token": (WithoutToken, {}, dataclasses.replace(FAST, connect_timeout_s=0.5), {
        "bridge_alive": "no liveliness token"}, ()),
    "lax framing": (LaxFraming, {}, FAST, {
        "refuse_wrong_version": "ACCEPTED", "refuse_bad_magic": "ACCEPTED"}, ("refuse_version_1",)),
    "serves its first client only": (ServesItsFirstClientOnly, {}, FAST, {
        "reconnection": "heartbeat"}, ()),  # refused for want of one, or stopped by the watchdog
    "the sim faster than real time": (Bridge, {"realtime_factor": 0.0}, FAST, {
        "clock_realtime": "x the wall clock; a robot runs in real time (sim: --realtime-factor 1)",
        "stop_command": "did the trajectory run in real time?"}, ()),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_a_faulty_bridge_fails_the_check_that_covers_its_fault(driver, fault):
    bridge_class, options, settings, failing, passing = FAULTS[fault]
    with serving(driver, bridge_class, **options) as (bridge, url):
        results = by_name(run_conformance(url, only=[*failing, *passing], limits=driver.limits, settings=settings))
        time.sleep(0.1)
        state_after = bridge.state
    print("\n" + format_table(list(results.values())))
    for name, phrase in failing.items():
        assert not results[name].passed and phrase in results[name].detail, results[name]
    for name in passing:
        assert results[name].passed, results[name]
    assert state_after != "executing"  # the kit stopped whatever the bridge ran
    assert driver.state is Lifecycle.ACTIVE and fingers_open(driver)


# Robots that misbehave behind a correct bridge (tests/support/faulty_robots.py, each wrapping the
# simulation's hardware): the robot, its options, the checks it must fail (a phrase of each
# one's detail), the checks among those run that it must pass.
FAULTY_ROBOTS = {
    "stops short of the goal, says succeeded": (StopsShort, {}, {
        "trajectory_tracking": "ended over 0.01 rad from its last point",
        "pick_place_tracking": "ended over 0.01 rad from its last point"},
        ("trajectory_timing", "velocity_measured", "camera_latency", "frame_age_moving")),
    "runs trajectories twice as fast": (RunsFast, {}, {
        "trajectory_timing": "faster than its timing", "velocity_measured": "faster than commanded",
        "trajectory_tracking": "RMS error over"}, ("frame_age_moving",)),
    "camera buffered 0.6 s, frames re-stamped": (LaggingCamera, {}, {
        "camera_latency": "frames are stamped +0."},
        ("trajectory_tracking", "trajectory_timing", "velocity_measured", "frame_age_moving")),
    "camera delivering frames 0.6 s late": (LaggingCamera, {"restamp": False}, {
        "frame_age_moving": "frames arrive old"}, ("camera_latency", "trajectory_tracking")),
    "gripper acknowledges, never moves": (DeadGripper, {}, {
        "gripper_moves": "its fingers barely moved", "pick_place_grasp": "the fingers did not close"},
        ("pick_place_succeeds", "pick_place_tracking")),
}


@pytest.mark.parametrize("fault", list(FAULTY_ROBOTS))
def test_a_faulty_robot_fails_the_check_that_covers_its_fault(driver, fault):
    robot_class, options, failing, passing = FAULTY_ROBOTS[fault]
    robot = robot_class(driver.hardware, **options)
    # None of these checks is the watchdog's: a watchdog of 1 s (not 0.3) keeps a heartbeat that a
    # loaded CI machine delays (0.38 s seen once) from stopping the motion they judge.
    with serving(driver, hardware=robot, watchdog_s=1.0) as (bridge, url):
        results = by_name(run_conformance(url, only=[*failing, *passing], limits=driver.limits, settings=FAST))
        time.sleep(0.1)
        state_after = bridge.state
    print("\n" + format_table(list(results.values())))
    for name, phrase in failing.items():
        assert not results[name].passed and phrase in results[name].detail, results[name]
    for name in passing:
        assert results[name].passed, results[name]
    assert state_after != "executing" and driver.state is Lifecycle.ACTIVE and fingers_open(driver)


def test_the_faulty_bridges_figures(driver):
    """What the kit measured of two faults: the watchdog's delay, the clock's pace."""
    with serving(driver, watchdog_s=0.45) as (_, url):
        watchdog = run_conformance(url, only=["watchdog_stop"], limits=driver.limits, settings=FAST)[0]
    assert 0.45 <= watchdog.measured <= 0.6 and f"fired {watchdog.measured:.3f} s after" in watchdog.detail


def test_lfp_bridge_serves_the_sim_in_real_time_by_default():
    args = cli.build_parser().parse_args(["bridge", "--backend", "sim"])
    assert args.realtime_factor == 1.0
    assert cli.build_parser().parse_args(["bridge", "--realtime-factor", "0"]).realtime_factor == 0.0


def test_a_bridge_that_never_answers_fails_within_the_timeouts():
    """A token and a joint-state stream, but queries held and never answered: each check that
    queries fails with "no reply within X s" after that long, and the kit returns."""
    port, robot_id = free_port(), "hung"
    keys = protocol.Keys(robot_id)
    session = zenoh.open(zenoh.Config.from_json5(json.dumps(protocol.zenoh_config("bridge", port))))
    held, stop = [], threading.Event()
    names = tuple(f"right_{j}" for j in ("s0", "s1", "e0", "e1", "w0", "w1", "w2"))
    publisher = session.declare_publisher(keys.joint_states)

    def publish():
        while not stop.wait(0.02):
            publisher.put(protocol.encode_joint_state(protocol.JointState(names, np.zeros(7), np.zeros(7), 1.0)))

    thread = threading.Thread(target=publish, daemon=True)
    try:
        queryables = [session.declare_queryable(key, held.append) for key in (keys.trajectory, keys.camera)]
        token = session.liveliness().declare_token(keys.alive)
        thread.start()
        t0 = time.monotonic()
        results = by_name(run_conformance(f"zenoh://127.0.0.1:{port}/{robot_id}",
                                          only=["bridge_alive", "camera_frame", "refuse_bad_magic"],
                                          limits=None, frame_size=None, settings=FAST))
        took = time.monotonic() - t0
    finally:
        stop.set()
        thread.join()
        held.clear()
        session.close()
    assert results["bridge_alive"].passed
    assert "no reply within 1 s" in results["camera_frame"].detail
    assert "no reply within 1 s" in results["refuse_bad_magic"].detail
    assert not results["camera_frame"].passed and not results["refuse_bad_magic"].passed
    assert took < 6.0  # two 1 s query timeouts, the session, the default limits: bounded
    del queryables, token


# -- lfp bridge-check ------------------------------------------------------------------------------


def test_cli_against_the_sim_bridge_exits_0_and_writes_json(driver, tmp_path):
    out = tmp_path / "check.json"
    with serving(driver) as (_, url):
        run = subprocess.run([sys.executable, "-m", "lfp_baxter.lfp.app.cli", "bridge-check", url, "--no-motion", "--json", str(out)],
                             cwd=ROOT, capture_output=True, text=True, timeout=90,
                             env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    print(run.stdout)
    assert run.returncode == 0, run.stdout + run.stderr
    rows = [line.split() for line in run.stdout.splitlines() if line.split()[:1] and line.split()[0] in CHECK_NAMES]
    expected = [n for n in CHECK_NAMES if n not in MOTION_CHECKS]
    assert [row[0] for row in rows] == expected and all(row[1] == "PASS" for row in rows)
    report = json.loads(out.read_text())
    assert report["passed"] is True and report["skipped"] == list(MOTION_CHECKS)
    assert [c["name"] for c in report["checks"]] == expected
    assert f"skipped (--no-motion): {', '.join(MOTION_CHECKS)}" in run.stdout
    assert MOTION_CHECKS[:3] == ("clock_realtime", "joint_state_motion", "camera_fresh")


def test_cli_exits_1_when_checks_fail_and_2_on_a_bad_url(capsys):
    assert cli.main(["bridge-check", f"zenoh://127.0.0.1:{free_port()}/nobody", "--no-motion",
                     "--connect-timeout", "0.5"]) == 1
    out = capsys.readouterr().out
    assert "bridge_alive               FAIL" in out and "not run: no bridge for robot 'nobody'" in out
    # --no-gripper skips exactly the checks that close the gripper; the other motion checks run
    assert cli.main(["bridge-check", f"zenoh://127.0.0.1:{free_port()}/nobody", "--no-gripper",
                     "--connect-timeout", "0.5"]) == 1
    out = capsys.readouterr().out
    assert f"skipped (--no-gripper): {', '.join(GRIPPER_CHECKS)}" in out
    assert "watchdog_stop " in out and not any(f"\n{name} " in out for name in GRIPPER_CHECKS)
    for bad in ("zenoh://localhost", "tcp://127.0.0.1:7447/baxter", "zenoh://127.0.0.1:99999/baxter",
                "zenoh://127.0.0.1:7447/bad.id", "zenoh://127.0.0.1:7447/baxter?tls=1"):
        assert cli.main(["bridge-check", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("lfp bridge-check: error: bad bridge URL") and "\n" not in err, err


def test_parse_bridge_url():
    address = parse_bridge_url("zenoh://192.168.1.20:7447/baxter")
    assert (address.host, address.port, address.robot_id, address.config_file) == ("192.168.1.20", 7447, "baxter",
                                                                                   None)
    assert parse_bridge_url("zenoh://127.0.0.1:7447").robot_id == "baxter"  # as --driver
    with pytest.raises(ValueError, match="no Zenoh config file"):
        parse_bridge_url("zenoh://127.0.0.1:7447/baxter?config=/nonexistent.json5")
    with pytest.raises(ValueError, match="unknown check"):
        run_conformance("zenoh://127.0.0.1:7447/baxter", only=["watchdog"])
    for bad in ("sim", "sim+kinematic", 7447):  # a spec, but not a bridge's
        with pytest.raises(ValueError, match="bad bridge URL"):
            parse_bridge_url(bad)


def test_the_checks_are_one_list():
    """Names, groups, units and limits all come from CHECKS, one record per check."""
    assert CHECK_NAMES == tuple(c.name for c in CHECKS) and len(set(CHECK_NAMES)) == len(CHECKS)
    assert MOTION_CHECKS == tuple(c.name for c in CHECKS if c.group in ("motion", "gripper"))
    assert GRIPPER_CHECKS == tuple(c.name for c in CHECKS if c.group == "gripper")
    assert set(GRIPPER_CHECKS) < set(MOTION_CHECKS)  # a pick_place moves the arm too
    limits = {c.name: (c.unit, c.limit_text(Settings())) for c in CHECKS}
    assert limits["bridge_alive"] == limits["reconnection"] == ("s", "<= 5 s")
    assert limits["joint_state_rate"] == limits["joint_state_motion"] == ("Hz", ">= 50 Hz")
    assert limits["watchdog_stop"] == ("s", "<= 0.4 s") and limits["reply_time"] == ("s", "<= 0.1 s")
    assert limits["clock_realtime"] == ("x", "1 +- 0.15 x")
    assert limits["refuse_without_heartbeat"] == ("rad", "moved <= 0.005 rad")
    assert limits["pick_place_succeeds"] == ("rad", "end <= 0.01 rad")
    assert limits["pick_place_stop"] == ("s", "<= 0.5 s")
    assert limits["trajectory_tracking"] == limits["pick_place_tracking"] == (
        "rad", "rms<=0.006 max<=0.015 end<=0.01")
    assert limits["trajectory_timing"] == ("x", "1 +- 0.2 x") and limits["camera_latency"] == ("s", "|lag| <= 0.2 s")
    assert limits["gripper_moves"] == ("m", ">= 0.003 m") and limits["frame_age_moving"] == ("s", "<= 0.5 s")
    assert CHECKS[0].limit_text(Settings(connect_timeout_s=0.5)) == "<= 0.5 s"
    assert all(c.what and callable(c.run) for c in CHECKS)


def test_default_limits_are_the_bridges(driver):
    """The kit builds its bad commands against the URDF's limits: the ones the sim bridge checks."""
    mine, bridges = default_arm_limits(), driver.limits
    assert mine.names == bridges.names
    for field in ("lower", "upper", "velocity"):
        np.testing.assert_array_equal(getattr(mine, field), getattr(bridges, field))


# The checks that the faulty bridges outside FAULTS fail, each in its own test above.
FAILED_IN_THEIR_OWN_TESTS = {
    "without a working watchdog": ("watchdog_stop", "refuse_without_heartbeat"),
    "ChecksWidenedLimits": ("refuse_position_limit",),
    "ChecksTheFirstSegmentOnly": ("refuse_pick_place_gap", "refuse_pick_place_limit"),
    "ForgetsVersion1": ("refuse_version_1",),
    "RepeatsPickPlaceResults": ("pick_place_succeeds", "pick_place_stop"),
    "never answers": ("camera_frame", "refuse_bad_magic"),
    # tests/integration/test_envelope_refusals.py
    "without a safety envelope": ("refuse_gripper_below_table", "refuse_gripper_outside_box", "refuse_body_collision"),
}


def test_every_check_fails_at_least_one_faulty_bridge():
    failed = {name for *_, failing, _ in FAULTS.values() for name in failing}
    failed |= {name for *_, failing, _ in FAULTY_ROBOTS.values() for name in failing}
    failed |= {name for names in FAILED_IN_THEIR_OWN_TESTS.values() for name in names}
    assert failed <= set(CHECK_NAMES)
    assert set(CHECK_NAMES) <= failed, f"no faulty bridge fails {sorted(set(CHECK_NAMES) - failed)}"
