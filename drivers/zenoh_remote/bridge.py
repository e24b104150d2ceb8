"""The simulation bridge: a connected MujocoSimDriver served over Zenoh, as the protocol says.

``docs/zenoh_protocol.md`` is the specification (section numbers below are its own). This is the
stand-in for the Baxter bridge and the template for it: a real bridge keeps the Zenoh side as it
is and puts ROS where this one calls the driver:

=====================  ===========================================  ===========================================
protocol               here (simulation)                            real Baxter bridge (ROS)
=====================  ===========================================  ===========================================
joint_states (pub)     ``driver.read_joint_state()`` at 50 Hz       forward each ``/robot/joint_states`` message
trajectory (query)     ``driver.follow(...)`` in a worker thread    FollowJointTrajectory goal (right limb's
                                                                    joint trajectory action server)
stop / watchdog        ``keep_going()`` returns False: the arm      cancel the goal, command the measured
                       holds the measured position                  position
trajectory_result      what ``follow`` returned or raised           the action's result / cancellation
gripper (query)        ``driver.command_gripper``                   the electric gripper's command topic
camera (query)         ``driver.render("camera")``: the raw frame   the latest ``sensor_msgs/Image`` (rgb8)
sim/* (queries)        ``driver.reset_puck``,                       not declared: a real bridge has none
                       ``driver.capture_empty_scene``
status "fault"         the driver in ERROR (a failed sim command)   robot disabled, e-stop, ROS error
clock (every stamp)    simulated time, ``driver.data.time``         ROS time
=====================  ===========================================  ===========================================

Threads. Zenoh runs the handlers (``_on_*``) on its own threads, several at once; besides those
there are the state publisher (joint states, status), one executor per accepted trajectory and
one "GL" worker that does everything that may render.

* ``_sim_lock`` guards every use of the simulation (MuJoCo is not thread safe): the state
  thread, the handlers and the executor, which holds it only while it steps one chunk of
  ``check_every_s`` of simulated time, so the others get in between.
* ``_lock`` guards the bridge's own state (state, current execution, published status). It may
  be taken before ``_sim_lock``, never while holding it.
* MuJoCo's offscreen OpenGL contexts belong to one thread at a time. ``start()`` releases them
  from the calling thread (which connected the driver, so its contexts are current there) and
  from then on only the GL worker renders; ``close()`` releases them again, so the caller can
  render after the bridge is gone. Call ``start()`` from the thread that last rendered.

Every handler answers exactly one reply, never ``reply_err``, and nothing escapes it: a failure is a
``reply`` with ``ok`` false and the reason (§6). Each query is dropped as soon as it is answered
(``_serving``): Zenoh finishes a query for the client only when the Query object goes away.

Simulation specifics: the clock only advances while the sim steps (a trajectory, a gripper
command), so stamps stay put while the arm is idle; a stopped arm is stepped to rest at once (not
paced); the driver treats a gripper close with no puck between the fingers as a fault (ERROR).
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import os
import re
import signal
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import TYPE_CHECKING

import zenoh

from drivers.base import Lifecycle
from drivers.errors import DriverError
from drivers.zenoh_remote import framing, messages
from drivers.zenoh_remote.errors import CommandRefused, ProtocolError
from drivers.zenoh_remote.fields import ID_PATTERN
from drivers.zenoh_remote.keys import Keys, zenoh_config
from drivers.zenoh_remote.safety import check_trajectory_command

if TYPE_CHECKING:
    from drivers.mujoco_sim import MujocoSimDriver
    from drivers.recording import RobotRecorder
    from drivers.types import JointTrajectory

log = logging.getLogger(__name__)

IDLE, EXECUTING, HOLDING, FAULT = messages.STATES
CAMERA_TIMEOUT_S = 0.9  # the client waits 1 s for a frame (§6)
SIM_QUERY_TIMEOUT_S = 9.0  # ... and 10 s for the simulation queries
STOP_WAIT_S = 0.4  # the client waits 0.5 s for the stop reply


class _Execution:
    """One accepted trajectory while it runs: its id, and why it must stop (once asked)."""

    def __init__(self, request_id: str, trajectory: JointTrajectory) -> None:
        self.id = request_id
        self.trajectory = trajectory
        self.stop_reason: str | None = None  # set once, by stop, the watchdog or close
        self.reason_final = threading.Event()  # the stop reason will not change any more
        self.thread: threading.Thread | None = None
        self._guard = threading.Lock()

    def request_stop(self, reason: str, final: bool = True) -> bool:
        """Ask the executor to stop; True if this was the first request (its reason counts)."""
        with self._guard:
            if self.stop_reason is not None:
                return False
            self.stop_reason = reason
        if final:
            self.reason_final.set()
        return True

    def finish_reason(self, reason: str) -> None:
        """The stop handler's reason, once it has parsed the stop message."""
        self.stop_reason = reason
        self.reason_final.set()


class SimBridge:
    """Serve ``driver`` (a connected MujocoSimDriver) as robot ``robot_id`` over Zenoh.

    ``config`` is a whole Zenoh configuration (a dict as ``zenoh_config`` returns, e.g.
    with TLS and access control); by default ``zenoh_config("bridge", port)``: listen
    on tcp/127.0.0.1:port, no scouting. ``watchdog_s``: how long without a valid heartbeat
    stops a running trajectory, and how fresh one must be to accept a trajectory (§7: 0.3 s).
    ``realtime_factor``: simulated time runs at most this many times as fast as wall time while
    a trajectory executes (0: as fast as the CPU can). ``state_rate_hz``: joint-state rate.

    The bridge neither connects nor closes the driver. Use as a context manager, or ``start()``
    and ``close()``; ``serve_forever()`` blocks until SIGINT/SIGTERM or ``close()``.
    """

    def __init__(
        self,
        driver: MujocoSimDriver,
        robot_id: str = "baxter",
        port: int = 7447,
        config: dict | str | os.PathLike | None = None,
        watchdog_s: float = 0.3,
        realtime_factor: float = 0.0,
        state_rate_hz: float = 50.0,
        check_every_s: float = 0.02,
        status_period_s: float = 0.5,
        recorder: RobotRecorder | None = None,
    ) -> None:
        for name, value in (("watchdog_s", watchdog_s), ("state_rate_hz", state_rate_hz),
                            ("check_every_s", check_every_s), ("status_period_s", status_period_s)):
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        if not (isinstance(realtime_factor, (int, float)) and math.isfinite(realtime_factor)
                and realtime_factor >= 0):
            raise ValueError(f"realtime_factor must be a finite number >= 0, got {realtime_factor!r}")
        self.driver = driver
        self.recorder = recorder  # logs what is served: frames, motions, resets, refusals
        self.keys = Keys(robot_id)
        self.zenoh_config = config if config is not None else zenoh_config("bridge", port)
        self.watchdog_s = float(watchdog_s)
        self.realtime_factor = float(realtime_factor)  # read per trajectory: may be changed between
        self.state_rate_hz = float(state_rate_hz)
        self.check_every_s = float(check_every_s)
        self.status_period_s = float(status_period_s)
        # §8.8: how far the first point may be from the measured position (0.02 rad in the sim).
        self.start_tolerance_rad = float(driver.config.trajectory_start_tolerance_rad)

        self._sim_lock = threading.Lock()  # every use of the simulation
        self._lock = threading.RLock()  # the bridge's state below; never taken while holding _sim_lock
        self._state = IDLE  # idle | executing | holding; "fault" is derived (_fault_reason)
        self._detail = ""
        self._execution: _Execution | None = None
        self._fault: str | None = None  # a failure the driver itself did not record
        self._published: tuple[str, str] | None = None
        self._published_at = -math.inf
        self._last_heartbeat: float | None = None  # time.monotonic() of the last valid arrival
        self._heartbeat: messages.Heartbeat | None = None

        self._session: zenoh.Session | None = None
        self._declared: list = []  # keep Zenoh's handles alive while serving
        self._token = None
        self._gl: ThreadPoolExecutor | None = None
        self._state_thread: threading.Thread | None = None
        self._stopping = threading.Event()  # stops the state thread
        self._shutdown = threading.Event()  # ends serve_forever
        self._closing = False
        self._close_lock = threading.Lock()

    # -- lifecycle -----------------------------------------------------------------------------
    def start(self) -> SimBridge:
        """Declare everything, start publishing, then declare the liveliness token (§7)."""
        if self._session is not None:
            return self
        if self.driver.state is not Lifecycle.ACTIVE:
            raise DriverError(f"the bridge needs a connected driver; this one is {self.driver.state.value}")
        if self.recorder is not None:
            self.driver.attach_recorder(self.recorder)  # the robot model, the table, the camera
        _release_gl_context()  # the GL worker renders from now on (see the module's docstring)
        self._gl = ThreadPoolExecutor(max_workers=1, thread_name_prefix=f"bridge-{self.keys.robot_id}-gl")
        self._stopping.clear()
        self._shutdown.clear()
        self._closing = False
        try:
            session = self._session = zenoh.open(self._zenoh_config())
            k = self.keys
            self._joint_states = session.declare_publisher(k.joint_states)
            self._status_pub = session.declare_publisher(k.status)
            self._result_pub = session.declare_publisher(k.trajectory_result)
            self._declared = [self._joint_states, self._status_pub, self._result_pub,
                              session.declare_subscriber(k.heartbeat, self._on_heartbeat)]
            for key, handle in ((k.trajectory, self._on_trajectory), (k.stop, self._on_stop),
                                (k.gripper, self._on_gripper), (k.camera, self._on_camera),
                                (k.sim_reset_puck, self._on_reset_puck),  # simulation only
                                (k.sim_empty_scene, self._on_empty_scene)):  # simulation only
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
        """A dict (as ``zenoh_config`` returns) or the path of a JSON5 file (TLS, ACL)."""
        if isinstance(self.zenoh_config, (str, os.PathLike)):
            return zenoh.Config.from_file(str(self.zenoh_config))
        return zenoh.Config.from_json5(json.dumps(self.zenoh_config))

    def close(self) -> None:
        """Withdraw the token, stop a running trajectory (holding the arm), close the session."""
        with self._close_lock:
            if self._session is None and self._gl is None:
                return
            if self._token is not None:
                _quietly(self._token.undeclare)
                self._token = None
            with self._lock:
                self._closing = True  # refuses new trajectories from now on
                execution = self._execution
            if execution is not None:
                execution.request_stop("bridge shutting down")
                if execution.thread is not None:
                    execution.thread.join(timeout=5.0)
            with self._sim_lock:
                _quietly(self.driver.stop)
            self._stopping.set()
            if self._state_thread is not None:
                self._state_thread.join(timeout=2.0)
                self._state_thread = None
            if self._gl is not None:
                _quietly(lambda: self._gl.submit(_release_gl_context).result(timeout=5.0))
                self._gl.shutdown(wait=False, cancel_futures=True)
                self._gl = None
            session, self._session, self._declared = self._session, None, []
            if session is not None:
                _quietly(session.close)
            self._shutdown.set()
        log.info("bridge for robot %r closed", self.keys.robot_id)

    def __enter__(self) -> SimBridge:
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
        """The bridge's clock: simulated time (a real bridge: ROS time)."""
        data = getattr(self.driver, "data", None)
        return float(data.time) if data is not None else 0.0

    def _fault_reason(self) -> str | None:
        if self._fault is not None:
            return self._fault
        if self.driver.state is Lifecycle.ERROR:
            return f"driver error: {self.driver.last_error}"
        if self.driver.state is not Lifecycle.ACTIVE:
            return f"driver is {self.driver.state.value}"
        return None

    def _status(self) -> tuple[str, str]:
        with self._lock:
            fault = self._fault_reason()
            return (FAULT, fault) if fault else (self._state, self._detail)

    def _heartbeat_age(self) -> float | None:
        last = self._last_heartbeat
        return None if last is None else time.monotonic() - last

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
            if delay < 0:  # fell behind (the sim was busy): carry on from now, no burst
                next_time, delay = time.monotonic(), 0.0
            self._stopping.wait(delay)

    def _publish_joint_state(self) -> None:
        try:
            with self._sim_lock:
                state = self.driver.read_joint_state()  # all 19 joints; stamp = sim time
        except DriverError:
            return  # the driver is in ERROR: the status says "fault" and why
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
                except Exception as error:  # a bug or an unexpected sim error: say so, keep serving
                    log.exception("handler for %s", key)
                    answer = _failed(f"bridge error: {type(error).__name__}: {error}")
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
        try:
            command = messages.decode_trajectory(data)
        except ProtocolError as error:
            request_id = _request_id(data)  # a trajectory_reply if the request has an id at all
            answer = (messages.encode_trajectory_reply(request_id, False, str(error)) if request_id
                      else _failed(str(error)))
            return self._refused(answer, str(error))
        request_id, trajectory = command.id, command.trajectory
        with self._lock:  # one decision at a time: two requests cannot both start
            refusal = self._trajectory_refusal()  # §8.1: state and heartbeat
            if refusal is None:
                try:
                    with self._sim_lock:
                        current = self.driver.read_joint_state().select(self.driver.scene.arm_joints)
                    # §8.2-8.8 against the arm's own limits, never the client's.
                    check_trajectory_command(trajectory, self.driver.limits, current,
                                                      self.start_tolerance_rad)
                except CommandRefused as error:
                    refusal = str(error) or "trajectory refused"
                except DriverError as error:
                    refusal = f"cannot read the arm's position: {error}"
            if refusal is not None:
                return self._refused(messages.encode_trajectory_reply(request_id, False, refusal), refusal)
            self._begin(request_id, trajectory)
        return messages.encode_trajectory_reply(request_id, True)

    def _trajectory_refusal(self) -> str | None:
        if self._closing:
            return "bridge shutting down"
        fault = self._fault_reason()
        if fault:
            return f"bridge in fault: {fault}"
        if self._execution is not None:
            return f"busy: executing trajectory {self._execution.id}"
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
        with self._sim_lock:
            self.driver.stop()  # command the measured position (allowed in ERROR too)
        log.log(logging.INFO if execution else logging.DEBUG, "stop (%s)%s", reason or "no reason given",
                f": trajectory {execution.id}" if execution else ", arm idle")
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
            with self._sim_lock:
                self.driver.command_gripper(command)  # steps the sim 0.06 s (a real one: waits, 3 s at most)
        except DriverError as error:  # if this left the driver in ERROR, the status turns to fault
            self._publish_status()
            return self._refused(_failed(f"gripper: {error}"), str(error))
        return messages.encode_reply(True)

    def _on_camera(self, data: bytes) -> bytes:
        """§5 frame_request: the latest camera frame, as the camera gives it (arm not removed)."""
        try:
            messages.decode_frame_request(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))

        def grab():
            with self._sim_lock:
                return self.driver.render("camera"), self._clock()

        try:
            image, stamp = self._on_gl(grab, CAMERA_TIMEOUT_S)
        except (DriverError, FutureTimeout) as error:
            return self._refused(_failed(f"no frame: {_describe(error)}"), str(error))
        if self.recorder is not None:
            self.recorder.log_camera_frame(image, stamp)
        return messages.encode_frame(image, stamp)

    def _on_reset_puck(self, data: bytes) -> bytes:
        """sim/reset_puck: the puck into a cell, the arm retracted from it (as ``reset_puck``)."""
        try:
            cell = messages.decode_reset_puck(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))

        def reset():
            with self._sim_lock:  # no executor steps meanwhile, and none starts before we are done
                execution = self._execution
                if execution is not None:
                    raise CommandRefused(f"busy: executing trajectory {execution.id}")
                self.driver.reset_puck(cell)  # refuses a cell off the grid

        try:
            self._on_gl(reset, SIM_QUERY_TIMEOUT_S)
        except (DriverError, FutureTimeout) as error:
            self._publish_status()
            return self._refused(_failed(f"reset_puck: {_describe(error)}"), str(error))
        return messages.encode_reply(True)

    def _on_empty_scene(self, data: bytes) -> bytes:
        """sim/empty_scene: grid image and background, the sim's state put back afterwards."""
        try:
            messages.decode_empty_scene_request(data)
        except ProtocolError as error:
            return self._refused(_failed(str(error)), str(error))

        def capture():
            with self._sim_lock:
                return self.driver.capture_empty_scene()

        try:
            scene = self._on_gl(capture, SIM_QUERY_TIMEOUT_S)
        except (DriverError, FutureTimeout) as error:
            self._publish_status()
            return self._refused(_failed(f"empty_scene: {_describe(error)}"), str(error))
        return messages.encode_empty_scene(scene)

    def _on_gl(self, job, timeout_s: float):
        """Run ``job`` on the GL worker, the one thread that renders."""
        worker = self._gl
        if worker is None:
            raise DriverError("the bridge is closing")
        return worker.submit(job).result(timeout=timeout_s)

    # -- heartbeat and watchdog ----------------------------------------------------------------
    def _on_heartbeat(self, sample: zenoh.Sample) -> None:
        """§7: a valid heartbeat feeds the watchdog (its arrival time, on the bridge's clock)."""
        arrived = time.monotonic()
        try:
            heartbeat = messages.decode_heartbeat(sample.payload.to_bytes())
        except ProtocolError as error:  # §6: dropped, logged, does not feed the watchdog
            log.debug("dropped a malformed heartbeat: %s", error)
            return
        except Exception:
            log.exception("heartbeat")
            return
        previous, self._heartbeat = self._heartbeat, heartbeat
        self._last_heartbeat = arrived
        if previous is None or previous.client_id != heartbeat.client_id:
            log.info("heartbeats from client %s", heartbeat.client_id)

    def _keep_going(self, execution: _Execution) -> bool:
        """Asked by ``follow`` every check_every_s of simulated time: stop requested, or watchdog?"""
        if execution.stop_reason is not None:
            return False
        age = self._heartbeat_age()
        if age is None or age > self.watchdog_s:
            lost = "none received" if age is None else f"none for {age:.2f} s"
            if execution.request_stop(f"client heartbeat lost: {lost} (watchdog {self.watchdog_s:g} s)"):
                log.warning("trajectory %s: client heartbeat lost, stopping", execution.id)
            return False
        return True

    # -- execution -----------------------------------------------------------------------------
    def _begin(self, request_id: str, trajectory: JointTrajectory) -> None:
        """Called with _lock held, after every check passed."""
        execution = _Execution(request_id, trajectory)
        self._execution = execution
        self._state, self._detail = EXECUTING, request_id
        execution.thread = threading.Thread(target=self._execute, args=(execution,), daemon=True,
                                            name=f"bridge-{self.keys.robot_id}-trajectory")
        execution.thread.start()
        self._publish_status()
        log.info("executing trajectory %s (%.2f s)", request_id, trajectory.duration)
        self._note(f"executing trajectory {request_id} ({trajectory.duration:.2f} s)")

    def _execute(self, execution: _Execution) -> None:
        """The executor: follow the trajectory on the sim's own clock, then publish the result."""
        try:
            finished = self.driver.follow(execution.trajectory, lambda: self._keep_going(execution),
                                          check_every_s=self.check_every_s,
                                          realtime_factor=self.realtime_factor, lock=self._sim_lock)
            if finished:
                outcome, error = "succeeded", None
            else:
                execution.reason_final.wait(0.1)  # a stop handler may still be parsing its reason
                outcome, error = "stopped", execution.stop_reason or "stopped"
        except DriverError as problem:  # tracking failed or the sim failed: the driver may be in ERROR
            outcome, error = "aborted", str(problem) or type(problem).__name__
        except Exception as problem:  # not the driver's own error: the arm is in an unknown state
            outcome, error = "aborted", f"bridge error: {type(problem).__name__}: {problem}"
            log.exception("trajectory %s", execution.id)
            with self._lock:
                self._fault = error
        with self._sim_lock:
            if outcome == "aborted":
                _quietly(self.driver.stop)  # hold wherever the arm ended up
            final = self.driver.arm_positions()
        with self._lock:
            self._execution = None
            self._state = IDLE if outcome == "succeeded" else HOLDING
            self._detail = f"trajectory {execution.id} {outcome}" + (f": {error}" if error else "")
            result = messages.TrajectoryResult(
                id=execution.id, outcome=outcome, error=error,
                joint_names=execution.trajectory.joint_names, final_position=final, stamp=self._clock())
            try:
                self._result_pub.put(messages.encode_trajectory_result(result))
            except Exception as problem:  # e.g. a measured position that is not finite
                log.exception("trajectory %s: cannot publish the result", execution.id)
                self._fault = f"cannot publish the result of trajectory {execution.id}: {problem}"
            self._publish_status()
        log.info("trajectory %s %s%s", execution.id, outcome, f": {error}" if error else "")


# -- helpers -----------------------------------------------------------------------------------


def _failed(error: str) -> bytes:
    """A ``reply`` with ok false; the reason must not be empty (§5)."""
    return messages.encode_reply(False, error or "refused")


def _describe(error: BaseException) -> str:
    if isinstance(error, FutureTimeout):
        return "timed out (the simulation is busy)"
    return str(error) or type(error).__name__


def _request_id(data: bytes) -> str | None:
    """The id of a trajectory request that did not decode, if its header has a valid one."""
    try:
        request_id = framing.decode(data, expect="trajectory").header.get("id")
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


def _release_gl_context() -> None:
    """Release the OpenGL context current in this thread, so another thread can make it current.

    MuJoCo's offscreen renderers (``mujoco.Renderer``) make their context current in the thread
    that renders, and an EGL context current in one thread cannot be made current in another
    (EGL_BAD_ACCESS). Harmless when none is current.
    """
    backend = os.environ.get("MUJOCO_GL", "").lower()
    try:
        if backend == "egl":
            from mujoco import egl
            from mujoco.egl import egl_ext as EGL

            if egl.EGL_DISPLAY is not None:
                EGL.eglMakeCurrent(egl.EGL_DISPLAY, EGL.EGL_NO_SURFACE, EGL.EGL_NO_SURFACE, EGL.EGL_NO_CONTEXT)
        elif backend == "osmesa":
            from OpenGL import GL, osmesa

            osmesa.OSMesaMakeCurrent(None, None, GL.GL_FLOAT, 0, 0)
        elif backend in ("", "glfw"):
            import glfw

            glfw.make_context_current(None)
    except Exception:  # nothing to release, or a backend without the call
        log.debug("could not release the GL context (MUJOCO_GL=%r)", backend, exc_info=True)


def main(argv: list[str] | None = None) -> None:
    """``python -m drivers.zenoh_remote.bridge``: serve the MuJoCo simulation over Zenoh (as ``lfp bridge``)."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--robot-id", default="baxter")
    parser.add_argument("--port", type=int, default=7447)
    parser.add_argument("--realtime-factor", type=float, default=0.0,
                        help="simulated time per wall time while executing (0: as fast as possible)")
    parser.add_argument("--watchdog", type=float, default=0.3, help="heartbeat watchdog, s")
    parser.add_argument("--motion", default="arm", choices=("arm", "kinematic"))
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(levelname)s %(name)s: %(message)s")
    from drivers.mujoco_sim import MujocoSimDriver, SimConfig

    with MujocoSimDriver(SimConfig(motion=args.motion)) as driver:
        SimBridge(driver, robot_id=args.robot_id, port=args.port, watchdog_s=args.watchdog,
                  realtime_factor=args.realtime_factor).serve_forever()


if __name__ == "__main__":
    main()
