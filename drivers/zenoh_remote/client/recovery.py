"""The robot's fault as the client sees it (docs/zenoh_protocol.md §7): ``recent_fault``, and
waiting for the robot to leave fault, ``await_no_fault``.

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

from lfp_baxter.core.errors import DriverTimeoutError, NotConnectedError
from lfp_baxter.drivers.zenoh_remote.client.settings import ZenohLink
from lfp_baxter.drivers.zenoh_remote.client.transport import BridgeLink
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire

__all__ = ["PROGRESS_PERIOD_S", "STATUS_MAX_AGE_S", "await_no_fault", "recent_fault"]

log = logging.getLogger(__name__)

PROGRESS_PERIOD_S = 3.0  # how often a wait says what it waits for
STATUS_MAX_AGE_S = 3.0  # a bridge publishes its status at least once a second (§7): older, it has gone quiet


def recent_fault(bridge: BridgeLink, within_s: float = 1.0) -> wire.Status | None:
    """The bridge's status if it arrived within ``within_s`` and says fault, else None."""
    latest = bridge.latest_status()
    if latest is None or latest.message.state != "fault" or time.monotonic() - latest.at > within_s:
        return None
    return latest.message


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
