"""The bridge: a robot served over Zenoh as docs/zenoh_protocol.md says (section numbers are its own).

``Bridge(hardware, ...)`` is everything of the protocol that is the same for every robot: the
keys, the messages, the safety checks of §8 before anything moves, the heartbeat watchdog, the
states of §7, one execution (a trajectory or a pick-and-place) at a time and exactly one reply
per query. It serves any ``lfp_baxter.drivers.hardware.Hardware`` (joint states, a timed trajectory that
can be interrupted, the gripper, a camera frame, stop, limits, the clock, faults), whose
docstring maps each method to Baxter's ROS topics: the simulation's ``MujocoHardware`` (what
``lfp bridge`` serves, ``lfp_baxter.drivers.zenoh_remote.bridge.serve_sim``), or a Baxter's over ROS.

Threads. Zenoh runs the handlers (``_on_*``) on its own threads, several at once; besides those
there are the state publisher (joint states, status) and one executor per accepted command.
``_lock`` guards the bridge's own state (state, current execution, published status); the
hardware guards itself (the simulation: one lock, taken after ``_lock``, never before it).

Every handler answers exactly one reply, never ``reply_err``, and nothing escapes it: a failure is a
``reply`` with ``ok`` false and the reason (§6). Each query is dropped as soon as it is answered
(``_serving``): Zenoh finishes a query for the client only when the Query object goes away. A
query of protocol version 1 is answered in version 1's framing with a failed ``reply`` saying
that this bridge speaks version 2 (§9), so an old client shows why.
"""

from __future__ import annotations

import json
import logging
import math
import os
import re
import signal
import threading
import time
from typing import TYPE_CHECKING

import zenoh

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.hardware import Hardware
from lfp_baxter.drivers.zenoh_remote.wire import framing, messages
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.fields import ID_PATTERN
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config
from lfp_baxter.drivers.zenoh_remote.bridge.execution import Execution, result_message, run_on
from lfp_baxter.drivers.zenoh_remote.bridge.heartbeats import HeartbeatWatch
from lfp_baxter.drivers.zenoh_remote.wire.safety import check_pick_place_command, check_trajectory_command

if TYPE_CHECKING:
    from lfp_baxter.core.recording import RobotRecorder
    from lfp_baxter.core.types import JointTrajectory

log = logging.getLogger(__name__)

IDLE, EXECUTING, HOLDING, FAULT = messages.STATES
STOP_WAIT_S = 0.4  # the client waits 0.5 s for the stop reply


class Bridge:
    """Serve ``hardware`` as robot ``robot_id`` over Zenoh.

    ``config`` is a whole Zenoh configuration (a dict as ``keys.zenoh_config`` returns, e.g.
    with TLS and access control, or the path of a JSON5 file); by default
    ``zenoh_config("bridge", port)``: listen on tcp/127.0.0.1:port, no scouting. ``watchdog_s``:
    how long without a valid heartbeat stops a running command, and how fresh one must be to
    accept one (§7: 0.3 s). ``state_rate_hz``: joint-state rate. ``recorder`` logs what is
    served (frames, motions, refusals).

    The bridge opens the hardware when it starts (``Hardware.open``, which may be called more
    than once) and leaves it open when it closes: whoever made the hardware closes it. Use as a
    context manager, or ``start()`` and ``close()``; ``serve_forever()`` blocks until
    SIGINT/SIGTERM or ``close()``.
    """

    def __init__(
        self,
        hardware: Hardware,
        robot_id: str = "baxter",
        port: int = 7447,
        config: dict | str | os.PathLike | None = None,
        watchdog_s: float = 0.3,
        state_rate_hz: float = 50.0,
        status_period_s: float = 0.5,
        recorder: RobotRecorder | None = None,
    ) -> None:
        for name, value in (("watchdog_s", watchdog_s), ("state_rate_hz", state_rate_hz),
                            ("status_period_s", status_period_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not isinstance(hardware, Hardware):
            raise TypeError(f"hardware must be a lfp_baxter.drivers.hardware.Hardware, got {type(hardware).__name__}")
        self.hardware = hardware
        self.recorder = recorder
        self.keys = Keys(robot_id)
        self.zenoh_config = config if config is not None else zenoh_config("bridge", port)
        self.watchdog_s = float(watchdog_s)
        self.state_rate_hz = float(state_rate_hz)
        self.status_period_s = float(status_period_s)

        self._lock = threading.RLock()  # the bridge's state below
        self._state = IDLE  # idle | executing | holding; "fault" is derived (_fault_reason)
        self._detail = ""
        self._execution: Execution | None = None
        self._exclusive: str | None = None  # a simulation query that must not overlap a motion
        self._fault: str | None = None  # a failure the robot side itself did not report
        self._published: tuple[str, str] | None = None
        self._published_at = -math.inf
        self._heartbeats = HeartbeatWatch()

        self._session: zenoh.Session | None = None
        self._declared: list = []  # keep Zenoh's handles alive while serving
        self._token = None
        self._robot_open = False
        self._state_thread: threading.Thread | None = None
        self._stopping = threading.Event()  # stops the state thread
        self._shutdown = threading.Event()  # ends serve_forever
        self._closing = False
        self._close_lock = threading.Lock()

    @property
    def start_tolerance_rad(self) -> float:
        """§8.8: how far the first point may be from the measured position (the hardware's)."""
        return float(self.hardware.start_tolerance_rad)

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> Bridge:
        """Declare everything, start publishing, then declare the liveliness token (§7)."""
        if self._session is not None:
            return self
        self.hardware.open()
        if self.recorder is not None:
            self.hardware.recorder = self.recorder  # the motions it executes
            urdf = self.hardware.robot_urdf()
            if urdf is not None:
                self.recorder.log_setup(urdf)  # the robot model the motions move
        self._robot_open = True
        self._stopping.clear()
        self._shutdown.clear()
        self._closing = False
        try:
            session = self._session = zenoh.open(self._zenoh_config())
            k = self.keys
            self._joint_states = session.declare_publisher(k.joint_states)
            self._status_pub = session.declare_publisher(k.status)
            self._result_pub = session.declare_publisher(k.trajectory_result)
            self._pick_place_result_pub = session.declare_publisher(k.pick_place_result)
            self._declared = [self._joint_states, self._status_pub, self._result_pub, self._pick_place_result_pub,
                              session.declare_subscriber(k.heartbeat, self._heartbeats.on_sample)]
            queryables = [(k.trajectory, self._on_trajectory), (k.pick_place, self._on_pick_place),
                          (k.stop, self._on_stop), (k.gripper, self._on_gripper), (k.camera, self._on_camera)]
            if self.hardware.serves("reset_puck"):  # simulation only: a real robot has none
                queryables.append((k.sim_reset_puck, self._on_reset_puck))
            if self.hardware.serves("empty_scene"):
                queryables.append((k.sim_empty_scene, self._on_empty_scene))
            for key, handle in queryables:
                self._declared.append(session.declare_queryable(key, self._serving(key, handle)))
            self._publish_joint_state()
            self._publish_status(force=True)
            self._state_thread = threading.Thread(target=self._state_loop, daemon=True,
                                                  name=f"bridge-{k.robot_id}-state")
            self._state_thread.start()
            # Serving everything and publishing: now tell the client the bridge is there.
            self._token = session.liveliness().declare_token(k.alive)
        except BaseException:
            self.close()
            raise
        log.info("bridge for robot %r serving on %s", self.keys.robot_id,
                 self.zenoh_config if isinstance(self.zenoh_config, (str, os.PathLike))
                 else self.zenoh_config.get("listen", {}).get("endpoints"))
        return self

    def _zenoh_config(self) -> zenoh.Config:
        """A dict (as ``keys.zenoh_config`` returns) or the path of a JSON5 file (TLS, ACL)."""
        if isinstance(self.zenoh_config, (str, os.PathLike)):
            return zenoh.Config.from_file(str(self.zenoh_config))
        return zenoh.Config.from_json5(json.dumps(self.zenoh_config))

    def close(self) -> None:
        """Withdraw the token, stop a running command (holding the arm), close the session."""
        with self._close_lock:
            if self._session is None and not self._robot_open:
                return
            if self._token is not None:
                _quietly(self._token.undeclare)
                self._token = None
            with self._lock:
                self._closing = True  # refuses new commands from now on
                execution = self._execution
            if execution is not None:
                execution.request_stop("bridge shutting down")
                if execution.thread is not None:
                    execution.thread.join(timeout=5.0)
            _quietly(self.hardware.stop)
            self._stopping.set()
            if self._state_thread is not None:
                self._state_thread.join(timeout=2.0)
                self._state_thread = None
            session, self._session, self._declared = self._session, None, []
            if session is not None:
                _quietly(session.close)
            self._robot_open = False
            self._shutdown.set()
        log.info("bridge for robot %r closed", self.keys.robot_id)

    def __enter__(self) -> Bridge:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.close()

    def serve_forever(self) -> None:
        """Serve until SIGINT or SIGTERM (when called from the main thread) or ``close()``."""
        self.start()
        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                handlers[sig] = signal.signal(sig, lambda *_: self._shutdown.set())
        try:
            while not self._shutdown.wait(0.5):
                pass
        finally:
            for sig, previous in handlers.items():
                signal.signal(sig, previous)
            self.close()

    # -- state as the client sees it -----------------------------------------------------------
    @property
    def state(self) -> str:
        """idle, executing, holding or fault (what ``status`` publishes)."""
        return self._status()[0]

    def _clock(self) -> float:
        return self.hardware.clock()

    def _fault_reason(self) -> str | None:
        if self._fault is not None:
            return self._fault
        return self.hardware.fault()

    def _status(self) -> tuple[str, str]:
        with self._lock:
            fault = self._fault_reason()
            return (FAULT, fault) if fault else (self._state, self._detail)

    def _heartbeat_age(self) -> float | None:
        return self._heartbeats.age()

    # -- publications --------------------------------------------------------------------------
    def _state_loop(self) -> None:
        """Joint states at state_rate_hz; status on change and every status_period_s."""
        period = 1.0 / self.state_rate_hz
        next_time = time.monotonic()
        while not self._stopping.is_set():
            try:
                self._publish_joint_state()
                self._publish_status()
            except Exception:  # keep publishing whatever happens
                log.exception("state publisher")
            next_time += period
            delay = next_time - time.monotonic()
            if delay < 0:  # fell behind (the hardware was busy): carry on from now, no burst
                next_time, delay = time.monotonic(), 0.0
            self._stopping.wait(delay)

    def _publish_joint_state(self) -> None:
        try:
            state = self.hardware.joint_state()
        except DriverError:
            return  # the robot is in fault: the status says so and why
        self._joint_states.put(messages.encode_joint_state(state))

    def _publish_status(self, force: bool = False) -> None:
        with self._lock:
            current = self._status()
            now = time.monotonic()
            if not force and current == self._published and now - self._published_at < self.status_period_s:
                return
            self._published, self._published_at = current, now
            self._status_pub.put(messages.encode_status(messages.Status(*current, stamp=self._clock())))
        if current[0] == FAULT:
            log.debug("status fault: %s", current[1])

    # -- queries -------------------------------------------------------------------------------
    def _serving(self, key: str, handle):
        """Zenoh's callback for queryable ``key``: exactly one reply, whatever ``handle`` does."""

        def on_query(query: zenoh.Query) -> None:
            try:
                payload = query.payload
                data = b"" if payload is None else payload.to_bytes()
                try:
                    answer = handle(data)
                except Exception as error:  # a bug or an unexpected robot error: say so, keep serving
                    log.exception("handler for %s", key)
                    answer = _failed(f"bridge error: {type(error).__name__}: {error}")
                version = framing.peek_version(data)
                if version in framing.SUPERSEDED:  # §9: refused in the old client's own framing
                    why = framing.version_refusal(version)
                    answer = framing.refusal_for_version(
                        version, f"{why} (the arm was stopped anyway)" if key == self.keys.stop else why)
                # Reply on the queryable's own key: it is the query's key for a plain query
                # and, unlike a wildcard the client may have used, always a valid reply key.
                query.reply(key, answer)
            except Exception:
                log.exception("could not answer a query on %s", key)
            finally:
                # Finish the query now: Zenoh tells the client "no more replies" only when the
                # Query is dropped, and a reference kept anywhere (an exception's traceback, say,
                # that the driver keeps as last_error) would leave the client waiting until its
                # timeout.
                query.drop()

        return on_query

    def _refused(self, answer: bytes, why: str) -> bytes:
        log.debug("refused: %s", why)
        self._note(f"refused: {why}", warn=True)
        return answer

    def _note(self, text: str, warn: bool = False) -> None:
        if self.recorder is not None:
            self.recorder.log_event(text, self._clock(), warn=warn)

    def _on_trajectory(self, data: bytes) -> bytes:
        """§5 trajectory: decode, run the checks of §8 in order, start the executor, reply."""
        return self._on_command("trajectory", data, messages.decode_trajectory, messages.encode_trajectory_reply)

    def _on_pick_place(self, data: bytes) -> bytes:
        """§5 pick_place: decode, check every segment up front (§8), start the executor, reply."""
        return self._on_command("pick_place", data, messages.decode_pick_place, messages.encode_pick_place_reply)

    def _on_command(self, kind: str, data: bytes, decode, encode_reply) -> bytes:
        try:
            command = decode(data)
        except ProtocolError as error:
            request_id = _request_id(data, kind)  # a <kind>_reply if the request has an id at all
            answer = encode_reply(request_id, False, str(error)) if request_id else _failed(str(error))
            return self._refused(answer, str(error))
        segments = (command.trajectory,) if kind == "trajectory" else command.segments
        with self._lock:  # one decision at a time: two requests cannot both start
            refusal = self._command_refusal()  # §8.1: state and heartbeat
            if refusal is None:
                try:
                    current = self.hardware.arm_position()
                    # §8.2-8.8 against the arm's own limits, never the client's.
                    if kind == "trajectory":
                        check_trajectory_command(command.trajectory, self.hardware.limits, current,
                                                 self.start_tolerance_rad)
                    else:
                        check_pick_place_command(command.segments, self.hardware.limits, current,
                                                 self.start_tolerance_rad)
                except CommandRefused as error:
                    refusal = str(error) or f"{kind} refused"
                except DriverError as error:
                    refusal = f"cannot read the arm's position: {error}"
            if refusal is not None:
                return self._refused(encode_reply(command.id, False, refusal), refusal)
            self._begin(Execution(kind, command.id, segments))
        return encode_reply(command.id, True)

    def _command_refusal(self) -> str | None:
        if self._closing:
            return "bridge shutting down"
        fault = self._fault_reason()
        if fault:
            return f"bridge in fault: {fault}"
        if self._execution is not None:
            return f"busy: executing {self._execution.kind} {self._execution.id}"
        if self._exclusive is not None:
            return f"busy: {self._exclusive}"
        age = self._heartbeat_age()
        if age is None:
            return f"no client heartbeat received yet (one is needed within the last {self.watchdog_s:g} s)"
        if age > self.watchdog_s:
            return f"no valid client heartbeat in the last {self.watchdog_s:g} s (the last came {age:.2f} s ago)"
        return None

    def _on_stop(self, data: bytes) -> bytes:
        """§5 stop: stop first, whatever the payload; then parse it; reply."""
        with self._lock:
            execution = self._execution
        mine = execution is not None and execution.request_stop("stop requested", final=False)
        error = None
        reason = ""
        try:
            reason = messages.decode_stop(data).reason
        except ProtocolError as problem:
            error = f"{problem} (the arm was stopped anyway)"
        finally:
            if mine:  # the result names the client's reason
                execution.finish_reason(f"stop requested: {reason}" if reason else "stop requested")
        if execution is not None and execution.thread is not None:
            execution.thread.join(timeout=STOP_WAIT_S)  # the executor holds the arm and reports
        self.hardware.stop()  # command the measured position (allowed in fault too)
        log.log(logging.INFO if execution else logging.DEBUG, "stop (%s)%s", reason or "no reason given",
                f": {execution.kind} {execution.id}" if execution else ", arm idle")
        if error is not None:
            return self._refused(_failed(error), error)
        return messages.encode_reply(True)

    def _on_gripper(self, data: bytes) -> bytes:
        """§5 gripper: accepted in every state but fault; replies when the fingers have moved."""
        try:
            command = messages.decode_gripper(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))
        fault = self._fault_reason()
        if fault:
            return self._refused(_failed(f"bridge in fault: {fault}"), fault)
        try:
            self.hardware.gripper(command)
        except DriverError as error:  # if this put the robot in fault, the status turns to fault
            self._publish_status()
            return self._refused(_failed(f"gripper: {error}"), str(error))
        return messages.encode_reply(True)

    def _on_camera(self, data: bytes) -> bytes:
        """§5 frame_request: the latest camera frame, as the camera gives it (arm not removed)."""
        try:
            messages.decode_frame_request(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))
        try:
            frame = self.hardware.camera_frame()
            image, stamp = frame.image, frame.stamp
        except DriverError as error:
            return self._refused(_failed(f"no frame: {error}"), str(error))
        if self.recorder is not None:
            self.recorder.log_camera_frame(image, stamp)
        return messages.encode_frame(image, stamp)

    def _on_reset_puck(self, data: bytes) -> bytes:
        """sim/reset_puck: the puck into a cell, the arm set where the client's planner put it."""
        try:
            request = messages.decode_reset_puck(data)
            arm = request.arm_position
            if arm is not None:  # the arm's own limits (its joint count too), as for a trajectory
                self.hardware.limits.check_positions(arm, "reset_puck.arm_position")
        except (ProtocolError, DriverError) as error:
            return self._refused(_failed(str(error)), str(error))
        return self._exclusively("reset_puck", lambda: self.hardware.reset_puck(request.cell, arm),
                                 lambda _: messages.encode_reply(True))

    def _on_empty_scene(self, data: bytes) -> bytes:
        """sim/empty_scene: grid image and background, the sim's state put back afterwards."""
        try:
            messages.decode_empty_scene_request(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))
        return self._exclusively("empty_scene", self.hardware.empty_scene, messages.encode_empty_scene)

    def _exclusively(self, what: str, job, encode) -> bytes:
        """Run a simulation query that moves things, with no command executing meanwhile."""
        with self._lock:
            busy = (f"busy: executing {self._execution.kind} {self._execution.id}" if self._execution is not None
                    else f"busy: {self._exclusive}" if self._exclusive is not None else None)
            if busy is None:
                self._exclusive = what
        if busy is not None:
            return self._refused(_failed(f"{what}: {busy}"), busy)
        try:
            return encode(job())
        except DriverError as error:
            self._publish_status()
            return self._refused(_failed(f"{what}: {error}"), str(error))
        finally:
            with self._lock:
                self._exclusive = None

    # -- watchdog -------------------------------------------------------------------------------
    def _keep_going(self, execution: Execution) -> bool:
        """Asked by the hardware every ~20 ms while it moves: stop requested, or watchdog?"""
        if execution.stop_reason is not None:
            return False
        age = self._heartbeat_age()
        if age is None or age > self.watchdog_s:
            lost = "none received" if age is None else f"none for {age:.2f} s"
            if execution.request_stop(f"client heartbeat lost: {lost} (watchdog {self.watchdog_s:g} s)"):
                log.warning("%s %s: client heartbeat lost, stopping", execution.kind, execution.id)
            return False
        return True

    # -- execution -----------------------------------------------------------------------------
    def _begin(self, execution: Execution) -> None:
        """Called with _lock held, after every check passed."""
        execution.started = self._clock()
        self._execution = execution
        self._state, self._detail = EXECUTING, execution.id
        execution.thread = threading.Thread(target=self._execute, args=(execution,), daemon=True,
                                            name=f"bridge-{self.keys.robot_id}-{execution.kind}")
        execution.thread.start()
        self._publish_status()
        log.info("executing %s %s (%.2f s)", execution.kind, execution.id, execution.duration)
        self._note(f"executing {execution.kind} {execution.id} ({execution.duration:.2f} s)")

    def _execute(self, execution: Execution) -> None:
        """The executor: run the command on the robot's own clock, then publish the result."""
        try:
            if run_on(self.hardware, execution, lambda: self._keep_going(execution)):
                outcome, error = "succeeded", None
            else:
                execution.reason_final.wait(0.1)  # a stop handler may still be parsing its reason
                outcome, error = "stopped", execution.stop_reason or "stopped"
        except DriverError as problem:  # tracking failed or the robot failed: it may be in fault now
            outcome, error = "aborted", str(problem) or type(problem).__name__
        except Exception as problem:  # not the robot's own error: the arm is in an unknown state
            outcome, error = "aborted", f"bridge error: {type(problem).__name__}: {problem}"
            log.exception("%s %s", execution.kind, execution.id)
            with self._lock:
                self._fault = error
        if outcome == "aborted":
            _quietly(self.hardware.stop)  # hold wherever the arm ended up
        if error is not None and execution.kind == "pick_place":
            name = messages.SEGMENTS[execution.segment - 1]
            error = f"{error} (in segment {execution.segment}, {name})"
        try:
            final = self.hardware.arm_position()
        except DriverError:
            final = execution.segments[-1].positions[-1] * math.nan  # unknown: the result cannot be sent
        with self._lock:
            self._execution = None
            self._state = IDLE if outcome == "succeeded" else HOLDING
            self._detail = f"{execution.kind} {execution.id} {outcome}" + (f": {error}" if error else "")
            try:
                publisher = self._result_pub if execution.kind == "trajectory" else self._pick_place_result_pub
                publisher.put(result_message(execution, outcome, error, final, self._clock()))
            except Exception as problem:  # e.g. a measured position that is not finite
                log.exception("%s %s: cannot publish the result", execution.kind, execution.id)
                self._fault = f"cannot publish the result of {execution.kind} {execution.id}: {problem}"
            self._publish_status()
        # A state measured after the result, at once: the client waits for one before it looks.
        _quietly(self._publish_joint_state)
        log.info("%s %s %s%s", execution.kind, execution.id, outcome, f": {error}" if error else "")


# -- helpers -----------------------------------------------------------------------------------


def _failed(error: str) -> bytes:
    """A ``reply`` with ok false; the reason must not be empty (§5)."""
    return messages.encode_reply(False, error or "refused")


def _request_id(data: bytes, kind: str) -> str | None:
    """The id of a ``kind`` request that did not decode, if its header has a valid one."""
    try:
        request_id = framing.decode(data, expect=kind).header.get("id")
    except ProtocolError:
        return None
    if isinstance(request_id, str) and re.fullmatch(ID_PATTERN, request_id):
        return request_id
    return None


def _quietly(call) -> None:
    try:
        call()
    except Exception:
        log.exception("ignored during shutdown/stop")
