"""The robot's fault as the client sees it (docs/zenoh_protocol.md §7): ``recent_fault``;
waiting for the robot to leave fault, ``await_no_fault``; and ``until_it_works``, a step of
recovery tried again while what it needs comes back.

The bridge's status says whether its fault passes by itself ("transient": a topic that dropped, a
stale state, a result not yet published) or needs a person ("operator": an e-stop, a disabled
robot, an error the robot reports). Each kind has its own bound (``ZenohLink``'s
``transient_timeout_s`` and ``operator_timeout_s``), timed from when that kind was first seen; a
fault of an older bridge, which does not say its kind, is the operator's, as it always was. A
bridge that goes away meanwhile is waited for (a restart), at most ``connect_timeout_s``.
What is waited for is logged every ``PROGRESS_PERIOD_S``.
"""

from __future__ import annotations

import logging
import time

from collections.abc import Callable

from lfp_baxter.core.errors import (CommandRefusedError, ConnectionLostError, DriverError, DriverTimeoutError,
                                    MotionError, NotConnectedError, RobotFaultError, StaleFrameError)
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire

__all__ = ["PROGRESS_PERIOD_S", "RETRY_PERIOD_S", "STATUS_MAX_AGE_S", "await_no_fault", "recent_fault",
           "motion_failure", "refusal", "until_it_works", "why_no_states"]

log = logging.getLogger(__name__)

PROGRESS_PERIOD_S = 3.0  # how often a wait says what it waits for
RETRY_PERIOD_S = 0.5  # until_it_works: the pause between tries
STATUS_MAX_AGE_S = 3.0  # a bridge publishes its status at least once a second (§7): older, it has gone quiet


def recent_fault(bridge: BridgeLink, within_s: float = 1.0) -> wire.Status | None:
    """The bridge's status if it arrived within ``within_s`` and says fault, else None."""
    latest = bridge.latest_status()
    if latest is None or latest.message.state != "fault" or time.monotonic() - latest.at > within_s:
        return None
    return latest.message


def why_no_states(bridge: BridgeLink) -> str:
    """The end of an error for a bridge that sends no joint states: what its fault says (a state
    it cannot read), or that it says nothing (a bridge that hangs, its token up)."""
    fault = recent_fault(bridge)
    if fault is None:
        return ", its liveliness token still up (a bridge that hangs)"
    kind = "it passes by itself" if fault.transient_fault else "it needs the operator"
    return f": the bridge reports a fault ({kind}): {fault.detail}"


def _status_now(bridge: BridgeLink, link: ZenohLink, after: float | None = None) -> wire.Status:
    """The bridge's status, one that arrived after ``after`` (default: a recent one), waiting
    for it (a bridge restarting) at most ``link.connect_timeout_s``."""
    def current():
        latest = bridge.latest_status()
        since = time.monotonic() - STATUS_MAX_AGE_S if after is None else after
        return latest.message if bridge.alive and latest is not None and latest.at >= since else None

    status = bridge.wait_until(current, link.connect_timeout_s)
    if status is None:
        what = "no liveliness token" if not bridge.alive else f"no status in the last {STATUS_MAX_AGE_S:g} s"
        raise NotConnectedError(f"no bridge for robot {link.robot_id!r} at {link.endpoint}: {what} within "
                                f"{link.connect_timeout_s:g} s")
    return status


def await_no_fault(bridge: BridgeLink, link: ZenohLink, since: float) -> wire.Status:
    """Wait until the bridge's status, one that arrived after ``since``, is not fault; return it.
    DriverTimeoutError once a fault has lasted past its kind's bound, naming it and what to do;
    NotConnectedError when the bridge is gone for longer than ``link.connect_timeout_s``."""
    status = _status_now(bridge, link, after=since)
    first_seen: dict[str, float] = {}  # fault kind -> when first seen
    logged_at = -float("inf")
    while status.state == "fault":
        kind = "transient" if status.transient_fault else "operator"
        now = time.monotonic()
        started = first_seen.setdefault(kind, now)
        bound = link.transient_timeout_s if kind == "transient" else link.operator_timeout_s
        waited = now - started
        if waited > bound:
            if kind == "transient":
                raise DriverTimeoutError(f"the robot's fault did not pass within {bound:g} s: {status.detail}")
            raise DriverTimeoutError(f"the robot is still in fault after {bound:g} s: {status.detail} (the operator "
                                     "clears it at the robot)")
        if now - logged_at >= PROGRESS_PERIOD_S:
            logged_at = now
            who = "for it to pass by itself" if kind == "transient" else "for the operator to clear it at the robot"
            log.warning("recover: the robot is in fault (%s); waiting %s (%.0f s of at most %g s)",
                        status.detail or "no detail", who, waited, bound)
        bridge.wait_until(lambda: (latest := bridge.latest_status()) is not None
                          and latest.message.state != "fault", min(0.5, bound - waited + 0.01))
        status = _status_now(bridge, link)
    if first_seen:
        log.warning("recover: the robot left fault after %.1f s", time.monotonic() - min(first_seen.values()))
    return status


def until_it_works(step: Callable[[], None], what: str, bound_s: float) -> None:
    """Do ``step`` again while it fails with a DriverError that is not a bound's own (a gripper
    whose state topic dropped does not answer until it is back; the bridge says no fault; a bridge
    gone for longer than the connect timeout, whose link was cut or which restarts slowly), at most
    ``bound_s`` from the first failure, logging every ``PROGRESS_PERIOD_S``; then its last error.
    A ``DriverTimeoutError`` from ``await_no_fault`` (a fault past its bound) ends it at once."""
    first_failure, logged_at = None, -float("inf")
    while True:
        try:
            step()
            return
        except DriverTimeoutError:
            raise  # a fault past its kind's bound: it said what it waited for
        except DriverError as error:
            now = time.monotonic()
            first_failure = now if first_failure is None else first_failure
            if now - first_failure >= bound_s:
                raise DriverTimeoutError(f"recover: could not {what} within {bound_s:g} s: {error}") from None
            if now - logged_at >= PROGRESS_PERIOD_S:
                logged_at = now
                kind = "refused" if isinstance(error, CommandRefusedError) else "failed"
                log.warning("recover: %s %s (%s); trying again (%.0f s of at most %g s)", what, kind, error,
                            now - first_failure, bound_s)
        time.sleep(RETRY_PERIOD_S)


def motion_failure(message: str, reason: str | None, state_missing: bool = False) -> DriverError:
    """A command that did not succeed: a ``MotionError``, but for a bridge that stopped it because
    this client's heartbeats stopped coming (the link, or this machine, stalled), which is the
    link's fault, not the motion's: ``ConnectionLostError``; and for one that ended while the
    robot's state was missing (``state_missing``: its result could not say where the arm ended,
    or the bridge reports a fault that passes by itself), the robot's: ``StaleFrameError``."""
    if (reason or "").startswith(("client heartbeat lost", "heartbeat lost")):
        return ConnectionLostError(f"{message} (the bridge's watchdog: the link to it stalled)")
    if state_missing:
        return StaleFrameError(f"{message} (the robot's state was missing: a fault that passes by itself)")
    return MotionError(message)


def refusal(message: str, reason: str) -> DriverError:
    """A command the bridge refused: a ``CommandRefusedError`` (the command's fault: nothing
    moved, the driver goes on), but for one refused because the robot is in fault (§8.1), which
    is the robot's: ``RobotFaultError`` (the driver then recovers, waiting for the fault to pass)."""
    if reason.startswith("bridge in fault"):
        return RobotFaultError(message)
    return CommandRefusedError(message)
