"""The client end of one robot's bridge: a Zenoh session and what arrives on it (docs/zenoh_protocol.md).

:class:`BridgeLink` is plumbing only: it watches the bridge's liveliness token, publishes
heartbeats while asked to (``heartbeats``), keeps the newest joint state, the newest status and the first result of each request id, and sends queries: what a robot's driver
needs. What to send and what an answer means is its users' business (``ZenohHardware``, the
conformance kit). A user that must see more of what arrives (every state of a window, every
status, every result of an id, the messages that did not decode: the conformance kit's
``probe.ProbeLink``) registers a :class:`LinkListener`, the link's one extension point.

Nothing here can hang its caller: every wait takes a timeout, a result is awaited only while the
bridge's token stands (when asked so), and ``close()`` never raises. Failures are typed
(``lfp_baxter.core.errors``): DriverTimeoutError, BridgeLostError, NotServedError, NotConnectedError.
"""

from __future__ import annotations

import math
import threading
import time
import uuid
from collections import OrderedDict
from collections.abc import Callable
from typing import Any, NamedTuple

import zenoh

from lfp_baxter.core.errors import BridgeLostError, DriverError, DriverTimeoutError, NotConnectedError, NotServedError
from lfp_baxter.core.types import JointState
from lfp_baxter.drivers.zenoh_remote.client.heartbeats import HeartbeatSender
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys

__all__ = ["Arrived", "BridgeLink", "LinkListener", "StateRecording", "ZenohErrorReply"]

MAX_RESULT_IDS = 1024  # results kept for this many request ids, the oldest dropped first
STREAMS = ("joint_states", "status", "trajectory_result", "pick_place_result")  # what a bridge publishes


class Arrived(NamedTuple):
    """A message and when it arrived here (``time.monotonic()``)."""

    at: float
    message: Any


class ZenohErrorReply(DriverError):
    """Zenoh answered a query with an error reply (a bridge itself never does, §6); ``text`` is Zenoh's."""

    def __init__(self, key: str, text: str) -> None:
        super().__init__(f"{key}: Zenoh answered with an error: {text}")
        self.key, self.text = key, text


class LinkListener:
    """Told of everything that arrives on a link, beyond what the link keeps: override what you
    need. Called on Zenoh's threads with the link's lock held, before the link's waiters wake (so
    a ``wait_until`` predicate sees what the listener kept); it must not block."""

    def on_alive(self, alive: bool, at: float) -> None:
        """The bridge's liveliness token came up (True) or went away (False) at ``at``."""

    def on_joint_state(self, arrived: Arrived) -> None:
        pass

    def on_status(self, arrived: Arrived) -> None:
        pass

    def on_result(self, arrived: Arrived) -> None:
        """A trajectory_result or pick_place_result, every one (the link keeps the first per id)."""

    def on_malformed(self, stream: str, error: str) -> None:
        """A publication on ``stream`` (one of STREAMS) that did not decode: the link drops it (§6)."""


class StateRecording(LinkListener):
    """The joint states that arrive while it runs, at most one per ``period_s`` of the bridge's clock."""

    def __init__(self, link: BridgeLink, period_s: float) -> None:
        self._link, self.period_s = link, float(period_s)
        self._states: list[JointState] = []

    def on_joint_state(self, arrived: Arrived) -> None:
        state = arrived.message
        if not self._states or state.stamp - self._states[-1].stamp >= self.period_s:
            self._states.append(state)

    def stop(self) -> list[JointState]:
        """Stop recording; the states kept, oldest first."""
        self._link.remove_listener(self)
        return list(self._states)


class BridgeLink:
    """One Zenoh session to the bridge of robot ``robot_id``.

    ``config``: the Zenoh configuration (``ZenohLink.zenoh_config``); ``where``: where the bridge
    is, for error messages (a URL, an endpoint). ``heartbeats`` (a ``HeartbeatSender``) publishes
    every ``heartbeat_period_s`` while on; ``heartbeats_on``: on from the start. ``listeners``:
    told of every arrival from the first (the token's history included). NotConnectedError when
    the session cannot be opened.
    """

    def __init__(self, config: zenoh.Config, robot_id: str, *, where: str | None = None,
                 heartbeat_period_s: float = 0.1, heartbeats_on: bool = False, client_id: str | None = None,
                 listeners: tuple[LinkListener, ...] = ()) -> None:
        if not (math.isfinite(heartbeat_period_s) and heartbeat_period_s > 0):
            raise ValueError(f"heartbeat_period_s must be a positive number, got {heartbeat_period_s!r}")
        self.keys = Keys(robot_id)
        self.robot_id = robot_id
        self.where = where
        self._at = f" at {where}" if where else ""
        self._cond = threading.Condition(threading.RLock())  # everything below; notified on every arrival
        self._listeners: list[LinkListener] = list(listeners)
        self._alive = False
        self._lost_since: float | None = None  # when the token last went away, until clear_lost()
        self._latest_state: Arrived | None = None
        self._latest_status: Arrived | None = None
        self._results: OrderedDict[str, Arrived] = OrderedDict()  # the first result of each request id
        self._closed = threading.Event()
        self._close_lock = threading.Lock()
        try:
            self._session = zenoh.open(config)
        except Exception as error:  # zenoh raises its own ZError
            raise NotConnectedError(f"cannot open a Zenoh session for robot {robot_id!r}{self._at}: {error}") from None
        self.opened = time.monotonic()
        k, s = self.keys, self._session
        try:
            self._declared = [
                s.liveliness().declare_subscriber(k.alive, self._on_alive, history=True),
                s.declare_subscriber(k.joint_states, self._collector("joint_states", wire.decode_joint_state,
                                                                     self._on_joint_state)),
                s.declare_subscriber(k.status, self._collector("status", wire.decode_status, self._on_status)),
                s.declare_subscriber(k.trajectory_result, self._collector(
                    "trajectory_result", wire.decode_trajectory_result, self._on_result)),
                s.declare_subscriber(k.pick_place_result, self._collector(
                    "pick_place_result", wire.decode_pick_place_result, self._on_result)),
            ]
            self.heartbeats = HeartbeatSender(s.declare_publisher(k.heartbeat),
                                              client_id or f"client-{uuid.uuid4().hex[:12]}", heartbeat_period_s,
                                              name=f"lfp-heartbeat-{robot_id}")
        except BaseException:
            self._quietly(s.close)
            raise
        if heartbeats_on:
            self.heartbeats.on()

    def __enter__(self) -> BridgeLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- listeners ---------------------------------------------------------------------------------
    def add_listener(self, listener: LinkListener) -> None:
        """Tell ``listener`` of every arrival from now on."""
        with self._cond:
            self._listeners.append(listener)

    def remove_listener(self, listener: LinkListener) -> None:
        with self._cond:
            if listener in self._listeners:
                self._listeners.remove(listener)

    # -- what the bridge publishes (Zenoh's threads) ---------------------------------------------
    def _on_alive(self, sample) -> None:
        now = time.monotonic()
        alive = sample.kind == zenoh.SampleKind.PUT
        with self._cond:
            self._alive = alive
            if not alive:
                self._lost_since = now
            for listener in self._listeners:
                listener.on_alive(alive, now)
            self._cond.notify_all()

    def _collector(self, stream: str, decode, keep: Callable[[Arrived], None]):
        def on_sample(sample) -> None:
            arrived = time.monotonic()
            try:
                message = decode(sample.payload.to_bytes())
            except ProtocolError as error:  # a malformed message counts as missing (§6)
                with self._cond:
                    for listener in self._listeners:
                        listener.on_malformed(stream, str(error))
                return
            with self._cond:
                keep(Arrived(arrived, message))
                self._cond.notify_all()
        return on_sample

    def _on_joint_state(self, arrived: Arrived) -> None:
        self._latest_state = arrived
        for listener in self._listeners:
            listener.on_joint_state(arrived)

    def _on_status(self, arrived: Arrived) -> None:
        self._latest_status = arrived
        for listener in self._listeners:
            listener.on_status(arrived)

    def _on_result(self, arrived: Arrived) -> None:
        request_id = arrived.message.id
        if request_id not in self._results:
            self._results[request_id] = arrived
            while len(self._results) > MAX_RESULT_IDS:
                self._results.popitem(last=False)
        for listener in self._listeners:
            listener.on_result(arrived)

    # -- liveliness --------------------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        """Does the bridge's liveliness token stand now?"""
        return self._alive

    def clear_lost(self) -> None:
        """Forget that the token went away (after the bridge came back and was found working)."""
        with self._cond:
            self._lost_since = None

    def require_alive(self) -> None:
        """BridgeLostError unless the token stands and has not gone away since ``clear_lost()``."""
        if self._lost_since is not None:
            raise BridgeLostError(f"the bridge for robot {self.robot_id!r} is gone (its liveliness token "
                                  f"{self.keys.alive} was withdrawn)")
        if not self._alive:
            raise BridgeLostError(f"no bridge for robot {self.robot_id!r}{self._at}: no liveliness token "
                                  f"{self.keys.alive}")

    def wait_until(self, predicate: Callable[[], Any], timeout_s: float):
        """Wait until ``predicate()`` is truthy and return its value; None after ``timeout_s`` or
        once the link is closed. ``predicate`` runs with the link's lock held (it may call the
        link's readers) each time something arrives, and at least every 50 ms."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                value = predicate()
                left = deadline - time.monotonic()
                if value or left <= 0 or self._closed.is_set():
                    return value or None
                self._cond.wait(min(left, 0.05))

    # -- joint states and status -------------------------------------------------------------------
    def latest_state(self) -> Arrived | None:
        """The newest joint state, or None if none came yet."""
        return self._latest_state

    def fresh_state(self, max_age_s: float) -> JointState | None:
        """The newest joint state if it arrived within ``max_age_s``, else None."""
        latest = self._latest_state
        if latest is None or time.monotonic() - latest.at > max_age_s:
            return None
        return latest.message

    def next_state(self, timeout_s: float, after: float | None = None) -> Arrived:
        """The newest joint state that arrived at or after ``after`` (default: now), waiting up to
        ``timeout_s`` for one; DriverTimeoutError if none comes."""
        since = time.monotonic() if after is None else after

        def arrived():
            latest = self._latest_state
            return latest if latest is not None and latest.at >= since else None

        got = self.wait_until(arrived, timeout_s)
        if got is None:
            self._require_open()
            raise DriverTimeoutError(f"no joint state from the bridge for robot {self.robot_id!r} within "
                                     f"{timeout_s:g} s")
        return got

    def record_states(self, period_s: float = 0.0) -> StateRecording:
        """Keep every joint state from now on (at most one per ``period_s`` of the bridge's
        clock) until the recording's ``stop()``."""
        recording = StateRecording(self, period_s)
        self.add_listener(recording)
        return recording

    def bridge_now(self) -> float | None:
        """The bridge's clock now: the newest joint state's stamp plus the time since it came; None
        before the first."""
        latest = self._latest_state
        if latest is None:
            return None
        return latest.message.stamp + (time.monotonic() - latest.at)

    def latest_status(self) -> Arrived | None:
        """The newest status, or None if none came yet."""
        return self._latest_status

    # -- results -----------------------------------------------------------------------------------
    def forget_result(self, request_id: str) -> None:
        with self._cond:
            self._results.pop(request_id, None)

    def wait_for_result(self, request_id: str, timeout_s: float, abort_if_lost: bool = True) -> Arrived:
        """The first result for ``request_id``, waiting up to ``timeout_s``: DriverTimeoutError
        after that; with ``abort_if_lost``, BridgeLostError as soon as the token goes away (or
        if it is not standing); NotConnectedError once the link is closed."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                got = self._results.get(request_id)
                if got is not None:
                    return got
                self._require_open()
                if abort_if_lost and (self._lost_since is not None or not self._alive):
                    raise BridgeLostError(f"the bridge for robot {self.robot_id!r} went away (liveliness token "
                                          f"{self.keys.alive} withdrawn) before the result of {request_id}")
                left = deadline - time.monotonic()
                if left <= 0:
                    raise DriverTimeoutError(f"no result for {request_id} from the bridge for robot "
                                             f"{self.robot_id!r} within {timeout_s:.1f} s")
                self._cond.wait(min(left, 0.05))

    # -- queries -----------------------------------------------------------------------------------
    def query(self, key: str, payload: bytes, timeout_s: float, require_alive: bool = True) -> bytes:
        """The one reply to a query on ``key``. BridgeLostError if the token is not standing (when
        ``require_alive``, checked before and after); NotServedError if Zenoh ends the query at
        once with no reply (nothing serves ``key``); DriverTimeoutError after ``timeout_s``;
        ZenohErrorReply for an error reply; NotConnectedError once closed."""
        self._require_open()
        if require_alive:
            self.require_alive()
        asked = time.monotonic()
        try:
            replies = self._session.get(key, payload=payload, timeout=timeout_s)
            for reply in replies:
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes()
                text = reply.err.payload.to_bytes()[:200].decode("utf-8", "replace")
                if text.strip().lower() == "timeout":  # Zenoh's own answer when the time is up
                    break
                raise ZenohErrorReply(key, text)
        except DriverError:
            raise
        except Exception as error:  # the session closed under the query
            self._require_open()
            raise NotConnectedError(f"{key}: the Zenoh session failed: {error}") from None
        if require_alive:
            self.require_alive()
        if time.monotonic() < asked + min(0.5, timeout_s / 2):  # Zenoh ends a query at once when no one serves it
            raise NotServedError(f"{key}: the bridge for robot {self.robot_id!r} does not serve this query")
        raise DriverTimeoutError(f"{key}: no reply from the bridge within {timeout_s:g} s")

    # -- closing -----------------------------------------------------------------------------------
    @property
    def closed(self) -> bool:
        return self._closed.is_set()

    def _require_open(self) -> None:
        if self._closed.is_set():
            raise NotConnectedError(f"the link to the bridge for robot {self.robot_id!r} is closed")

    def close(self) -> None:
        """Stop heartbeats and close the session; never raises, and closing again does nothing."""
        with self._close_lock:
            if self._closed.is_set():
                return
            self._closed.set()
        with self._cond:
            self._cond.notify_all()
        self.heartbeats.close()
        self._quietly(self._session.close)  # closing a session whose peer vanished must not raise
        self._declared = []

    @staticmethod
    def _quietly(call) -> None:
        try:
            call()
        except Exception:
            pass
