"""A robot behind a Zenoh bridge, as ``Hardware``: the wire client (docs/zenoh_protocol.md).

Everything above the hardware (planning, arm removal, the closed loop) runs on this side, in
``GridArmDriver``; the bridge next to the robot receives whole timed trajectories and
pick-and-places, answers camera queries and streams joint states; it never plans.

Nothing the bridge does can hang the caller: every query has a timeout, a result is awaited
only while the bridge's liveliness token stands (a killed bridge is noticed within about a
second) and its joint states keep coming (a bridge that hangs with its token up is noticed
within ``max_state_age_s``), and ``recover`` waits for a bridge that answers again. A frame
that is not new is refused (``StaleFrameError``): one older than ``max_frame_age_s`` on the
robot's clock, one stamped before the frame before it, or an image given before while the arm
stood elsewhere or before a pick-and-place carried the puck (an old frame re-stamped: a camera's
image of a changed scene is a new image).
"""

from __future__ import annotations

import itertools
import logging
import time

import numpy as np

from lfp_baxter.core.errors import (BridgeLostError, ConnectionLostError, DriverError,
                                    DriverTimeoutError, NotConnectedError, NotServedError, StaleFrameError)
from lfp_baxter.core.types import EmptyScene, GripperCommand, JointState, JointTrajectory
from lfp_baxter.drivers.hardware import CameraFrame, KeepGoing, PickPlaceMotion, PickPlaceReport
from lfp_baxter.drivers.zenoh_remote.client.abandoned import AbandonedCommands
from lfp_baxter.drivers.zenoh_remote.client.bridge_robot import RobotNamedByBridge
from lfp_baxter.drivers.zenoh_remote.client.frames import FramesSeen
from lfp_baxter.drivers.zenoh_remote.client.recovery import (await_no_fault, motion_failure, recent_fault,
                                                              refusal, until_it_works, why_no_states)
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys

__all__ = ["ZenohHardware"]

GRIPPER_TIMEOUT_S = 3.0  # how long a bridge may take for one gripper event (docs/zenoh_protocol.md §5)
# The bridge's refusals for want of this client's heartbeats (§8.1), and how long they are retried.
HEARTBEAT_REFUSALS = ("no client heartbeat received yet", "no valid client heartbeat")
HEARTBEAT_ROUTE_S = 2.0

log = logging.getLogger(__name__)


class ZenohHardware(RobotNamedByBridge):
    """The client end of a bridge (``transport.BridgeLink``: the session, the token, heartbeats,
    states and results) and what its messages mean for the hardware interface; the robot is
    the one the bridge names (``bridge_robot``)."""

    def __init__(self, link: ZenohLink | None = None) -> None:
        self.link = link or ZenohLink()
        self.keys = Keys(self.link.robot_id)
        self._bridge: BridgeLink | None = None
        self._arm_after_command: tuple[np.ndarray, float, float | None] | None = None  # (position, replied, first state after)
        self._commands_sent = 0  # queries that may change the scene (all but camera frames)
        self._last_frame: tuple[int, CameraFrame] | None = None  # (commands sent then, frame)
        self._frames_seen: FramesSeen | None = None  # what tells an old frame re-stamped
        self._frames = itertools.count()
        self._served: dict[str, bool] = {}
        self._abandoned = AbandonedCommands()  # commands whose reply never came

    # -- lifecycle -----------------------------------------------------------------------------
    def open(self) -> None:
        if self._bridge is not None:
            return
        link = self.link
        self._bridge = BridgeLink(link.zenoh_config(), link.robot_id, where=link.endpoint,
                                  heartbeat_period_s=link.heartbeat_period_s, heartbeats_on=True)
        self.wait_for_bridge(link.connect_timeout_s)
        self.learn_robot(self._bridge, link.connect_timeout_s)
        self._frames_seen = FramesSeen(self.arm_joint_names)

    def close(self) -> None:
        bridge, self._bridge = self._bridge, None
        if bridge is not None:
            bridge.close()

    def wait_for_bridge(self, timeout_s: float, since: float | None = None) -> None:
        """Until the bridge's token stands and a joint state is fresh (with ``since``: one that
        arrived after that time; after a fault, the last state may still look fresh and a dead
        bridge's token may not be withdrawn yet)."""
        bridge = self._open_bridge()

        def ready() -> bool:
            latest = bridge.latest_state()
            return bool(bridge.alive and bridge.fresh_state(self.link.max_state_age_s) is not None
                        and (since is None or latest.at > since))

        if not bridge.wait_until(ready, timeout_s):
            what = "no liveliness token" if not bridge.alive else "no joint states"
            raise NotConnectedError(f"no bridge for robot {self.link.robot_id!r} at {self.link.endpoint}: "
                                    f"{what} within {timeout_s:.1f} s")
        bridge.clear_lost()
        if self._frames_seen is not None:
            self._frames_seen.clear()

    def recover(self, rest_position: np.ndarray | None = None) -> None:
        """Wait for a bridge that answers again (restarted, its link back: at most
        ``link.transient_timeout_s``), stop a command it runs that this client gave up on
        (``abandoned``), wait for its robot to leave fault
        (``recovery.await_no_fault``: one that passes by itself, a topic that dropped, at most
        ``link.transient_timeout_s``; one the operator clears, an e-stop, at most
        ``link.operator_timeout_s``; logged every few seconds) and for joint states, then open the
        gripper (whatever it held is let go), all again while that fails (``recovery.until_it_works``)."""
        self._open_bridge()

        def ready_and_open() -> None:
            await_no_fault(self._bridge, self.link, since=time.monotonic())
            self.wait_for_bridge(self.link.connect_timeout_s, since=time.monotonic())
            self._abandoned.stop_executing(self._bridge, self.stop)
            self.gripper(GripperCommand(1.0))

        until_it_works(ready_and_open, "find the bridge free of faults and open the gripper",
                       self.link.transient_timeout_s)

    def fault(self) -> str | None:
        if self._bridge is None:
            return "not connected"
        try:
            self._bridge.require_alive()
        except BridgeLostError as error:
            return str(error)
        return None

    def describe(self) -> dict:
        return {"backend": "zenoh", "robot_id": self.link.robot_id, "endpoint": self.link.endpoint}

    # -- queries ---------------------------------------------------------------------------------
    def _open_bridge(self) -> BridgeLink:
        if self._bridge is None:
            raise NotConnectedError("the Zenoh hardware is not open")
        return self._bridge

    def query(self, key: str, payload: bytes, timeout_s: float) -> bytes:
        """The bridge's reply to one query; BridgeLostError, NotServedError (nothing serves
        ``key``) or DriverTimeoutError otherwise. Nothing serving a key that every bridge serves
        (all but the simulation's) is a bridge gone under the query: ConnectionLostError."""
        bridge = self._open_bridge()
        if key != self.keys.camera:
            self._commands_sent += 1
        try:
            return bridge.query(key, payload, timeout_s)
        except NotServedError as error:
            if key in (self.keys.sim_reset_puck, self.keys.sim_empty_scene):
                raise
            raise ConnectionLostError(f"{error}, which every bridge serves: the bridge went away under the "
                                      "query (its liveliness token not yet seen withdrawn)") from None

    @staticmethod
    def _check_reply(answer, what: str) -> None:
        if isinstance(answer, wire.Reply) and not answer.ok:
            raise refusal(f"{what} refused by the bridge: {answer.error}", answer.error)

    def serves(self, name: str) -> bool:
        """``reset_puck`` and ``empty_scene``: a simulation bridge's queries, asked once with an
        empty payload (refused at once by a bridge that serves the key; no reply from one that
        does not)."""
        key = {"reset_puck": self.keys.sim_reset_puck, "empty_scene": self.keys.sim_empty_scene}.get(name)
        if key is None:
            return super().serves(name)
        if name not in self._served:
            try:
                self.query(key, b"", self.link.query_timeout_s)
                self._served[name] = True
            except NotServedError:
                self._served[name] = False
        return self._served[name]

    # -- state ---------------------------------------------------------------------------------
    def _fresh_state(self) -> JointState:
        bridge = self._open_bridge()
        state = bridge.fresh_state(self.link.max_state_age_s)
        if state is None:
            bridge.require_alive()
            raise StaleFrameError(f"no joint state from the bridge in the last {self.link.max_state_age_s} s")
        return state

    def clock(self) -> float:
        """The bridge's clock now: the newest state's stamp plus the time since it arrived."""
        now = None if self._bridge is None else self._bridge.bridge_now()
        return 0.0 if now is None else now

    def joint_state(self) -> JointState:
        """The newest joint state, with the arm where the last command's result left it until a
        state read after that result has come (a state published before the motion ended can
        still be on its way; arm removal must mask the arm where it is)."""
        state = self._fresh_state()
        after = self._arm_after_command
        if after is None:
            return state
        arrived = self._bridge.latest_state().at
        position, replied, first = after
        # The bridge's state thread and its handlers run apart: the first state to come after the
        # reply may have been read before the arm was set (on a loaded machine it is, at times);
        # the one after it was read after.
        if first is None and arrived > replied:
            first = arrived
            self._arm_after_command = (position, replied, first)
        if first is not None and arrived > first:
            self._arm_after_command = None
            return state
        index = {name: i for i, name in enumerate(state.names)}
        position_now, velocity = state.position.copy(), state.velocity.copy()
        for name, q in zip(self.arm_joint_names, position):
            position_now[index[name]], velocity[index[name]] = q, 0.0
        return JointState(state.names, position_now, velocity, state.stamp)

    def _await_new_states(self, count: int = 2) -> None:
        """Wait until ``count`` joint states have arrived from now on: the later ones were read
        after whatever the bridge just did (its state thread and its handlers run apart)."""
        bridge, after = self._open_bridge(), time.monotonic()
        for _ in range(count):
            try:
                after = bridge.next_state(self.link.max_state_age_s, after=after).at + 1e-9
            except DriverTimeoutError:
                bridge.require_alive()
                raise StaleFrameError(f"no joint state from the bridge in the last {self.link.max_state_age_s} s") from None

    def camera_frame(self, max_age_s: float | None = None) -> CameraFrame:
        """The camera's latest frame; StaleFrameError if it is older than ``max_age_s``. While
        nothing was sent since the last frame and the robot's clock has not moved on by a camera
        frame, that frame is still the camera's latest and is given again."""
        max_age = self.link.max_frame_age_s if max_age_s is None else max_age_s
        last = self._last_frame
        if last is not None and last[0] == self._commands_sent:
            latest = self._bridge.latest_state() if self._bridge is not None else None
            newest = latest.message.stamp if latest is not None else -np.inf
            if newest - last[1].stamp <= self.link.frame_period_s and self.clock() - last[1].stamp <= max_age:
                return last[1]
        # The arm is at rest when the robot looks (after its commands' results): the state read
        # as the frame is asked for is the one the frame shows.
        state = self.joint_state()
        answer = wire.decode_frame_answer(self.query(self.keys.camera, wire.encode_frame_request(),
                                                     self.link.query_timeout_s))
        if isinstance(answer, wire.Reply) and not answer.ok:
            # A frame request has nothing to refuse: the camera failed (a robot fault, handed back).
            raise StaleFrameError(f"the bridge has no camera frame: {answer.error}")
        age = self.clock() - answer.stamp
        if age > max_age:
            raise StaleFrameError(f"the camera frame is {age:.3f} s old (at most {max_age} s allowed)")
        self._frames_seen.check_new(answer.image, answer.stamp, state)
        frame = CameraFrame(answer.image, answer.stamp, state, key=("frame", next(self._frames)))
        self._last_frame = (self._commands_sent, frame)
        return frame

    # -- commands ------------------------------------------------------------------------------
    def follow(self, trajectory: JointTrajectory, keep_going: KeepGoing | None = None) -> bool:
        """Send one trajectory and wait for its result, for as long as the bridge lives."""
        request_id = wire.new_request_id()
        result = self._command("trajectory", request_id, wire.encode_trajectory(request_id, trajectory),
                               wire.decode_trajectory_answer, trajectory.duration, keep_going)
        if result.outcome == "stopped" and keep_going is not None:
            return False
        if result.outcome != "succeeded":
            raise motion_failure(f"trajectory {request_id} {result.outcome}: {result.error}", result.error,
                                  self._state_was_missing(result))
        return True  # where the arm ended: the result's final position (joint_state)

    def pick_place(self, motion: PickPlaceMotion, keep_going: KeepGoing | None = None) -> PickPlaceReport:
        """The whole motion as one ``pick_place`` message (protocol v2), executed by the bridge
        as one unit: to the grasp, close, carry, open, retract."""
        segments = motion.segments()
        # the states the bridge streams while the arm moves, for a recording
        recording = None if self.recorder is None else self._open_bridge().record_states(self.recorder.motion_period_s)
        try:
            request_id = wire.new_request_id()
            # The gripper may take up to its 3 s timeout at each of its two events (§5 gripper).
            allowance = sum(segment.duration for segment in segments) + 2 * GRIPPER_TIMEOUT_S
            result = self._command("pick_place", request_id, wire.encode_pick_place(request_id, segments),
                                   wire.decode_pick_place_answer, allowance, keep_going)
        finally:
            kept = [] if recording is None else recording.stop()
            if kept and self.recorder is not None:
                self.recorder.log_motion(kept[0].names, np.array([k.stamp for k in kept]),
                                         np.stack([k.position for k in kept]))
        if result.outcome == "stopped" and keep_going is not None:
            return PickPlaceReport(False, result.segment, result.closed_on_object, result.duration)
        if result.outcome != "succeeded":
            raise motion_failure(f"pick_place {request_id} {result.outcome} in segment {result.segment} "
                                  f"({wire.SEGMENTS[result.segment - 1]}): {result.error}", result.error,
                                  self._state_was_missing(result))
        return PickPlaceReport(True, 3, result.closed_on_object, result.duration)

    def _command(self, kind: str, request_id: str, payload: bytes, decode_answer, duration: float,
                 keep_going: KeepGoing | None = None):
        """Send a trajectory or pick_place request; wait for its result while the bridge's token
        stands, at most ``duration`` + result_margin_s (a False from ``keep_going`` sends a stop
        and waits for the stopped result). Refused: ``recovery.refusal``."""
        def ask():
            try:
                return decode_answer(self.query(getattr(self.keys, kind), payload, self.link.query_timeout_s))
            except DriverTimeoutError:
                self._abandoned.add(request_id)  # a bridge only held up may still start it (abandoned.py)
                raise

        answer = self._past_abandoned(ask)
        # A bridge just (re)started may not hear this client's heartbeats for a moment (Zenoh
        # routes them once it has the bridge's subscription): a refusal for that changes nothing
        # on the robot, so the request is sent again, for a bounded time.
        heard_by = time.monotonic() + HEARTBEAT_ROUTE_S
        while not answer.ok and answer.error.startswith(HEARTBEAT_REFUSALS) and time.monotonic() < heard_by:
            time.sleep(self.link.heartbeat_period_s)
            answer = ask()
        if not answer.ok:
            raise refusal(f"{kind} refused by the bridge: {answer.error}", answer.error)
        bridge = self._open_bridge()
        allowed = duration + self.link.result_margin_s
        deadline, stopping = time.monotonic() + allowed, False
        while True:
            try:
                arrived = bridge.wait_for_result(request_id, min(max(deadline - time.monotonic(), 0.0), 0.02))
                break
            except DriverTimeoutError:
                if time.monotonic() >= deadline:
                    raise DriverTimeoutError(f"no result for {kind} {request_id} within {allowed:.1f} s") from None
                if bridge.fresh_state(self.link.max_state_age_s) is None:  # it hangs, or its robot went quiet
                    bridge.require_alive()
                    self.stop()  # best effort, bounded: the bridge's watchdog holds the arm without it
                    raise StaleFrameError(f"no joint state from the bridge in the last {self.link.max_state_age_s} s "
                                          f"while it executed {kind} {request_id}{why_no_states(self._open_bridge())}") from None
                if keep_going is not None and not stopping and not keep_going():
                    stopping = True
                    self.stop()
        bridge.forget_result(request_id)
        result = arrived.message
        # A state measured after the result: every joint where the command left it (a state from
        # before can still be on its way, the fingers mid-way), so arm removal masks the robot as
        # the next frame shows it.
        if not bridge.wait_until(lambda: (latest := bridge.latest_state()) is not None
                                 and latest.message.stamp >= result.stamp, self.link.max_state_age_s):
            bridge.require_alive()
            raise StaleFrameError(f"no joint state from the bridge after the result of {kind} {request_id} "
                                  f"within {self.link.max_state_age_s} s")
        self._arm_after_command = None
        return result

    def _past_abandoned(self, ask):
        """``ask()``'s answer; asked again where it was refused as busy with a command this client
        gave up on, once that is stopped (abandoned.py)."""
        answer = ask()
        if not answer.ok and self._abandoned.busy_with(answer.error):
            self._abandoned.stop_executing(self._open_bridge(), self.stop, answer.error)
            answer = ask()
        return answer

    def _state_was_missing(self, result) -> bool:
        """Did ``result`` end while the robot's state was missing (see ``recovery.motion_failure``)?"""
        fault = recent_fault(self._open_bridge())
        return result.final_position is None or (fault is not None and fault.transient_fault)

    def gripper(self, command: GripperCommand) -> bool:
        """Move the fingers; the bridge's reply does not say whether they hold something (False)."""
        answer = wire.decode_reply(self.query(self.keys.gripper, wire.encode_gripper(command),
                                              self.link.slow_query_timeout_s))
        self._check_reply(answer, "gripper command")
        return False

    def stop(self) -> None:
        try:
            self.query(self.keys.stop, wire.encode_stop("client stop()"), self.link.query_timeout_s)
        except DriverError:
            pass  # stopping is best effort; the bridge's watchdog stops the arm without us

    # -- simulation bridges only -----------------------------------------------------------------
    def reset_puck(self, cell, arm_position: np.ndarray | None = None) -> None:
        def ask():
            return wire.decode_reply(self.query(self.keys.sim_reset_puck, wire.encode_reset_puck(cell, arm_position),
                                                self.link.slow_query_timeout_s))

        answer = self._past_abandoned(ask)
        self._check_reply(answer, f"reset_puck({cell})")
        if arm_position is not None:  # the arm is where it was set: no need to wait for a state that says so
            self._arm_after_command = (np.asarray(arm_position, dtype=float), time.monotonic(), None)
        else:
            self._await_new_states()

    def empty_scene(self) -> EmptyScene:
        answer = wire.decode_empty_scene_answer(self.query(self.keys.sim_empty_scene,
                                                           wire.encode_empty_scene_request(),
                                                           self.link.slow_query_timeout_s))
        self._check_reply(answer, "empty scene capture")
        return answer
