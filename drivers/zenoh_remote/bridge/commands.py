"""Trajectory and pick_place commands and stop (docs/zenoh_protocol.md §5, §7, §8): whether one
may start, the one execution at a time on its own thread, the watchdog it runs under, its result.

``CommandHandling`` is a part of ``server.Bridge`` (its state, lock, hardware and publications);
``check_command`` and ``execute`` are two of the bridge's extension points.
"""

from __future__ import annotations

import logging
import threading
import time

import numpy as np

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.zenoh_remote.bridge.execution import Execution, result_message, run_on
from lfp_baxter.drivers.zenoh_remote.bridge.faults import why_unread
from lfp_baxter.drivers.zenoh_remote.bridge.replies import failed, quietly, request_id_of
from lfp_baxter.drivers.zenoh_remote.wire import messages
from lfp_baxter.drivers.zenoh_remote.wire.errors import CommandRefused, ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.safety import check_pick_place_command, check_trajectory_command

__all__ = ["FINAL_STATE_WAIT_S", "STOP_WAIT_S", "CommandHandling"]

log = logging.getLogger(__name__)

IDLE, EXECUTING, HOLDING, FAULT = messages.STATES
STOP_WAIT_S = 0.4  # the client waits 0.5 s for the stop reply
FINAL_STATE_WAIT_S = 1.0  # how long a result waits for a state that says where the arm ended


class CommandHandling:
    """The bridge's trajectory, pick_place and stop handlers and its executor."""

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
            request_id = request_id_of(data, kind)  # a <kind>_reply if the request has an id at all
            answer = encode_reply(request_id, False, str(error)) if request_id else failed(str(error))
            return self._refused(answer, str(error))
        with self._lock:  # one decision at a time: two requests cannot both start
            refusal = self._command_refusal()  # §8.1: state and heartbeat
            if refusal is None:
                try:
                    self.check_command(kind, command, self.hardware.arm_position())
                except CommandRefused as error:
                    refusal = str(error) or f"{kind} refused"
                except DriverError as error:
                    refusal = f"cannot read the arm's position: {error}"
            if refusal is not None:
                return self._refused(encode_reply(command.id, False, refusal), refusal)
            self.execute(kind, command)
        return encode_reply(command.id, True)

    def check_command(self, kind: str, command, current: np.ndarray) -> None:
        """§8.2-8.9 for a decoded ``trajectory`` or ``pick_place`` command, the arm measured at
        ``current``: against ``limits`` (the arm's own, never the client's) and the start
        tolerance, then the safety envelope (the lab's, the robot's own model; the other arm
        where the robot's joint states say). Raises CommandRefused saying why. An extension
        point: a bridge whose robot needs more checks adds them here."""
        if kind == "trajectory":
            check_trajectory_command(command.trajectory, self.limits, current, self.start_tolerance_rad)
        else:
            check_pick_place_command(command.segments, self.limits, current, self.start_tolerance_rad)
        if self.envelope is not None:
            state = self.hardware.joint_state()
            if kind == "trajectory":
                self.envelope.check_trajectory(command.trajectory, state)
            else:
                self.envelope.check_pick_place(command.segments, state)

    def execute(self, kind: str, command) -> bool:
        """Start executing a decoded ``trajectory`` or ``pick_place`` command on its own thread,
        its result published when it ends; False (nothing started) while another executes. The
        bridge calls it once a command passed every check; an extension point for a bridge that
        decides otherwise what to run."""
        segments = (command.trajectory,) if kind == "trajectory" else command.segments
        with self._lock:
            if self._execution is not None:
                return False
            self._begin(Execution(kind, command.id, segments))
        return True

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
            return self._refused(failed(error), error)
        return messages.encode_reply(True)

    # -- the watchdog -------------------------------------------------------------------------------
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
            self._faults.latch(f"{error} (the arm may be anywhere: check it, then restart the bridge)")
        if outcome == "aborted":
            quietly(self.hardware.stop)  # hold wherever the arm ended up
        final, unmeasured = self._final_position()
        if final is None:  # a missing state is a fault, not a number: the result says so
            note = f"the arm's final position could not be measured within {FINAL_STATE_WAIT_S:g} s: {unmeasured}"
            outcome, error = ("aborted", note) if outcome == "succeeded" else (outcome, f"{error}; {note}")
        if error is not None and execution.kind == "pick_place":
            name = messages.SEGMENTS[execution.segment - 1]
            error = f"{error} (in segment {execution.segment}, {name})"
        key = self.keys.trajectory_result if execution.kind == "trajectory" else self.keys.pick_place_result
        with self._lock:
            self._execution = None
            self._state = IDLE if outcome == "succeeded" else HOLDING
            self._detail = f"{execution.kind} {execution.id} {outcome}" + (f": {error}" if error else "")
            stamp = self._clock()
            try:
                payload = result_message(execution, outcome, error, final, stamp)
            except ProtocolError as problem:  # a bug here must not cost the client its result
                log.exception("%s %s: cannot encode the result", execution.kind, execution.id)
                payload = result_message(execution, "aborted", f"bridge error: the result could not be encoded: "
                                         f"{problem}", None, stamp)
            try:
                self.publish(key, payload)
            except Exception as problem:  # retried by the state thread, a transient fault meanwhile
                self._faults.unpublished(key, payload, f"{execution.kind} {execution.id}", problem)
            self._publish_status()
        # A state measured after the result, at once: the client waits for one before it looks.
        quietly(self._publish_joint_state)
        log.info("%s %s %s%s", execution.kind, execution.id, outcome, f": {error}" if error else "")

    def _final_position(self) -> tuple[np.ndarray | None, str | None]:
        """Where the arm ended, measured (a state that cannot be read is waited for, at most
        FINAL_STATE_WAIT_S); else (None, why not)."""
        deadline = time.monotonic() + FINAL_STATE_WAIT_S
        while True:
            try:
                position = np.asarray(self.hardware.arm_position(), dtype=float)
                if np.all(np.isfinite(position)):
                    return position, None
                why = "the measured position is not finite"
            except Exception as error:  # whatever stops a state being read: it is not measured
                why = why_unread(error)
            if time.monotonic() >= deadline or self._closing:
                return None, why
            time.sleep(0.02)
