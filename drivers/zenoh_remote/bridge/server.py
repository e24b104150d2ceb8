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

Every query gets exactly one reply, never ``reply_err``, and nothing escapes a handler: a failure
is a ``reply`` with ``ok`` false and the reason (§6; ``replies``). A query of protocol version 1 is
answered in version 1's framing with a failed ``reply`` saying that this bridge speaks version 2
(§9), so an old client shows why.

Faults (§7): the status reports the hardware's (``Hardware.fault()``) and the bridge's own
(``faults.BridgeFaults``), each with its kind: one that passes by itself (a stale state, a
result not yet published) clears when its cause is gone; only one that needs a person latches.

By concern: this module (lifecycle, streams, the extension points), ``commands`` (trajectory,
pick_place, stop, the executor and the watchdog), ``device_queries`` (gripper, camera, the
simulation's queries), ``replies`` (one reply per query), ``heartbeats``, ``execution``, ``faults``.

Extension points, public and documented, for a bridge that differs (a robot with more to check,
another way to announce itself; the conformance kit's tests build their faulty bridges on them):
``answer(key, payload)`` (the reply to every query), ``publish(key, payload)`` (every
publication), ``limits`` (what commands are checked against), ``check_command`` and ``execute``
(``commands``), ``announce()`` (the liveliness token), and the ``heartbeat_watch`` a bridge is
built with (``heartbeats.HeartbeatWatch``).
"""

from __future__ import annotations

import json
import logging
import math
import os
import signal
import threading
import time
from typing import TYPE_CHECKING

import zenoh

from lfp_baxter.drivers.hardware import Fault, Hardware
from lfp_baxter.drivers.zenoh_remote.bridge.commands import CommandHandling
from lfp_baxter.drivers.zenoh_remote.bridge.device_queries import DeviceQueries
from lfp_baxter.drivers.zenoh_remote.bridge.execution import Execution
from lfp_baxter.drivers.zenoh_remote.bridge.faults import BridgeFaults, why_unread
from lfp_baxter.drivers.zenoh_remote.bridge.heartbeats import HeartbeatWatch
from lfp_baxter.drivers.zenoh_remote.bridge.replies import answering, quietly
from lfp_baxter.drivers.zenoh_remote.wire import framing, messages
from lfp_baxter.drivers.zenoh_remote.wire.envelope import Envelope, load_envelope
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config
from lfp_baxter.robots.safety_envelope import DEFAULT_ENVELOPE_FILE

if TYPE_CHECKING:
    from lfp_baxter.core.recording import RobotRecorder
    from lfp_baxter.drivers.grid_arm.motion.joint_planning import JointLimits

log = logging.getLogger(__name__)

IDLE, EXECUTING, HOLDING, FAULT = messages.STATES


class Bridge(CommandHandling, DeviceQueries):
    """Serve ``hardware`` as robot ``robot_id`` over Zenoh.

    ``config`` is a whole Zenoh configuration (a dict as ``keys.zenoh_config`` returns, e.g.
    with TLS and access control, or the path of a JSON5 file); by default
    ``zenoh_config("bridge", port)``: listen on tcp/127.0.0.1:port, no scouting. ``watchdog_s``:
    how long without a valid heartbeat stops a running command, and how fresh one must be to
    accept one (§7: 0.3 s). ``state_rate_hz``: joint-state rate. ``recorder`` logs what is
    served (frames, motions, refusals). ``heartbeat_watch``: what feeds the watchdog (by default
    a ``HeartbeatWatch``: every valid heartbeat, from any client). ``envelope``: the safety
    envelope every command is held to after its limits (§8.9), an ``Envelope`` or the lab's file
    of one (by default robots/safety_envelope.toml), for the hardware's arm; None: none (a
    bridge whose robot has no table or body to keep clear of).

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
        heartbeat_watch: HeartbeatWatch | None = None,
        envelope: Envelope | str | os.PathLike | None = DEFAULT_ENVELOPE_FILE,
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
        self.robot_name = hardware.robot.name  # every status says it (§5 status.robot)
        self.envelope = envelope if isinstance(envelope, Envelope) or envelope is None \
            else load_envelope(hardware.robot, envelope)

        self._lock = threading.RLock()  # the bridge's state below
        self._state = IDLE  # idle | executing | holding; "fault" is derived (_fault_reason)
        self._detail = ""
        self._execution: Execution | None = None
        self._exclusive: str | None = None  # a simulation query that must not overlap a motion
        self._faults = BridgeFaults()  # what the bridge itself sees wrong, besides the hardware's fault()
        self._published: tuple[str, str, str | None] | None = None
        self._published_at = -math.inf
        self._heartbeats = heartbeat_watch if heartbeat_watch is not None else HeartbeatWatch()

        self._session: zenoh.Session | None = None
        self._publishers: dict[str, zenoh.Publisher] = {}  # key -> its publisher
        self._handlers: dict = {}  # key -> the handler of its queries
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

    @property
    def limits(self) -> JointLimits:
        """The limits every command is checked against (§8): the hardware's own."""
        return self.hardware.limits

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
                self.recorder.log_setup(urdf, arm_joints=self.hardware.arm_joint_names)  # the robot the motions move
        self._robot_open = True
        self._stopping.clear()
        self._shutdown.clear()
        self._closing = False
        try:
            session = self._session = zenoh.open(self._zenoh_config())
            k = self.keys
            self._publishers = {key: session.declare_publisher(key)
                                for key in (k.joint_states, k.status, k.trajectory_result, k.pick_place_result)}
            self._declared = [*self._publishers.values(),
                              session.declare_subscriber(k.heartbeat, self._heartbeats.on_sample)]
            self._handlers = {k.trajectory: self._on_trajectory, k.pick_place: self._on_pick_place,
                              k.stop: self._on_stop, k.gripper: self._on_gripper, k.camera: self._on_camera}
            if self.hardware.serves("reset_puck"):  # simulation only: a real robot has none
                self._handlers[k.sim_reset_puck] = self._on_reset_puck
            if self.hardware.serves("empty_scene"):
                self._handlers[k.sim_empty_scene] = self._on_empty_scene
            for key in self._handlers:
                self._declared.append(session.declare_queryable(key, answering(key, self.answer)))
            self._publish_joint_state()
            self._publish_status(force=True)
            self._state_thread = threading.Thread(target=self._state_loop, daemon=True,
                                                  name=f"bridge-{k.robot_id}-state")
            self._state_thread.start()
            self.announce()  # serving everything and publishing: now tell the client the bridge is there
        except BaseException:
            self.close()
            raise
        log.info("bridge for robot %r serving on %s", self.keys.robot_id,
                 self.zenoh_config if isinstance(self.zenoh_config, (str, os.PathLike))
                 else self.zenoh_config.get("listen", {}).get("endpoints"))
        return self

    def announce(self) -> None:
        """Declare the liveliness token (§7), the last step of ``start``: clients wait for it
        before they send anything. An extension point (a bridge that must not be found yet)."""
        self._token = self._session.liveliness().declare_token(self.keys.alive)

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
                quietly(self._token.undeclare)
                self._token = None
            with self._lock:
                self._closing = True  # refuses new commands from now on
                execution = self._execution
            if execution is not None:
                execution.request_stop("bridge shutting down")
                if execution.thread is not None:
                    execution.thread.join(timeout=5.0)
            quietly(self.hardware.stop)
            self._stopping.set()
            if self._state_thread is not None:
                self._state_thread.join(timeout=2.0)
                self._state_thread = None
            session, self._session, self._declared = self._session, None, []
            if session is not None:
                quietly(session.close)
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

    @property
    def current_fault(self) -> Fault | None:
        """The fault the status reports now, with its kind (``Fault.kind``), or None."""
        with self._lock:
            return self._fault_reason()

    def _clock(self) -> float:
        return self.hardware.clock()

    def _fault_reason(self) -> Fault | None:
        """The fault the status reports (``faults.BridgeFaults.current``), or None."""
        return self._faults.current(self.hardware.fault())

    def _status(self) -> tuple[str, str, str | None]:
        """(state, detail, fault kind: None unless in fault)."""
        with self._lock:
            fault = self._fault_reason()
            return (FAULT, str(fault), fault.kind) if fault else (self._state, self._detail, None)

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
                self._faults.retry(self.publish)
                self._publish_status()
            except Exception:  # keep publishing whatever happens
                log.exception("state publisher")
            next_time += period
            delay = next_time - time.monotonic()
            if delay < 0:  # fell behind (the hardware was busy): carry on from now, no burst
                next_time, delay = time.monotonic(), 0.0
            self._stopping.wait(delay)

    def _publish_joint_state(self) -> None:
        """The robot's joint state now; a state that cannot be read (or is not finite) is not
        sent but is a fault, until one is again."""
        try:
            payload = messages.encode_joint_state(self.hardware.joint_state())
        except Exception as error:  # a DriverError, a ProtocolError (not finite), a hardware's own bug
            self._faults.state_read(why_unread(error))
            return
        self.publish(self.keys.joint_states, payload)
        self._faults.state_read(None)

    def _publish_status(self, force: bool = False) -> None:
        with self._lock:
            current = self._status()
            now = time.monotonic()
            # A new state (or fault kind) goes out at once; a new detail alone (a fault's text
            # that counts its age) with the next period's.
            same = self._published is not None and (current[0], current[2]) == (self._published[0], self._published[2])
            if not force and same and now - self._published_at < self.status_period_s:
                return
            self._published, self._published_at = current, now
            state, detail, kind = current
            self.publish(self.keys.status, messages.encode_status(
                messages.Status(state, detail, stamp=self._clock(), fault_kind=kind, robot=self.robot_name)))
        if current[0] == FAULT:
            log.debug("status fault: %s", current[1])

    def publish(self, key: str, payload: bytes) -> None:
        """Put ``payload`` on ``key`` (joint_states, status, the results): every publication goes
        through here. An extension point."""
        self._publishers[key].put(payload)

    # -- queries -------------------------------------------------------------------------------
    def answer(self, key: str, payload: bytes) -> bytes:
        """The one reply to a query on ``key`` (one the bridge serves): its handler's, or for a
        query of a superseded version the refusal in that version's own framing (§9). Zenoh's
        callback (``replies.answering``) calls it; an extension point."""
        reply = self._handlers[key](payload)
        version = framing.peek_version(payload)
        if version in framing.SUPERSEDED:  # §9: refused in the old client's own framing
            why = framing.version_refusal(version)
            reply = framing.refusal_for_version(
                version, f"{why} (the arm was stopped anyway)" if key == self.keys.stop else why)
        return reply
    def _refused(self, answer: bytes, why: str) -> bytes:
        log.debug("refused: %s", why)
        self._note(f"refused: {why}", warn=True)
        return answer

    def _note(self, text: str, warn: bool = False) -> None:
        if self.recorder is not None:
            self.recorder.log_event(text, self._clock(), warn=warn)
