"""The client's heartbeats (docs/zenoh_protocol.md §7): what keeps the bridge's watchdog from
stopping the arm. Published on their own thread while switched on, every ``period_s``."""

from __future__ import annotations

import threading
import time

from lfp_baxter.drivers.zenoh_remote.wire import messages as wire

__all__ = ["HeartbeatSender"]


class HeartbeatSender:
    """Heartbeats of client ``client_id`` through ``publisher`` (a Zenoh publisher on the
    robot's heartbeat key), switched on and off; ``close()`` ends its thread."""

    def __init__(self, publisher, client_id: str, period_s: float, name: str) -> None:
        self.client_id, self.period_s = client_id, float(period_s)
        self.last_sent: float | None = None  # time.monotonic() of the last heartbeat put
        self._publisher = publisher
        self._seq = 0
        self._on = threading.Event()
        self._closed = threading.Event()
        self._lock = threading.Lock()  # held while a heartbeat is put
        self._thread = threading.Thread(target=self._beat, name=name, daemon=True)
        self._thread.start()

    @property
    def beating(self) -> bool:
        return self._on.is_set()

    def on(self) -> None:
        """Publish heartbeats from now on (one at once, then every period_s)."""
        with self._lock:
            if not self._on.is_set() and not self._closed.is_set():
                self._send()
                self._on.set()

    def off(self) -> float | None:
        """Stop heartbeats; when the last one was sent (none is sent after this returns)."""
        with self._lock:
            self._on.clear()
            return self.last_sent

    def close(self) -> None:
        """Stop for good and end the thread (unless called from it)."""
        self._closed.set()
        self.off()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)

    def _beat(self) -> None:
        while not self._closed.is_set():
            self._on.wait(0.1)
            with self._lock:
                if self._on.is_set() and not self._closed.is_set():
                    self._send()
            self._closed.wait(self.period_s)

    def _send(self) -> None:  # with _lock held
        heartbeat = wire.Heartbeat(self.client_id, self._seq, time.time())
        try:
            self._publisher.put(wire.encode_heartbeat(heartbeat))
        except Exception:  # the session is closing
            return
        self.last_sent = time.monotonic()
        self._seq += 1
