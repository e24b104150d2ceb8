"""The client end of one robot's bridge: a Zenoh session and what arrives on it (docs/zenoh_protocol.md).

:class:`BridgeLink` is plumbing only: it watches the bridge's liveliness token, publishes
heartbeats while asked to, keeps the newest joint state (and, if asked, a window of them), the
status stream and the results by request id, and sends queries. What to send and what an answer
means is its users' business (``ZenohDriver``, the conformance kit).

Nothing here can hang its caller: every wait takes a timeout, a result is awaited only while the
bridge's token stands (when asked so), and ``close()`` never raises. Failures are typed
(``lfp_baxter.core.errors``): DriverTimeoutError, BridgeLostError, NotServedError, NotConnectedError.
"""

from __future__ import annotations

import json
import math
import threading
import time
import uuid
from collections import OrderedDict, deque
from collections.abc import Callable
from typing import Any, NamedTuple

import zenoh

from lfp_baxter.core.driver_spec import ZenohSpec, parse_driver_spec
from lfp_baxter.core.errors import BridgeLostError, DriverError, DriverTimeoutError, NotConnectedError, NotServedError
from lfp_baxter.core.types import JointState
from lfp_baxter.drivers.zenoh_remote.wire import messages as wire
from lfp_baxter.drivers.zenoh_remote.wire.errors import ProtocolError
from lfp_baxter.drivers.zenoh_remote.wire.keys import Keys, zenoh_config

__all__ = ["Arrived", "BridgeLink", "StateRecording", "ZenohErrorReply", "zenoh_config_of"]

MAX_RESULT_IDS = 1024  # results kept for this many request ids, the oldest dropped first
MAX_STATUSES = 2_000


class Arrived(NamedTuple):
    """A message and when it arrived here (``time.monotonic()``)."""

    at: float
    message: Any


class ZenohErrorReply(DriverError):
    """Zenoh answered a query with an error reply (a bridge itself never does, §6); ``text`` is Zenoh's."""

    def __init__(self, key: str, text: str) -> None:
        super().__init__(f"{key}: Zenoh answered with an error: {text}")
        self.key, self.text = key, text


def zenoh_config_of(spec: ZenohSpec | str) -> zenoh.Config:
    """The client's Zenoh configuration for ``spec`` (a ZenohSpec or a ``zenoh://`` string): its
    config file, else the default client config connecting to tcp/HOST:PORT. ValueError for a
    spec that is not a Zenoh one."""
    spec = parse_driver_spec(spec)
    if not isinstance(spec, ZenohSpec):
        raise ValueError(f"not a Zenoh bridge: {spec.text!r} (expected zenoh://HOST:PORT[/ROBOT_ID][?config=FILE])")
    if spec.config_file is not None:
        return zenoh.Config.from_file(str(spec.config_file))
    return zenoh.Config.from_json5(json.dumps(zenoh_config("client", spec.port, host=spec.host)))


class StateRecording:
    """The joint states that arrive while it runs, at most one per ``period_s`` of the bridge's clock."""

    def __init__(self, link: BridgeLink, period_s: float) -> None:
        self._link, self.period_s = link, float(period_s)
        self._states: list[JointState] = []

    def _offer(self, state: JointState) -> None:  # under the link's lock
        if not self._states or state.stamp - self._states[-1].stamp >= self.period_s:
            self._states.append(state)

    def stop(self) -> list[JointState]:
        """Stop recording; the states kept, oldest first."""
        with self._link._cond:
            if self in self._link._recordings:
                self._link._recordings.remove(self)
            return list(self._states)


class BridgeLink:
    """One Zenoh session to the bridge of robot ``robot_id``.

    ``config``: the Zenoh configuration (``zenoh_config_of``); ``where``: where the bridge is, for
    error messages (a URL, an endpoint). ``heartbeats``: publish heartbeats from the start, every ``heartbeat_period_s``
    (``heartbeats_on`` / ``heartbeats_off`` switch them). ``history``: keep this many of the
    newest joint states for ``states_since`` (0: the newest only). NotConnectedError when the
    session cannot be opened.
    """

    def __init__(self, config: zenoh.Config, robot_id: str, *, where: str | None = None,
                 heartbeat_period_s: float = 0.1, heartbeats: bool = False, client_id: str | None = None,
                 history: int = 0) -> None:
        if not (math.isfinite(heartbeat_period_s) and heartbeat_period_s > 0):
            raise ValueError(f"heartbeat_period_s must be a positive number, got {heartbeat_period_s!r}")
        self.keys = Keys(robot_id)
        self.robot_id = robot_id
        self.where = where
        self._at = f" at {where}" if where else ""
        self.heartbeat_period_s = float(heartbeat_period_s)
        self.client_id = client_id or f"client-{uuid.uuid4().hex[:12]}"
        self._cond = threading.Condition(threading.RLock())  # everything below; notified on every arrival
        self._alive = False
        self._alive_since: float | None = None  # when the token last came up
        self._first_alive: float | None = None
        self._lost_since: float | None = None  # when it last went away, until clear_lost()
        self._latest_state: Arrived | None = None
        self._first_state_at: float | None = None
        self._history: deque[Arrived] = deque(maxlen=max(1, int(history)))
        self._keep_history = history > 0
        self._recordings: list[StateRecording] = []
        self._statuses: deque[Arrived] = deque(maxlen=MAX_STATUSES)
        self._results: OrderedDict[str, list[Arrived]] = OrderedDict()
        self._malformed: dict[str, str] = {}  # stream -> the first decoding error seen on it
        self._closed = threading.Event()
        self._close_lock = threading.Lock()
        self._beating = threading.Event()
        self._beat_lock = threading.Lock()  # held while a heartbeat is put
        self._seq = 0
        self.last_heartbeat_sent: float | None = None
        try:
            self._session = zenoh.open(config)
        except Exception as error:  # zenoh raises its own ZError
            raise NotConnectedError(f"cannot open a Zenoh session for robot {robot_id!r}{self._at}: {error}") from None
        self.opened = time.monotonic()
        k, s = self.keys, self._session
        try:
            self._declared = [
                s.liveliness().declare_subscriber(k.alive, self._on_alive, history=True),
                s.declare_subscriber(k.joint_states, self._on_joint_state),
                s.declare_subscriber(k.status, self._collector("status", wire.decode_status, self._on_status)),
                s.declare_subscriber(k.trajectory_result, self._collector(
                    "trajectory_result", wire.decode_trajectory_result, self._on_result)),
                s.declare_subscriber(k.pick_place_result, self._collector(
                    "pick_place_result", wire.decode_pick_place_result, self._on_result)),
            ]
            self._heartbeat_pub = s.declare_publisher(k.heartbeat)
        except BaseException:
            self._quietly(s.close)
            raise
        self._thread = threading.Thread(target=self._beat, name=f"lfp-heartbeat-{robot_id}", daemon=True)
        self._thread.start()
        if heartbeats:
            self.heartbeats_on()

    @classmethod
    def open(cls, spec: ZenohSpec | str, **options) -> BridgeLink:
        """A link to the bridge ``spec`` names (a ZenohSpec or a ``zenoh://`` string); ``options``
        as the constructor's. ValueError for a bad spec, NotConnectedError if no session opens."""
        spec = parse_driver_spec(spec)
        config = zenoh_config_of(spec)
        options.setdefault("where", spec.text)
        return cls(config, spec.robot_id, **options)

    def __enter__(self) -> BridgeLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- what the bridge publishes (Zenoh's threads) ---------------------------------------------
    def _on_alive(self, sample) -> None:
        now = time.monotonic()
        with self._cond:
            if sample.kind == zenoh.SampleKind.PUT:
                if not self._alive:
                    self._alive_since = now
                self._alive = True
                self._first_alive = self._first_alive or now
            else:
                self._alive, self._lost_since = False, now
            self._cond.notify_all()

    def _on_joint_state(self, sample) -> None:
        arrived = time.monotonic()
        try:
            state = wire.decode_joint_state(sample.payload.to_bytes())
        except ProtocolError as error:  # a malformed state counts as missing (§6)
            self._malformed.setdefault("joint_states", str(error))
            return
        with self._cond:
            self._latest_state = Arrived(arrived, state)
            self._first_state_at = self._first_state_at or arrived
            if self._keep_history:
                self._history.append(self._latest_state)
            for recording in self._recordings:
                recording._offer(state)
            self._cond.notify_all()

    def _collector(self, stream: str, decode, keep: Callable[[Arrived], None]):
        def on_sample(sample) -> None:
            arrived = time.monotonic()
            try:
                message = decode(sample.payload.to_bytes())
            except ProtocolError as error:
                self._malformed.setdefault(stream, str(error))
                return
            with self._cond:
                keep(Arrived(arrived, message))
                self._cond.notify_all()
        return on_sample

    def _on_status(self, arrived: Arrived) -> None:
        self._statuses.append(arrived)

    def _on_result(self, arrived: Arrived) -> None:
        self._results.setdefault(arrived.message.id, []).append(arrived)
        self._results.move_to_end(arrived.message.id)
        while len(self._results) > MAX_RESULT_IDS:
            self._results.popitem(last=False)

    # -- liveliness --------------------------------------------------------------------------------
    @property
    def alive(self) -> bool:
        """Does the bridge's liveliness token stand now?"""
        return self._alive

    @property
    def first_alive(self) -> float | None:
        """When the token was first seen on this link (``time.monotonic()``), or None."""
        return self._first_alive

    @property
    def lost_since(self) -> float | None:
        """When the token last went away, until ``clear_lost()``; None if it has not."""
        return self._lost_since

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

    def wait_alive(self, timeout_s: float) -> float | None:
        """Wait until the token stands; when it came up (``time.monotonic()``), or None after ``timeout_s``."""
        return self.wait_until(lambda: self._alive_since if self._alive else None, timeout_s)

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

    # -- heartbeats --------------------------------------------------------------------------------
    def _beat(self) -> None:
        while not self._closed.is_set():
            self._beating.wait(0.1)
            with self._beat_lock:
                if self._beating.is_set() and not self._closed.is_set():
                    self._send_heartbeat()
            self._closed.wait(self.heartbeat_period_s)

    def _send_heartbeat(self) -> None:  # with _beat_lock held
        heartbeat = wire.Heartbeat(self.client_id, self._seq, time.time())
        try:
            self._heartbeat_pub.put(wire.encode_heartbeat(heartbeat))
        except Exception:  # the session is closing
            return
        self.last_heartbeat_sent = time.monotonic()
        self._seq += 1

    @property
    def beating(self) -> bool:
        return self._beating.is_set()

    def heartbeats_on(self) -> None:
        """Publish heartbeats from now on (one at once, then every heartbeat_period_s)."""
        with self._beat_lock:
            if not self._beating.is_set() and not self._closed.is_set():
                self._send_heartbeat()
                self._beating.set()

    def heartbeats_off(self) -> float | None:
        """Stop heartbeats; when the last one was sent (none is sent after this returns)."""
        with self._beat_lock:
            self._beating.clear()
            return self.last_heartbeat_sent

    # -- joint states and status -------------------------------------------------------------------
    def latest_state(self) -> Arrived | None:
        """The newest joint state, or None if none came yet."""
        return self._latest_state

    @property
    def first_state_at(self) -> float | None:
        """When the first joint state arrived on this link, or None."""
        return self._first_state_at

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

    def states_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        """The joint states kept (the newest ``history``; without one, the newest only) that arrived
        between ``since`` and ``until``."""
        with self._cond:
            return [a for a in self._history if since <= a.at <= until] if self._keep_history else \
                [a for a in (self._latest_state,) if a is not None and since <= a.at <= until]

    def record_states(self, period_s: float = 0.0) -> StateRecording:
        """Keep every joint state from now on (at most one per ``period_s`` of the bridge's
        clock) until the recording's ``stop()``."""
        recording = StateRecording(self, period_s)
        with self._cond:
            self._recordings.append(recording)
        return recording

    def bridge_now(self) -> float | None:
        """The bridge's clock now: the newest joint state's stamp plus the time since it came; None
        before the first."""
        latest = self._latest_state
        if latest is None:
            return None
        return latest.message.stamp + (time.monotonic() - latest.at)

    def latest_status(self) -> Arrived | None:
        with self._cond:
            return self._statuses[-1] if self._statuses else None

    def statuses_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        """The statuses (the newest 2000) that arrived between ``since`` and ``until``."""
        with self._cond:
            return [a for a in self._statuses if since <= a.at <= until]

    def malformed(self, stream: str) -> str | None:
        """The first decoding error seen on ``stream`` ("joint_states", "status",
        "trajectory_result", "pick_place_result"), or None: such messages are dropped."""
        return self._malformed.get(stream)

    # -- results -----------------------------------------------------------------------------------
    def results_for(self, request_id: str) -> list[Arrived]:
        """Every trajectory_result / pick_place_result for ``request_id``, in arrival order."""
        with self._cond:
            return list(self._results.get(request_id, ()))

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
                if got:
                    return got[0]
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
        with self._beat_lock:
            self._beating.clear()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        self._quietly(self._session.close)  # closing a session whose peer vanished must not raise
        self._declared = []

    @staticmethod
    def _quietly(call) -> None:
        try:
            call()
        except Exception:
            pass
