"""What is wrong on the robot side, as the bridge's status says it (docs/zenoh_protocol.md §7).

The hardware says what it knows (``Hardware.fault()``: e-stop, disabled, a stale topic, each a
``Fault`` of its kind); ``BridgeFaults`` adds what only the bridge sees:

* a bridge error that leaves the arm in an unknown state: it needs the operator and latches;
* a joint state the bridge could not read or send: transient, cleared by the next one it sends;
* a result it could not publish: transient, published again by the state thread until it goes
  out (or ``RESULT_RETRY_S`` has passed: the client has given up waiting for it by then).

A fault whose cause is gone is gone: nothing transient outlives its cause.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable

from lfp_baxter.core.errors import DriverError
from lfp_baxter.drivers.hardware import Fault, as_fault
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError

__all__ = ["RESULT_RETRY_S", "BridgeFaults", "why_unread"]

log = logging.getLogger(__name__)

RESULT_RETRY_S = 5.0  # the client waits a command's duration plus 5 s for its result (ZenohLink.result_margin_s)


def why_unread(error: Exception) -> str:
    """Why a state could not be read, for a fault's text: a driver's own words (a DriverError, a
    ProtocolError), or any other exception's class and words (a hardware's bug)."""
    if isinstance(error, (DriverError, ProtocolError)) and str(error):
        return str(error)
    return f"{type(error).__name__}: {error}"


class BridgeFaults:
    """The bridge's own faults, and the one the bridge reports (``current``)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._latched: Fault | None = None
        self._state_missing: Fault | None = None
        self._unpublished: tuple[str, bytes, str, float] | None = None  # (key, payload, what, give up at)

    def latch(self, reason: str) -> None:
        """A failure that needs a person (``reason`` says what to do); it stays until the bridge restarts."""
        with self._lock:
            self._latched = Fault.operator(reason)

    def state_read(self, missing: str | None) -> None:
        """The joint state just read was sent (None) or could not be (why)."""
        with self._lock:
            self._state_missing = None if missing is None else Fault.transient(
                f"no joint state from the robot: {missing}")

    def unpublished(self, key: str, payload: bytes, what: str, problem: Exception) -> None:
        """``what``'s result (``payload`` on ``key``) could not be published: it is retried."""
        log.warning("%s: cannot publish the result (%s); retrying for %g s", what, problem, RESULT_RETRY_S)
        with self._lock:
            self._unpublished = (key, payload, what, time.monotonic() + RESULT_RETRY_S)

    def retry(self, publish: Callable[[str, bytes], None]) -> None:
        """Publish a result that could not be, again (the state thread calls this)."""
        with self._lock:
            pending = self._unpublished
        if pending is None:
            return
        key, payload, what, give_up_at = pending
        try:
            publish(key, payload)
        except Exception as problem:
            if time.monotonic() < give_up_at:
                return
            log.error("%s: the result could not be published within %g s (%s); given up", what, RESULT_RETRY_S,
                      problem)
        with self._lock:
            if self._unpublished is pending:
                self._unpublished = None

    def current(self, hardware_fault: str | None) -> Fault | None:
        """The fault to report, given the hardware's: one that needs the operator before one that
        passes; the bridge's latched error, then the hardware's, then the bridge's transient ones."""
        with self._lock:
            unpublished = self._unpublished
            candidates = [self._latched, as_fault(hardware_fault),
                          None if unpublished is None else Fault.transient(
                              f"the result of {unpublished[2]} is not published yet (retrying)"),
                          self._state_missing]
        faults = [fault for fault in candidates if fault is not None]
        return next((fault for fault in faults if fault.kind == "operator"), faults[0] if faults else None)
