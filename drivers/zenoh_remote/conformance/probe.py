"""The kit's link to the bridge under test: the client's ``BridgeLink`` and, through its one
extension point (a ``LinkListener``), everything that arrives on it, kept for the checks' windows.

A driver needs the newest state, the newest status and the first result of a request; the kit
judges the streams themselves: every joint state of a window, every status, every result of a
request id (a bridge that publishes two fails), the first message of each stream that did not
decode, when the token and the first state came.
"""

from __future__ import annotations

import math
import threading
from collections import deque

from lfp_baxter.drivers.zenoh_remote.client.transport import Arrived, BridgeLink, LinkListener

__all__ = ["Observations", "ProbeLink"]

MAX_STATUSES = 2_000


class Observations(LinkListener):
    """What arrived on a link, as the kit judges it; readers take its own lock (the link calls
    it with the link's lock held, never the other way round)."""

    def __init__(self, history: int) -> None:
        self._lock = threading.Lock()
        self._up = False  # the token stands
        self.alive_since: float | None = None  # when the token last came up
        self.first_alive: float | None = None
        self.lost_at: float | None = None  # when the token last went away
        self.first_state_at: float | None = None
        self._states: deque[Arrived] = deque(maxlen=max(1, int(history)))
        self._statuses: deque[Arrived] = deque(maxlen=MAX_STATUSES)
        self._results: dict[str, list[Arrived]] = {}
        self._malformed: dict[str, str] = {}  # stream -> the first decoding error seen on it

    def on_alive(self, alive: bool, at: float) -> None:
        with self._lock:
            if alive and not self._up:
                self.alive_since = at
            self._up = alive
            if alive:
                self.first_alive = self.first_alive or at
            else:
                self.lost_at = at

    def on_joint_state(self, arrived: Arrived) -> None:
        with self._lock:
            self.first_state_at = self.first_state_at or arrived.at
            self._states.append(arrived)

    def on_status(self, arrived: Arrived) -> None:
        with self._lock:
            self._statuses.append(arrived)

    def on_result(self, arrived: Arrived) -> None:
        with self._lock:
            self._results.setdefault(arrived.message.id, []).append(arrived)

    def on_malformed(self, stream: str, error: str) -> None:
        with self._lock:
            self._malformed.setdefault(stream, error)

    def states_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        with self._lock:
            return [a for a in self._states if since <= a.at <= until]

    def statuses_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        with self._lock:
            return [a for a in self._statuses if since <= a.at <= until]

    def results_for(self, request_id: str) -> list[Arrived]:
        with self._lock:
            return list(self._results.get(request_id, ()))

    def malformed(self, stream: str) -> str | None:
        with self._lock:
            return self._malformed.get(stream)


class ProbeLink(BridgeLink):
    """A ``BridgeLink`` that keeps the newest ``history`` joint states, the newest 2000 statuses,
    every result and the first decoding error of each stream (``BridgeLink``'s options otherwise)."""

    def __init__(self, *args, history: int, **options) -> None:
        self.seen = Observations(history)
        super().__init__(*args, listeners=(self.seen, *options.pop("listeners", ())), **options)

    def wait_alive(self, timeout_s: float) -> float | None:
        """Wait until the token stands; when it came up (``time.monotonic()``), or None after ``timeout_s``."""
        return self.wait_until(lambda: self.seen.alive_since if self.alive else None, timeout_s)

    def states_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        """The joint states kept that arrived between ``since`` and ``until``."""
        return self.seen.states_since(since, until)

    def statuses_since(self, since: float, until: float = math.inf) -> list[Arrived]:
        """The statuses kept (the newest 2000) that arrived between ``since`` and ``until``."""
        return self.seen.statuses_since(since, until)

    def results_for(self, request_id: str) -> list[Arrived]:
        """Every trajectory_result / pick_place_result for ``request_id``, in arrival order."""
        return self.seen.results_for(request_id)

    def malformed(self, stream: str) -> str | None:
        """The first decoding error seen on ``stream`` (``transport.STREAMS``), or None."""
        return self.seen.malformed(stream)

    @property
    def first_state_at(self) -> float | None:
        """When the first joint state arrived on this link, or None."""
        return self.seen.first_state_at
